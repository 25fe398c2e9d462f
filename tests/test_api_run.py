"""Experiment → Run → records, tables, summary; load_run; resume and interruption; argument checks."""
from __future__ import annotations

import json

import polars as pl
import pytest

import guidefetch as gf
from guidefetch.errors import ConfigError, RecordError
from guidefetch.runner import batch
from guidefetch.runner.store import RecordStore


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """One batch: home seed 0, both schedules, the scripted plans and the scripted planner wrapped
    as a custom plan source (the custom path end to end, with a known answer)."""
    out = tmp_path_factory.mktemp("api") / "run"
    copy = gf.FunctionPlanner(gf.ScriptedPlanner(), label="copy", metadata={"version": 1, "note": "the reference"})
    exp = gf.Experiment(scenes="home", seeds=1, provenance=["scripted", "copy"], planner=copy)
    return exp, exp.run(out, progress=False)


def test_run_records_are_typed_rows_with_the_planner_named(both):
    exp, run = both
    df = run.records
    assert df.height == len(exp) == 4 and run.path == run.paths[0]
    assert df.columns[:9] == ["episode_id", "scene", "seed", "planner", "provenance", "schedule", "success",
                              "first_failed_gate", "makespan_s"]
    assert df.columns[-3:] == ["run", "source", "line"]
    s = df.schema
    assert s["success"] == pl.Boolean and s["makespan_s"] == pl.Float64 and s["seed"] == pl.Int64
    assert s["lift.max_tilt_deg"] == pl.Float64 and s["failed_checks"] == pl.List(pl.Utf8)
    assert s["config.gates.tilt_max_deg"] == pl.Float64 and s["perturbation.friction"] == pl.Float64
    assert sorted(df["planner"].to_list()) == ["copy", "copy", "scripted", "scripted"]
    assert df.filter(pl.col("planner") == "copy")["provenance"].unique().to_list() == ["online"]
    assert df.filter(pl.col("planner") == "copy")["planner_metadata"].unique().to_list() == [
        '{"note": "the reference", "version": 1}']
    assert df["config.gates.tilt_max_deg"].unique().to_list() == [17.0]
    assert df["config.stepping"].unique().to_list() == ["jump"]     # the CPU backend's default
    # the custom path ran the reference plans: outcomes identical to the scripted twins
    key, cols = ["scene", "seed", "schedule"], ["success", "makespan_s", "lift.max_tilt_deg", "paths_m.total",
                                                "sim_time_s", "lift.peak_rise_m"]
    a = df.filter(pl.col("planner") == "scripted").select(*key, *cols).sort(key)
    b = df.filter(pl.col("planner") == "copy").select(*key, *cols).sort(key)
    assert a.equals(b) and a["success"].all()
    raw = {r["episode_id"]: r for r in run.raw_records()}
    assert len(raw) == 4
    cp = raw["home-s00-copy-parallel"]                        # a custom planner's ids name its label
    assert cp["config"]["llm"]["metadata"] == {"note": "the reference", "version": 1}
    assert cp["llm"]["client"] == "planner" and cp["plan"]["agreement_with_scripted"] is True
    assert raw["home-s00-scripted-parallel"]["actions"] == cp["actions"]


def test_tables_summary_and_load_run_give_the_same_run(both):
    _, run = both
    again = gf.load_run(run.path)
    assert again.records.equals(run.records)
    assert repr(again) == f"Run({str(run.path)!r}, 4 records)" and again.batch is None
    t = run.tables()
    assert list(t) == ["table1_success", "table2_makespan_scripted", "table2_makespan_copy", "table3_lift",
                       "discordance", "failure_taxonomy", "trajectory", "seed_spread", "paper_classes"]
    assert all(isinstance(f, pl.DataFrame) and f.columns[-1] == "notes" for f in t.values())
    assert all(a.equals(b) for a, b in zip(t.values(), again.tables().values()))
    assert t["table2_makespan_scripted"].filter(pl.col("scene") == "All")["pairs"].item() == 1
    s = run.summary()
    assert s.columns == ["planner", "scene", "schedule", "episodes", "success", "success_rate", "ci_lo", "ci_hi",
                         "plan_invalid", "makespan_s"]
    assert s["planner"].to_list() == ["scripted", "scripted", "copy", "copy"]
    assert s["schedule"].to_list() == ["sequential", "parallel"] * 2
    assert s["success"].sum() == 4 and s["ci_hi"].to_list() == [1.0] * 4
    assert run.summary(by=("config.gates.tilt_max_deg",))["episodes"].to_list() == [4]
    with pytest.raises(ConfigError, match=r"no column\(s\) \['nope'\]"):
        run.summary(by=("nope",))
    text = run.summary_text()
    assert text.splitlines()[0] == f"{run.path}: 4 episodes, 4 succeeded (100.0%)" and "copy" in text
    assert run.manifest["config"]["llm"]["planner"] == "copy"
    assert run.batch["ran"] == 4


def test_analyze_writes_what_the_cli_writes(both, tmp_path):
    from guidefetch.cli import main

    _, run = both
    res = run.analyze(tmp_path / "api", figures=False)
    assert main(["analyze", str(run.path), "--out", str(tmp_path / "cli"), "--no-figures"]) == 0
    names = sorted(p.name for p in res.files)
    assert names == sorted(p.name for p in (tmp_path / "cli").iterdir())
    for n in names:
        assert (tmp_path / "api" / n).read_text() == (tmp_path / "cli" / n).read_text(), n


