"""JSON schema of one plan, derived from the scene registry and the selected schedule.

Used three ways: OpenAI ``response_format={"type": "json_schema", ...}`` (strict mode: every object
closed and every property required), Ollama ``format=<schema>``, and the llama.cpp grammar of the
embedded model. It constrains the *shape* — exactly four actions, canonical robot/skill/target ids
as enums, integer steps within the schedule's level count, ``params.destination`` only on carry —
while the validator (``_core.validate_plan``) still decides admissibility; a schema-shaped answer
can be rejected (e.g. the guider assigned to grasp). The schedule ``auto`` gets the union of both
schedules' schemas: they differ only in the step range, so its steps are 1..4 (the union of 1..3
and 1..4), and the validator decides which schedule the answer follows.
"""
from __future__ import annotations

from guidefetch.llm.prompts import SKILLS, check_schedule, scene_view
from guidefetch.vocab import AUTO, SCHEDULES

# nominal dependency levels per schedule (paper §4.1: parallel 2+1+1, sequential 1+1+1+1)
N_LEVELS = {"parallel": 3, "sequential": 4}
N_ACTIONS = 4


def _action_schema(robots, skills, targets, steps, params) -> dict:
    return {
        "type": "object",
        "properties": {
            "step": {"type": "integer", "enum": list(steps)},
            "robot": {"type": "string", "enum": list(robots)},
            "skill": {"type": "string", "enum": list(skills)},
            "target": {"type": "string", "enum": list(targets)},
            "params": params,
        },
        "required": ["step", "robot", "skill", "target", "params"],
        "additionalProperties": False,
    }


def plan_json_schema(scene: str, schedule: str) -> dict:
    check_schedule(schedule)
    view = scene_view(scene)
    # auto: the union of the schedules' step ranges (every other part of the schema is shared)
    steps = range(1, max(N_LEVELS[s] for s in (SCHEDULES if schedule == AUTO else (schedule,))) + 1)
    no_params = {"type": "object", "properties": {}, "required": [], "additionalProperties": False}
    carry_params = {
        "type": "object",
        "properties": {"destination": {"type": "string", "enum": [view.pickup, view.final]}},
        "required": ["destination"],
        "additionalProperties": False,
    }
    other_skills = [s for s in SKILLS if s != "carry"]
    action = {"anyOf": [
        _action_schema(view.robot_ids, other_skills, view.targets, steps, no_params),
        _action_schema(view.robot_ids, ["carry"], view.targets, steps, carry_params),
    ]}
    return {
        "title": f"guidefetch_plan_{scene}_{schedule}",
        "type": "object",
        "properties": {
            "actions": {"type": "array", "items": action, "minItems": N_ACTIONS, "maxItems": N_ACTIONS},
        },
        "required": ["actions"],
        "additionalProperties": False,
    }


def schema_name(scene: str, schedule: str) -> str:
    """Name for OpenAI's json_schema wrapper (``^[a-zA-Z0-9_-]{1,64}$``)."""
    return f"guidefetch_plan_{scene}_{schedule}"[:64]
