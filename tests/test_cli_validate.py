"""CLI contract of ``guidefetch validate`` and ``guidefetch mutation-test`` (subprocess, like a user)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from guidefetch import SCENES, SCHEDULES, _core

CLI = [sys.executable, "-m", "guidefetch.cli"]


def run_cli(*args: str, stdin: bytes | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], input=stdin, capture_output=True, timeout=60)


def validate(data: bytes, scene: str = "home", schedule: str = "parallel") -> tuple[int, dict]:
    p = run_cli("validate", "-", "--scene", scene, "--schedule", schedule, "--json", stdin=data)
    assert b"Traceback" not in p.stderr, p.stderr.decode()
    return p.returncode, json.loads(p.stdout)


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("schedule", SCHEDULES)
def test_scripted_plans_accepted(tmp_path, scene, schedule):
    f = tmp_path / "plan.json"
    f.write_text(_core.scripted_plan_json(scene, schedule))
    p = run_cli("validate", str(f), "--scene", scene, "--schedule", schedule, "--json")
    assert p.returncode == 0, p.stdout
    out = json.loads(p.stdout)
    assert out["accepted"] is True
    assert out["plan"] == json.loads(f.read_text())
    sizes = [len(level) for level in out["levels"]]
    assert sizes == ([2, 1, 1] if schedule == "parallel" else [1, 1, 1, 1])


def _with(i: int, key: str, value) -> bytes:
    plan = json.loads(_core.scripted_plan_json("home", "parallel"))
    plan["actions"][i][key] = value
    return json.dumps(plan).encode()


SCRIPTED = _core.scripted_plan_json("home", "parallel")

BAD_INPUTS = {
    "empty": (b"", "parse.empty"),
    "10k_spaces": (b" " * 10_000, "parse.empty"),
    "no_json": (b"Sorry, I can't do that.", "parse.no_json"),
    "two_objects": ((SCRIPTED + "\n" + SCRIPTED).encode(), "parse.multiple_objects"),
    "truncated": (SCRIPTED[: len(SCRIPTED) // 2].encode(), "parse.truncated"),
    "depth_129": (b'{"actions": ' + b"[" * 128 + b"]" * 128 + b"}", "parse.depth"),
    "number_out_of_range": (SCRIPTED.replace('"step":1', '"step":1e400', 1).encode(), "schema.range"),
    "step_beyond_u32": (SCRIPTED.replace('"step":1', '"step":4294967296', 1).encode(), "schema.range"),
    "step_string": (_with(0, "step", "1"), "schema.type"),
    "step_float": (_with(0, "step", 1.5), "schema.type"),
    "step_float_integral": (SCRIPTED.replace('"step":1', '"step":1.0', 1).encode(), "schema.type"),
    "extra_field": (_with(0, "speed", 2), "schema.extra_field"),
    "missing_field": (SCRIPTED.replace(',"params":{}', "", 1).encode(), "schema.missing_field"),
    "array": (("[" + SCRIPTED + "]").encode(), "schema.not_object"),
    "smart_quotes": (SCRIPTED.replace('"', "\u201c").encode(), "parse.syntax"),
    "invalid_utf8": (SCRIPTED.encode().replace(b"guider", b"guid\xff\xfe", 1), "parse.encoding"),
    "unknown_robot": (_with(0, "robot", "drone"), "robot.unknown"),
    "unknown_skill": (_with(2, "skill", "teleport"), "skill.unknown"),
    "unknown_target": (_with(1, "target", "pantry"), "target.unregistered"),
}


@pytest.mark.parametrize("name", sorted(BAD_INPUTS))
def test_bad_input_rejected_with_rule(name):
    data, rule = BAD_INPUTS[name]
    rc, out = validate(data)
    assert rc == 1
    assert out["accepted"] is False
    rules = [e["rule"] for e in out["errors"]]
    assert rule in rules, out
    assert all(e["message"] for e in out["errors"])


def test_unreadable_file(tmp_path):
    for path in (tmp_path / "missing.json", tmp_path):
        p = run_cli("validate", str(path), "--scene", "home", "--schedule", "parallel", "--json")
        assert p.returncode == 1 and b"Traceback" not in p.stderr
        assert json.loads(p.stdout)["errors"][0]["rule"] == "input.unreadable"


def test_prose_and_fences_accepted_with_notes():
    text = f"Here is the plan:\n```json\n{SCRIPTED}\n```\nDone."
    rc, out = validate(text.encode())
    assert rc == 0, out
    assert any("```json" in n for n in out["notes"])


def test_human_output_lists_rules():
    p = run_cli("validate", "-", "--scene", "home", "--schedule", "sequential", stdin=SCRIPTED.encode())
    assert p.returncode == 1
    assert b"[schedule.structure]" in p.stdout


@pytest.mark.parametrize("argv", [
    ["validate", "-", "--scene", "mars", "--schedule", "parallel"],
    ["validate", "-", "--scene", "home", "--schedule", "diagonal"],
    ["validate", "--scene", "home", "--schedule", "parallel"],
    ["validate", "-", "--schedule", "parallel"],
])
def test_wrong_command_line_exits_2(argv):
    p = run_cli(*argv, stdin=b"")
    assert p.returncode == 2
    assert b"Traceback" not in p.stderr


def test_mutation_test_cli():
    p = run_cli("mutation-test", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert [c["accepted"] for c in out["controls"]] == [True, True]
    assert len(out["mutants"]) == 32
    assert all(m["rejected"] and m["rules"] for m in out["mutants"])
    assert {k: (v["total"], v["rejected"]) for k, v in out["summary"]["by_category"].items()} == {
        "inventory": (10, 10), "structure": (8, 8), "target": (8, 8), "capability": (4, 4), "identity": (2, 2)}
    assert set(out["mutants"][0]) == {"id", "category", "schedule", "edit", "rejected", "rules"}