def test_load_run_errors_name_the_path(tmp_path):
    with pytest.raises(RecordError, match="no run records at"):
        gf.load_run(tmp_path / "missing")


def test_resume_and_interruption_keep_every_finished_episode(tmp_path, monkeypatch, capsys):
    """Ctrl-C during the simulation: the episodes that had ended (here the plan-invalid ones, recorded
    before the batch starts) are on disk, and resume=True runs only the others."""
    exp = gf.Experiment(scenes="home", seeds=1, provenance=["scripted", "mute"], planner=lambda r: "")
    out = tmp_path / "run"

    def interrupt(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(batch, "_write", interrupt)
    with pytest.raises(KeyboardInterrupt):
        exp.run(out, progress=False)
    monkeypatch.undo()
    kept = RecordStore(out).read()
    assert sorted(r["episode_id"] for r in kept) == ["home-s00-mute-parallel", "home-s00-mute-sequential"]
    assert f"interrupted: 2 finished episode(s) are kept in {out}" in capsys.readouterr().err
    with pytest.raises(ConfigError, match=r"already holds a run .*: pass resume=True to continue it"):
        exp.run(out, progress=False)
    run = exp.run(out, resume=True, progress=False)
    assert run.batch["skipped_done"] == 2 and run.batch["ran"] == 2 and len(run) == 4
    assert run.raw_records()[:2] == kept
    assert run.records.filter(pl.col("planner") == "scripted")["success"].all()
    # a complete run resumes to nothing; another configuration is refused
    assert exp.run(out, resume=True, progress=False).batch["ran"] == 0
    with pytest.raises(ConfigError, match=r"different backend/configuration \(config\.gates\.hold_s"):
        exp.replace(gates=gf.GateConfig(hold_s=2.0)).run(out, resume=True, progress=False)


def test_default_out_is_a_new_folder_under_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exp = gf.Experiment(scenes="home", seeds=1, provenance="never", planner=lambda r: "")
    a = exp.default_out()
    assert a.parent == gf.api.DEFAULT_RUNS_DIR and not a.exists()
    run = exp.run(progress=False)            # plan-invalid only: nothing to simulate
    assert run.path.parent == gf.api.DEFAULT_RUNS_DIR == gf.api.Path("runs")   # under the current directory
    assert (tmp_path / run.path / "records.jsonl").is_file() and len(run) == 2
    assert run.records["first_failed_gate"].to_list() == ["plan.invalid"] * 2
    assert exp.default_out() != run.path       # the next one is a fresh folder


def test_experiment_arguments_are_validated_with_clear_errors():
    cases = [
        (dict(scenes="kitchen"),
         r"scenes: expected registered scene names \(home, supermarket, hospital[,;].*found 'kitchen'"),
        (dict(scenes=[object()]), r"scenes: expected scene names .* or Scene objects, found object"),
        (dict(seeds=-1), "seeds"),
        (dict(seeds=[0, -2]), r"seeds: expected seeds from 0 to \d+ \(2\*\*63 - 1\); found -2"),
        (dict(seeds=True), "seeds"),
        (dict(schedules="both"), r"schedules: expected some of sequential, parallel, auto, found \['both'\]"),
        (dict(backend="gpu"), "backend: expected one of cpu, warp, found 'gpu'"),
        (dict(gates={"tilt_max_deg": 0}), "tilt_max_deg: expected a value in"),
        (dict(gates=3), "gates: expected a GateConfig or a dict"),
        (dict(controller={"gait": "policy"}), "controller: expected a ControllerConfig"),
        (dict(controller=gf.ControllerConfig(gait="policy"), stepping="event"),
         "use stepping 'full' with policy gaits"),
        (dict(backend="warp", stepping="jump"), "stepping 'jump': expected a backend that runs the kinematic ticks"),
        (dict(stepping="some"), "stepping: expected one of"),
        (dict(perturbation_scale=-1), "perturbation_scale"),
        (dict(threads=0), "threads: expected an integer >= 1"),
        (dict(backend="warp", threads=2), "only the cpu backend takes a thread count"),
        (dict(llm={"model": "x"}), "llm: expected an LLMConfig"),
    ]
    for kw, msg in cases:
        with pytest.raises(ConfigError, match=msg):
            gf.Experiment(**({"scenes": "home", "seeds": 1} | kw))


def test_experiment_describes_itself():
    exp = gf.Experiment(scenes="home,hospital", seeds="3-7", schedules="parallel",
                        gates=gf.GateConfig(hold_s=2.0), perturbation_scale=0.5)
    assert exp.seeds == (3, 4, 5, 6, 7) and exp.scenes == ("home", "hospital") and len(exp) == 10
    assert repr(exp) == ("Experiment(scenes=home,hospital, seeds=3..7, schedules=parallel, provenance=scripted, "
                         "10 episodes, backend='cpu', stepping='jump', gates=GateConfig(hold_s=2.0), "
                         "perturbation_scale=0.5)")
    j = exp.to_json()
    assert j["gates"]["hold_s"] == 2.0 and j["episodes"] == 10 and json.dumps(j)
    assert exp.replace(seeds=[1, 9]).seeds == (1, 9)
    with pytest.raises(ConfigError, match=r"unknown argument\(s\) \['seed'\]"):
        exp.replace(seed=3)
    assert [e.id for e in gf.Experiment(scenes="home", seeds=[2]).episodes] == [
        "home-s02-scripted-sequential", "home-s02-scripted-parallel"]
