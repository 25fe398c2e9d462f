"""guidefetch.analysis.load: typed flat frame, clear errors, torn last line, duplicate keys."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import polars as pl
import pytest

from guidefetch.analysis.load import TornRecordWarning, frame_schema, load_runs
from guidefetch.errors import RecordError

ROOT = Path(__file__).resolve().parents[1]


def synth():
    spec = importlib.util.spec_from_file_location("synth_records", ROOT / "tools" / "synth_records.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def records():
    return synth().generate_records(seed=0)


def write(tmp_path: Path, name: str, recs, tail: str = "") -> Path:
    d = tmp_path / name
    d.mkdir(parents=True, exist_ok=True)
    (d / "records.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs) + tail)
    return d


def test_synthetic_design_and_schema(tmp_path, records):
    f = load_runs(write(tmp_path, "r", records)).frame
    assert f.height == 360
    assert f.schema == frame_schema(1)
    counts = f.group_by("scene", "provenance", "schedule").len()
    assert counts.height == 12 and set(counts["len"].to_list()) == {30}
    assert f.filter(pl.col("first_failed_gate") == "plan.invalid")["makespan_s"].null_count() == 4
    # nested fields are flattened under their record names
    rec = next(r for r in records if r["episode_id"] == "home-s03-scripted-parallel")
    row = f.filter(pl.col("episode_id") == "home-s03-scripted-parallel").row(0, named=True)
    assert row["paths_m.total"] == rec["paths_m"]["total"]
    assert row["segments_m.fetcher.start_pickup"] == rec["segments_m"]["fetcher.start_pickup"]
    assert row["lift.peak_rise_m"] == rec["lift"]["peak_rise_m"]
    assert row["terminal.b_grasp"] is rec["terminal"]["b_grasp"]
    assert row["llm.model"] is None and row["plan.validation.accepted"] is True
    online = f.filter(pl.col("provenance") == "online")
    assert online["llm.model"].unique().to_list() == ["frob/qwen3.5-instruct:4b"]


def test_bad_line_names_file_and_line(tmp_path, records):
    d = write(tmp_path, "r", records[:3])
    lines = (d / "records.jsonl").read_text().splitlines(keepends=True)
    lines.insert(1, "{not json\n")
    (d / "records.jsonl").write_text("".join(lines))
    with pytest.raises(RecordError, match=r"records\.jsonl:2: .*invalid JSON"):
        load_runs(d)


def test_wrong_field_type_names_field(tmp_path, records):
    bad = json.loads(json.dumps(records[0]))
    bad["makespan_s"] = "fast"
    d = write(tmp_path, "r", [records[1], bad])
    with pytest.raises(RecordError, match=r"records\.jsonl:2: field 'makespan_s': expected Float64"):
        load_runs(d)
    miss = json.loads(json.dumps(records[0]))
    del miss["lift"]["max_tilt_deg"]
    with pytest.raises(RecordError, match=r":1: field 'lift.max_tilt_deg': missing"):
        load_runs(write(tmp_path, "m", [miss]))


def test_contract_rules(tmp_path, records):
    ok = next(r for r in records if r["success"])
    r = json.loads(json.dumps(ok))
    r["makespan_s"] = None
    with pytest.raises(RecordError, match="successful episode must have a makespan_s"):
        load_runs(write(tmp_path, "a", [r]))
    r = json.loads(json.dumps(ok))
    r["schema_version"] = 99
    with pytest.raises(RecordError, match="unknown schema_version 99"):
        load_runs(write(tmp_path, "b", [r]))


def test_torn_last_line_is_reported_and_skipped(tmp_path, records):
    d = write(tmp_path, "r", records[:5], tail=json.dumps(records[5])[:40])
    with pytest.warns(TornRecordWarning, match=r"records\.jsonl:6: torn last line"):
        res = load_runs(d)
    assert res.frame.height == 5 and len(res.skipped) == 1
    # the same bad text followed by a newline is not a crash artefact: it is an error
    d2 = write(tmp_path, "r2", records[:5], tail=json.dumps(records[5])[:40] + "\n")
    with pytest.raises(RecordError, match=r":6: "):
        load_runs(d2)


def test_duplicate_keys_across_runs(tmp_path, records):
    a = write(tmp_path, "a", records[:10])
    b = write(tmp_path, "b", records[9:20])
    with pytest.raises(RecordError, match=r"duplicate episode key .*a/records\.jsonl:10 and .*b/records\.jsonl:1"):
        load_runs([a, b])
    c = write(tmp_path, "c", records[10:20])
    assert load_runs([a, c]).frame.height == 20


def test_missing_run(tmp_path):
    with pytest.raises(RecordError, match="no run records at"):
        load_runs(tmp_path / "nope")
