"""``--schedules auto``: the planner chooses the schedule, the scripted reference chooses by the
estimated makespan, records carry the choice, Table 1 counts agreement (guidefetch.schedule_choice)."""
from __future__ import annotations

import json
import re

import pytest

import guidefetch as gf
from guidefetch import _core
from guidefetch.cli import main
from guidefetch.llm.prompts import STRUCTURE_IN_WORDS, build_prompt
from guidefetch.llm.schema import plan_json_schema
from guidefetch.llm.templates import PARAPHRASES, TEMPLATES
from guidefetch.plans import validate_auto
from guidefetch.scenes.registry import polyline_length_m, route_waypoints, scene_geometry
from guidefetch.schedule_choice import (
    estimated_makespans,
    manipulation_window_s,
    reference_schedule,
)
from guidefetch.sim.control.controllers import ControllerConfig
from test_llm_prompts import conforms

SCENES = tuple(_core.scenes())
SCHEDULES = ("sequential", "parallel")


def _expected(scene: str, vg: float, vf: float, gates: dict) -> dict[str, float]:
    """The estimate written out from the registry, independently of the module's code."""
    geom = scene_geometry(scene)
    L = {r: polyline_length_m(route_waypoints(geom, r)) for r in _core.ROUTES}
    w = sum(gates[k] for k in ("stage_s", "approach_s", "close_timeout_s", "lift_s", "hold_s"))
    return {"parallel": max(L["guider.start_final"] / vg,
                            L["fetcher.start_pickup"] / vf + w + L["fetcher.pickup_final"] / vf),
            "sequential": (L["fetcher.start_final"] + L["fetcher.final_pickup"] + L["fetcher.pickup_final"]) / vf + w}


@pytest.mark.parametrize("scene", SCENES)
def test_the_estimate_follows_the_registered_routes_speeds_and_window(scene):
    gates = json.loads(_core.gate_config_json())
    est = estimated_makespans(scene)
    assert est == pytest.approx(_expected(scene, 0.22, 0.22, gates), rel=1e-12)
    assert reference_schedule(est) == min(SCHEDULES, key=est.__getitem__)
    # the run's controller and gates enter it: a slow guider makes parallel the slower schedule
    slow = ControllerConfig(guider_speed_mps=0.01)
    est_slow = estimated_makespans(scene, slow, {"hold_s": 3.0})
    assert est_slow == pytest.approx(_expected(scene, 0.01, 0.22, gates | {"hold_s": 3.0}), rel=1e-12)
    assert reference_schedule(est_slow) == "sequential"
    assert manipulation_window_s({"hold_s": 3.0}) == pytest.approx(manipulation_window_s() + 2.0)


def test_the_auto_prompt_states_the_goal_and_names_no_schedule():
    for scene in SCENES:
        texts = [build_prompt(scene, "auto", s).text for s in range(4)]
        texts += [build_prompt(scene, "auto", paraphrase=k).text for k in range(len(PARAPHRASES["auto"]))]
        assert len(set(texts)) == 4 + len(PARAPHRASES["auto"])
        for text in texts:
            assert not re.search(r"sequential|parallel|schedule", text, re.IGNORECASE), text
            for words in STRUCTURE_IN_WORDS.values():        # both structures, in neutral words
                assert words in text
            assert "Structure A" in text and "Structure B" in text and "shortest time" in text
            assert "fetcher: its start to the pickup station:" in text      # the registered route lengths
    assert len(TEMPLATES["auto"]) == 4
    assert build_prompt("home", "auto", 5).template_id == "t1"


@pytest.mark.parametrize("scene", SCENES)
def test_the_auto_schema_admits_both_schedules_plans(scene):
    schema = plan_json_schema(scene, "auto")
    for b in schema["properties"]["actions"]["items"]["anyOf"]:
        assert b["properties"]["step"]["enum"] == [1, 2, 3, 4]
    for sched in SCHEDULES:
        assert conforms(json.loads(_core.scripted_plan_json(scene, sched)), schema)


