"""Repair requests (``--replan K``): what a plan source is asked after a failed gate, and the
scripted reference repair policy. The runner's repair step (:mod:`guidefetch.runner.repair`)
builds the requests, validates the answers against the mission state and resumes the executor.

A repair request goes through the same planner protocol as a plan: a :class:`~guidefetch.planners.Planner`
is called with a :class:`RepairRequest` instead of a ``PlanRequest`` (``isinstance`` tells them
apart); the LLM is sent ``messages`` (the episode's plan prompt, then a repair section) with
``schema`` (the plan schema allowing 0 to 4 actions), and answers with the actions still to run,
or ``{"actions": []}`` to give up.
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["REPAIR_FORMAT", "REPAIR_HEADER", "RepairRequest", "quat_tilt_deg", "quat_yaw", "repair_messages",
           "repair_schema", "scripted_repair"]

REPAIR_HEADER = "Repair request: a gate failed during execution, and the mission is suspended."
REPAIR_FORMAT = (
    'Reply with one JSON object {"actions": [...]} listing only the actions still to run, in the required '
    'format, with the steps they have in the schedule. Do not repeat an action that succeeded or is running. '
    'A failed grasp may be repeated (the arm re-opens, re-stages and re-aligns to the observed object); other '
    'failed actions may not. Reply {"actions": []} to give up.'
)


@dataclasses.dataclass(frozen=True)
class RepairRequest:
    """One request for a repair: the feedback, the current plan, and the prompt of an LLM.

    ``feedback``: the executor's feedback event with ``robots`` (x, y, yaw per robot) and
    ``object_observed`` (x, y, z, yaw: the noisy pose; the true pose is not given). ``plan``: the
    world's current compiled plan. ``messages`` / ``schema``: what an LLM is sent (the plan prompt
    of this scene and schedule, then the repair section)."""

    scene: str
    schedule: str
    seed: int
    episode_id: str
    attempt: int
    feedback: Mapping[str, Any]
    plan: Mapping[str, Any]
    messages: tuple[Mapping[str, str], ...]
    schema: Mapping[str, Any]
    planner: str = "scripted"
    gates: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """The run's gate configuration (every threshold, units in the names)."""

    @property
    def prompt(self) -> str:
        return "\n\n".join(f"[{m['role']}]\n{m['content']}" for m in self.messages)


def quat_yaw(q) -> float:
    """Heading (rad) of a quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_tilt_deg(q) -> float:
    """Angle (deg) between the body z-axis of a quaternion (w, x, y, z) and world z."""
    w, x, y, z = (float(v) for v in q)
    return math.degrees(2 * math.atan2(math.hypot(x, y), math.hypot(w, z)))


def scripted_repair(request: RepairRequest, tilt_max_deg: float | None = None) -> str:
    """The scripted reference repair policy. Where every failed action is a grasp (its contact,
    lift or hold gate) and the observed object is upright (tilt within ``tilt_max_deg``, the hold
    gate's bound; default: the request's ``gates["tilt_max_deg"]``), it re-runs the failed grasp
    and everything not yet run: the grasp skill re-opens the jaw, re-stages the arm and re-aligns
    it to the observed handle pose. Otherwise it gives up: a transport skill allows no retry (the
    route shield would repeat the same motion), and a toppled object cannot be grasped by this
    grasp law."""
    fb = request.feedback
    if tilt_max_deg is None:
        from guidefetch import _core

        tilt_max_deg = float((json.loads(_core.gate_config_json()) | dict(request.gates))["tilt_max_deg"])
    if any(f["skill"] != "grasp" for f in fb["failed"]):
        return json.dumps({"actions": []})
    if fb["object_observed"]["tilt_deg"] > tilt_max_deg:
        return json.dumps({"actions": []})
    states = {a["id"]: a["state"] for a in fb["actions"]}
    todo = [a for a in request.plan["actions"] if states.get(a["id"]) in ("failed", "pending")]
    return json.dumps({"actions": [{"step": a["step"], "robot": a["robot"], "skill": a["skill"], "target": a["target"],
                                    "params": a.get("params", {})} for a in todo]})


def repair_messages(scene: str, schedule: str, seed: int, fb: Mapping[str, Any], plan: Mapping[str, Any]
                    ) -> tuple[dict[str, str], ...]:
    """The repair prompt: the episode's plan prompt (same templates), then the repair section."""
    from guidefetch.llm.prompts import SYSTEM_MESSAGE, build_prompt

    base = build_prompt(scene, schedule, seed).messages[1]["content"]
    states = {a["id"]: a["state"] for a in fb["actions"]}
    lines = [REPAIR_HEADER, f"Repair {fb['attempt']}.", "Failed:"]
    for f in fb["failed"]:
        gates = "; ".join(f"{g['gate']}: measured {g['measurement']}, threshold {g['threshold']} "
                          f"({g['threshold_field']})"
                          for g in f["gates"])
        lines.append(f"- step {next((a['step'] for a in plan['actions'] if a['id'] == f['action']), '?')} "
                     f"{f['robot']} {f['skill']} {f['target']} at t = {f['time_s']:.3f} s: {gates}")
    lines.append("Current plan and state:")
    for a in plan["actions"]:
        lines.append(f"- step {a['step']} {a['robot']} {a['skill']} {a['target']}: {states.get(a['id'], 'pending')}")
    lines.append("Robots: " + "; ".join(f"{r} at ({p['x']:.3f}, {p['y']:.3f}) m heading {p['yaw']:.3f} rad"
                                        for r, p in fb["robots"].items()))
    o = fb["object_observed"]
    lines.append(f"Object (observed): ({o['x']:.3f}, {o['y']:.3f}, {o['z']:.3f}) m, heading {o['yaw']:.3f} rad, "
                 f"tilt {o['tilt_deg']:.1f} deg.")
    lines.append(REPAIR_FORMAT)
    user = base + "\n\n" + "\n".join(lines)
    return ({"role": "system", "content": SYSTEM_MESSAGE}, {"role": "user", "content": user})


def repair_schema(scene: str, schedule: str) -> dict:
    """The plan schema with 0 to 4 actions (an empty list gives up)."""
    from guidefetch.llm.schema import plan_json_schema

    s = json.loads(json.dumps(plan_json_schema(scene, schedule)))
    s["properties"]["actions"]["minItems"] = 0
    s["title"] = s["title"].replace("plan", "repair", 1)
    return s


