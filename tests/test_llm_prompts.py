"""Prompts, templates and the registry-derived plan schema."""
from __future__ import annotations

import json

import pytest

from guidefetch import _core
from guidefetch.errors import ConfigError
from guidefetch.llm.prompts import SKILLS, build_prompt, reask_message, scene_view
from guidefetch.llm.schema import N_LEVELS, plan_json_schema
from guidefetch.llm.templates import PARAPHRASES, TEMPLATES

SCENES = tuple(_core.scenes())
SCHEDULES = ("sequential", "parallel")


def conforms(value, schema) -> bool:
    """The JSON-schema subset plan_json_schema uses (type, enum, properties, required,
    additionalProperties false, anyOf, items, minItems, maxItems)."""
    if "anyOf" in schema:
        return any(conforms(value, s) for s in schema["anyOf"])
    t = schema.get("type")
    types = {"object": dict, "array": list, "string": str}
    if t == "integer":
        if not isinstance(value, int) or isinstance(value, bool):
            return False
    elif t in types and not isinstance(value, types[t]):
        return False
    if "enum" in schema and value not in schema["enum"]:
        return False
    if t == "object":
        props = schema.get("properties", {})
        if any(k not in value for k in schema.get("required", [])):
            return False
        if schema.get("additionalProperties") is False and set(value) - set(props):
            return False
        return all(conforms(value[k], props[k]) for k in value if k in props)
    if t == "array":
        if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", len(value)):
            return False
        return all(conforms(v, schema["items"]) for v in value)
    return True


def test_scenes_are_the_papers():
    assert set(SCENES) == {"home", "supermarket", "hospital"}


@pytest.mark.parametrize("schedule", SCHEDULES)
def test_four_distinct_templates_rotated_by_seed(schedule):
    assert len(TEMPLATES[schedule]) == 4 and len(set(TEMPLATES[schedule])) == 4
    texts = [build_prompt("home", schedule, seed).instruction for seed in range(8)]
    assert texts[:4] == texts[4:] and len(set(texts[:4])) == 4
    assert [build_prompt("home", schedule, s).template_id for s in range(8)] == ["t0", "t1", "t2", "t3"] * 2


@pytest.mark.parametrize("schedule", SCHEDULES)
def test_every_wording_names_the_subgoals(schedule):
    # semantic equivalence, checked where it can be: every wording names both stations and the object
    view = scene_view("supermarket")
    for k, _ in enumerate(TEMPLATES[schedule]):
        text = build_prompt("supermarket", schedule, k).instruction
        for ident in view.targets:
            assert ident.replace("_", " ") in text, (schedule, k, ident)
        assert "fetcher" in text or "fetch robot" in text
    for k, _ in enumerate(PARAPHRASES[schedule]):
        p = build_prompt("supermarket", schedule, paraphrase=k)
        assert p.template_id == f"p{k}"
        assert p.instruction not in {build_prompt("supermarket", schedule, s).instruction for s in range(4)}
        for ident in view.targets:
            assert ident.replace("_", " ") in p.instruction


@pytest.mark.parametrize("scene", ["home", "supermarket", "hospital"])
@pytest.mark.parametrize("schedule", SCHEDULES)
def test_prompt_lists_robots_skills_targets_schedule_and_format(scene, schedule):
    reg = json.loads(_core.registry_json(scene))
    user = build_prompt(scene, schedule, 3).messages[1]["content"]
    for r in reg["robots"]:
        assert f"- {r['id']} ({r['class']}): can {', '.join(r['capabilities'])}" in user
    assert f"Permitted skills: {', '.join(SKILLS)}." in user
    for s in reg["stations"]:
        assert f"- {s['id']}: {s['kind']} station" in user
    assert f"- {reg['objects'][0]['id']}: the task object" in user
    assert f"Selected schedule: {schedule}" in user
    other = "parallel" if schedule == "sequential" else "sequential"
    assert f"Selected schedule: {other}" not in user
    assert '{"actions": [{"step": <integer>' in user and '"destination"' in user
    # the prompt never contains the answer: no registered id appears in a filled JSON action
    assert '"target": "' + reg["stations"][0]["id"] not in user


def test_free_text_instruction_and_bad_wording_choices():
    p = build_prompt("home", "parallel", 2, instruction="  Bring the mug to the sofa, both robots go.  ")
    assert p.template_id == "custom" and p.instruction == "Bring the mug to the sofa, both robots go."
    assert "Instruction: Bring the mug to the sofa, both robots go." in p.text
    with pytest.raises(ConfigError, match="paraphrase: expected 0..2"):
        build_prompt("home", "parallel", paraphrase=7)
    with pytest.raises(ConfigError, match="schedule: expected one of"):
        build_prompt("home", "concurrent")
    with pytest.raises(ConfigError, match="non-empty"):
        build_prompt("home", "parallel", instruction=" ")


def test_prompt_hash_is_stable_and_wording_sensitive():
    a, b = build_prompt("home", "parallel", 0), build_prompt("home", "parallel", 0)
    assert a.sha256 == b.sha256 and len(a.sha256) == 64
    assert build_prompt("home", "parallel", 1).sha256 != a.sha256
    assert build_prompt("hospital", "parallel", 0).sha256 != a.sha256


@pytest.mark.parametrize("scene", ["home", "supermarket", "hospital"])
@pytest.mark.parametrize("schedule", SCHEDULES)
def test_schema_enums_come_from_the_registry_and_admit_the_scripted_plan(scene, schedule):
    reg = json.loads(_core.registry_json(scene))
    schema = plan_json_schema(scene, schedule)
    arr = schema["properties"]["actions"]
    assert arr["minItems"] == arr["maxItems"] == 4
    branches = arr["items"]["anyOf"]
    targets = {s["id"] for s in reg["stations"]} | {o["id"] for o in reg["objects"]}
    for b in branches:
        p = b["properties"]
        assert set(p["robot"]["enum"]) == {r["id"] for r in reg["robots"]}
        assert set(p["target"]["enum"]) == targets
        assert p["step"]["enum"] == list(range(1, N_LEVELS[schedule] + 1))
    assert {s for b in branches for s in b["properties"]["skill"]["enum"]} == set(SKILLS)
    carry = next(b for b in branches if b["properties"]["skill"]["enum"] == ["carry"])
    assert carry["properties"]["params"]["required"] == ["destination"]
    scripted = json.loads(_core.scripted_plan_json(scene, schedule))
    assert conforms(scripted, schema)
    # shape violations the schema must exclude
    bad = json.loads(json.dumps(scripted))
    del bad["actions"][3]["params"]["destination"]
    assert not conforms(bad, schema)
    bad = json.loads(json.dumps(scripted))
    bad["actions"] = bad["actions"][:3]
    assert not conforms(bad, schema)
    bad = json.loads(json.dumps(scripted))
    bad["actions"][0]["step"] = "1"
    assert not conforms(bad, schema)
    bad = json.loads(json.dumps(scripted))
    bad["actions"][0]["robot"] = "robot_guider"  # an alias, not the canonical id
    assert not conforms(bad, schema)
    bad = json.loads(json.dumps(scripted))
    bad["actions"][1]["note"] = "x"
    assert not conforms(bad, schema)


def test_reask_lists_every_message():
    errs = [{"rule": "schema.type", "message": "actions[0].step must be an integer"},
            {"rule": "capability.skill", "message": "guider cannot carry"}]
    text = reask_message(errs)
    assert "[schema.type] actions[0].step must be an integer" in text
    assert "[capability.skill] guider cannot carry" in text
