"""Python API of the plan core (guidefetch._core): shapes of the JSON that crosses the boundary
and the mapping of core errors to guidefetch.errors."""
from __future__ import annotations

import json

import pytest

from guidefetch import SCENES, _core
from guidefetch.errors import ConfigError, PlanParseError, PlanValidationError, RecordError, RegistryError


def test_registry_json_shape():
    for scene in SCENES:
        reg = json.loads(_core.registry_json(scene))
        assert reg["scene"] == scene
        assert {r["id"] for r in reg["robots"]} == {"guider", "fetcher"}
        assert sorted(s["kind"] for s in reg["stations"]) == ["final", "pickup"]
        assert reg["objects"][0]["id"] == "handled_cup"
        assert {s["id"] for s in reg["skills"]} == {"navigate", "move", "grasp", "carry"}
        assert "geometry" in reg
    assert _core.scenes() == list(SCENES)


def test_unknown_scene_error_lists_valid_names():
    with pytest.raises(RegistryError) as e:
        _core.registry_json("moon")
    for s in SCENES:
        assert s in str(e.value)
    assert e.value.violations and e.value.violations[0]["rule"] == "registry"


def test_parse_plan_returns_plan_and_notes():
    text = "Plan:\n" + _core.scripted_plan_json("home", "parallel").replace('"guider"', '"Go2"')
    out = json.loads(_core.parse_plan(text, "home"))
    assert out["plan"] == json.loads(_core.scripted_plan_json("home", "parallel"))
    assert any("Go2" in n for n in out["notes"]) and any("prose before" in n for n in out["notes"])


def test_parse_errors_raise_plan_parse_error():
    with pytest.raises(PlanParseError) as e:
        _core.parse_plan("   ", "home")
    assert isinstance(e.value, ValueError)
    assert e.value.rules == ["parse.empty"]
    with pytest.raises(PlanParseError) as e:
        _core.parse_plan_bytes(b"\xff", "home")
    assert e.value.rules == ["parse.encoding"]


def test_validate_plan_never_raises_for_bad_plans():
    for text in ["", "{", "[1]", '{"actions": []}', "x" * 1000]:
        out = json.loads(_core.validate_plan(text, "home", "parallel"))
        assert out["accepted"] is False and out["errors"] and out["levels"] is None
        assert set(out) == {"accepted", "plan", "errors", "notes", "levels"}
    with pytest.raises(ConfigError):
        _core.validate_plan("{}", "home", "diagonal")


def test_validate_plan_keeps_normalized_plan_when_rejected():
    out = json.loads(_core.validate_plan(_core.scripted_plan_json("home", "parallel"), "home", "sequential"))
    assert out["accepted"] is False and out["plan"] is not None


def test_compile_plan_shape():
    plan = _core.scripted_plan_json("hospital", "parallel")
    out = json.loads(_core.compile_plan(plan, "parallel"))
    assert [a["id"] for a in out["actions"]] == ["a1-guider-navigate", "a2-fetcher-move", "a3-fetcher-grasp",
                                                 "a4-fetcher-carry"]
    assert [a["deps"] for a in out["actions"]] == [[], [], ["a2-fetcher-move"], ["a3-fetcher-grasp"]]
    assert set(out["actions"][0]) == {"id", "step", "robot", "skill", "target", "params", "deps"}
    with pytest.raises(PlanValidationError) as e:
        _core.compile_plan(plan, "sequential")
    assert e.value.rules == ["schedule.structure"]
    with pytest.raises(PlanParseError):
        _core.compile_plan("not json", "parallel")


def test_check_record_errors():
    with pytest.raises(RecordError):
        _core.check_record('{"schema_version": 2}')
    with pytest.raises(RecordError):
        _core.check_record("{")