def test_the_schedule_is_read_from_the_plan_and_a_plan_of_neither_is_rejected():
    for sched in SCHEDULES:
        v = validate_auto(_core.scripted_plan_json("home", sched), "home")
        assert v["accepted"] and v["schedule"] == sched and v["errors"] == []
    bad = json.loads(_core.scripted_plan_json("home", "parallel"))
    bad["actions"][2]["robot"] = "guider"                       # the guider cannot grasp
    v = validate_auto(json.dumps(bad), "home")
    per = {s: json.loads(_core.validate_plan(json.dumps(bad), "home", s))["errors"] for s in SCHEDULES}
    assert not v["accepted"] and len(per["parallel"]) < len(per["sequential"])
    assert v["schedule"] == "parallel" and v["errors"] == per["parallel"]


def test_scripted_auto_episodes_choose_the_reference_in_every_scene(tmp_path):
    run = gf.Experiment(scenes=",".join(SCENES), seeds=[0], schedules="auto").run(tmp_path / "r", progress=False)
    recs = {r["scene"]: r for r in run.raw_records()}
    assert sorted(recs) == sorted(SCENES)
    for scene, r in recs.items():
        est = estimated_makespans(scene)
        c = r["schedule_choice"]
        assert r["episode_id"] == f"{scene}-s00-scripted-auto"
        assert c == {"requested": "auto", "chosen": reference_schedule(est), "reference": reference_schedule(est),
                     "estimated_makespan_s": pytest.approx(est)}
        assert r["schedule"] == c["chosen"] and r["plan"]["validation"]["accepted"]
        # simulated with the chosen schedule: the guider drives only under parallel
        assert (r["paths_m"]["guider"] is not None) == (c["chosen"] == "parallel")
        assert r["success"] == (r["first_failed_gate"] is None)
        _core.check_record(r)
    t = {x.name: x for x in run.analysis_tables()}
    assert list(t) == ["table1_success", "schedule_choice"]        # no fixed-schedule episode: no other table
    row = t["table1_success"].frame.row(0, named=True)
    assert (row["evaluation"], row["provenance"], row["k"], row["n"]) == ("Schedule-choice agreement", "scripted",
                                                                          3, 3)


def test_online_auto_run_records_the_planners_choice_and_the_agreement_row(tmp_path):
    seen: list[gf.PlanRequest] = []

    def sequential_only(req: gf.PlanRequest) -> str:
        seen.append(req)
        return _core.scripted_plan_json(req.scene, "sequential")

    planner = gf.FunctionPlanner(sequential_only, label="seq-only")
    exp = gf.Experiment(scenes="home", seeds=[0, 1], schedules="sequential,auto", provenance=["scripted", "seq-only"],
                        planner=planner)
    assert [e.id for e in exp.episodes if e.schedule == "auto"] == ["home-s00-scripted-auto", "home-s00-seq-only-auto",
                                                                    "home-s01-scripted-auto", "home-s01-seq-only-auto"]
    run = exp.run(tmp_path / "r", progress=False)
    reqs = [r for r in seen if r.schedule == "auto"]
    assert len(reqs) == 2 and all(r.schema == plan_json_schema("home", "auto") for r in reqs)
    assert all(r.episode_id.endswith("-seq-only-auto") and "Structure A" in r.prompt for r in reqs)
    ref = reference_schedule(estimated_makespans("home"))
    recs = {r["episode_id"]: r for r in run.raw_records()}
    assert len(recs) == 8
    for seed in (0, 1):
        mine = recs[f"home-s{seed:02d}-seq-only-auto"]
        assert mine["schedule"] == "sequential" and mine["provenance"] == "online"
        assert mine["schedule_choice"]["chosen"] == "sequential" and mine["schedule_choice"]["reference"] == ref
        assert mine["plan"]["agreement_with_scripted"] is True       # the scripted plan of its chosen schedule
        assert mine["paths_m"]["guider"] is None                     # simulated sequentially
        # the fixed sequential episode of the same seed is its own record (same schedule, other request)
        assert "schedule_choice" not in recs[f"home-s{seed:02d}-seq-only-sequential"]
    t1 = run.tables()["table1_success"]
    agreement = t1.filter(t1["evaluation"] == "Schedule-choice agreement")
    rows = {r["provenance"]: r for r in agreement.iter_rows(named=True)}
    assert rows["scripted"]["k"] == rows["scripted"]["n"] == 2
    assert rows["seq-only (rotated)"]["n"] == 2
    assert rows["seq-only (rotated)"]["k"] == (2 if ref == "sequential" else 0)
    # the fixed-schedule rows count only the fixed-schedule episodes
    seq = t1.filter(t1["evaluation"] == "Sequential success")
    assert seq["n"].to_list()[:2] == [2, 2]
    choice = run.tables()["schedule_choice"]
    mine_all = choice.filter((choice["provenance"] == "seq-only") & (choice["scene"] == "All"))
    assert mine_all["chosen"].to_list() == ["sequential"] and mine_all["episodes"].to_list() == [2]
    # resume: every auto episode is found done by its key (schedule "auto"), none runs again
    again = exp.run(tmp_path / "r", resume=True, progress=False)
    assert again.batch == {"episodes": 8, "skipped_done": 8, "ran": 0}
    manifest = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert sum(e["schedule"] == "auto" for e in manifest["episodes"]) == 4


def test_a_plan_of_neither_schedule_is_plan_invalid(tmp_path):
    def guider_grasps(req: gf.PlanRequest) -> str:
        plan = json.loads(_core.scripted_plan_json(req.scene, "parallel"))
        plan["actions"][2]["robot"] = "guider"
        return json.dumps(plan)

    run = gf.Experiment(scenes="supermarket", seeds=[3], schedules="auto",
                        planner=gf.FunctionPlanner(guider_grasps, label="bad")).run(tmp_path / "r", progress=False)
    (r,) = run.raw_records()
    assert r["episode_id"] == "supermarket-s03-bad-auto" and r["first_failed_gate"] == "plan.invalid"
    assert not r["plan"]["validation"]["accepted"] and r["plan"]["validation"]["errors"]
    assert r["schedule_choice"]["chosen"] == r["schedule"] == "parallel"      # the nearer structure
    assert r["schedule_choice"]["reference"] == reference_schedule(estimated_makespans("supermarket"))
    t1 = run.tables()["table1_success"]
    row = t1.filter(t1["evaluation"] == "Schedule-choice agreement").row(0, named=True)
    assert (row["k"], row["n"], row["plan_invalid"]) == (0, 1, 1)
    choice = run.tables()["schedule_choice"]
    assert choice["chosen"].unique().to_list() == ["plan-invalid"]


def test_cli_reproduce_and_plan_take_auto(tmp_path, capsys):
    assert main(["reproduce", "--scenes", "home", "--seeds", "1", "--schedules", "auto", "--out", str(tmp_path / "r"),
                 "--no-progress", "--json"]) == 0
    (r,) = gf.load_run(tmp_path / "r").raw_records()
    assert r["episode_id"] == "home-s00-scripted-auto" and "schedule_choice" in r
    capsys.readouterr()
    assert main(["plan", "--scripted", "--scene", "hospital", "--schedule", "auto", "--json"]) == 0
    ref = reference_schedule(estimated_makespans("hospital"))
    assert json.loads(capsys.readouterr().out) == json.loads(_core.scripted_plan_json("hospital", ref))
    with pytest.raises(gf.ConfigError, match="auto"):
        gf.Experiment(scenes="home", seeds=1, schedules="automatic")


def test_default_speeds_are_the_default_controllers():
    from guidefetch.schedule_choice import DEFAULT_SPEEDS_MPS
    from guidefetch.sim.control.controllers import ControllerConfig

    c = ControllerConfig()
    assert {"guider": c.guider_speed_mps, "fetcher": c.fetcher_speed_mps} == DEFAULT_SPEEDS_MPS
