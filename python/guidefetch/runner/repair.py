"""Replanning (``--replan K``): repair requests, the scripted reference repair policy, and the
loop step that answers every waiting world before the batch steps on.

When a gate fails in a world with repairs left, the core suspends the failed branch and emits a
feedback event (``_core.Executor.feedback``: the failed actions with each gate's measurement and
threshold, every action's state, the robots' positions, the object's true pose, the attempt). The
runner then, before the next tick (planning is off the mission clock):

1. adds the robots' headings and the object's *observed* pose: the true pose with seeded Gaussian
   noise (:class:`ObservationNoise`, docs/SIM.md "Repair feedback");
2. asks the episode's plan source with a :class:`RepairRequest`: the scripted reference policy
   (:func:`scripted_repair`), the LLM, or a custom planner (the same ``Planner`` protocol as plans;
   its prompt is built from the plan prompt of the episode's scene and schedule);
3. validates the answer against the mission state (``_core.validate_repair``: rules
   ``repair.*`` and every plan rule on the effective plan) and compiles it;
4. resumes the world with the compiled plan (``Executor.apply_repair``) and re-aligns the arm to
   the observed handle pose where the repair grasps again, or gives up (an empty answer, a
   rejected one, or a planner error) and the world ends failed.

Every repair goes into the record's ``repairs``: trigger, answer, its normalized plan, validation,
the compiled action ids, and planning latency (not mission time).
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
import zlib
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from guidefetch import _core
from guidefetch.errors import ConfigError

REPAIR_HEADER = "Repair request: a gate failed during execution, and the mission is suspended."
REPAIR_FORMAT = (
    'Reply with one JSON object {"actions": [...]} listing only the actions still to run, in the required '
    'format, with the steps they have in the schedule. Do not repeat an action that succeeded or is running. '
    'A failed grasp may be repeated (the arm re-opens, re-stages and re-aligns to the observed object); other '
    'failed actions may not. Reply {"actions": []} to give up.'
)


@dataclasses.dataclass(frozen=True)
class ObservationNoise:
    """Seeded Gaussian noise of the object pose a repair request reports (docs/SIM.md, "Repair
    feedback"). Position: ``pos_sigma_m`` on each axis, from a stereo depth camera's published
    error (Intel RealSense D435: RMS depth error below 2 % at 2 m, 40 mm) scaled with the square of
    range to the arm's working distance of 0.5 m: 40 mm x (0.5 / 2)^2 = 2.5 mm. Heading:
    ``yaw_sigma_rad`` is what that position noise gives for a heading read from two points one cup
    diameter (60 mm) apart: sqrt(2) x 2.5 mm / 60 mm = 0.059 rad."""

    pos_sigma_m: float = 0.0025
    yaw_sigma_rad: float = 0.059

    def to_json(self) -> dict[str, float]:
        return dataclasses.asdict(self)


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

    @property
    def prompt(self) -> str:
        return "\n\n".join(f"[{m['role']}]\n{m['content']}" for m in self.messages)


def _yaw_of(q) -> float:
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _tilt_deg(q) -> float:
    w, x, y, z = (float(v) for v in q)
    return math.degrees(2 * math.atan2(math.hypot(x, y), math.hypot(w, z)))


def scripted_repair(request: RepairRequest, tilt_max_deg: float) -> str:
    """The scripted reference repair policy. Where every failed action is a grasp (its contact,
    lift or hold gate) and the observed object is upright (tilt within ``tilt_max_deg``, the hold
    gate's bound), it re-runs the failed grasp and everything not yet run: the grasp skill
    re-opens the jaw, re-stages the arm and re-aligns it to the observed handle pose. Otherwise it
    gives up: a transport skill allows no retry (the route shield would repeat the same motion),
    and a toppled object cannot be grasped by this grasp law."""
    fb = request.feedback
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


class Repairs:
    """The repair step of one batch (module doc). ``items``: the batch's worlds (``episode``,
    ``plan`` with ``compiled``); ``source(world, request) -> text``: the plan source of each world."""

    def __init__(self, ex, be, episodes: list, compiled: list[str], source: Callable[[int, RepairRequest], str],
                 noise: ObservationNoise, gates: dict, labels: list[str]):
        self.ex, self.be = ex, be
        self.episodes = episodes
        self.current = [json.loads(c) if c else None for c in compiled]
        self.source = source
        self.noise = noise
        self.gates = gates
        self.labels = labels
        self.log: list[list[dict]] = [[] for _ in episodes]

    def observe(self, w: int, fb: dict) -> dict:
        """The robots' poses and the object's observed pose (seeded by episode and attempt)."""
        e = self.episodes[w]
        rng = np.random.default_rng([zlib.crc32(e.id.encode()), int(fb["attempt"])])
        p = np.asarray(fb["object_pose"], dtype=float)
        d = rng.normal(0.0, self.noise.pos_sigma_m, 3)
        dyaw = float(rng.normal(0.0, self.noise.yaw_sigma_rad))
        yaws = self.be.robot_yaw(w)
        robots = {r: {"x": float(xy[0]), "y": float(xy[1]), "yaw": float(yaws[i])}
                  for i, (r, xy) in enumerate(zip(_core.ROBOTS, fb["robots_xy"]))}
        observed = {"x": float(p[0] + d[0]), "y": float(p[1] + d[1]), "z": float(p[2] + d[2]),
                    "yaw": float(_yaw_of(p[3:]) + dyaw), "tilt_deg": float(_tilt_deg(p[3:]))}
        return {k: v for k, v in fb.items() if k not in ("object_pose", "robots_xy")} | {
            "robots": robots, "object_observed": observed}

    def resolve(self) -> int:
        """Answer every waiting world; returns how many were answered."""
        fbs = self.ex.feedback()
        for fb in fbs:
            self._one(int(fb["world"]), fb)
        return len(fbs)

    def _one(self, w: int, fb_raw: dict) -> None:
        e = self.episodes[w]
        fb = self.observe(w, fb_raw)
        plan = self.current[w]
        assert plan is not None, "a world that waits for a repair was simulated, so it has a plan"
        req = RepairRequest(scene=e.scene, schedule=e.schedule if e.schedule != "auto" else self.be.worlds[w].schedule,
                            seed=e.seed, episode_id=e.id, attempt=int(fb["attempt"]), feedback=fb, plan=plan,
                            messages=(), schema={}, planner=self.labels[w])
        if self.labels[w] != "scripted":
            req = dataclasses.replace(req, messages=repair_messages(req.scene, req.schedule, e.seed, fb, plan),
                                      schema=repair_schema(req.scene, req.schedule))
        t0 = time.perf_counter()
        error = None
        try:
            text = self.source(w, req)
        except Exception as exc:  # noqa: BLE001 - a planner's failure is recorded, and the episode gives up
            text, error = None, f"{type(exc).__name__}: {exc}"
        latency = time.perf_counter() - t0
        entry: dict[str, Any] = {"attempt": req.attempt, "trigger": fb, "source": self.labels[w],
                                 "answer": text if text is None else text[:65536], "latency_s": latency}
        if error is not None or text is None:
            entry |= {"decision": "give_up", "accepted": False, "errors": [{"rule": "repair.planner_error",
                                                                         "message": error or "no answer"}],
                      "actions": None}
            self.ex.apply_repair(w, None)
        else:
            out = json.loads(_core.validate_repair(text, json.dumps(plan), json.dumps(fb), req.scene, req.schedule))
            entry |= {"decision": out["decision"], "accepted": out["accepted"], "errors": out["errors"],
                      "plan": out["plan"]}
            if out["decision"] == "repair" and out["accepted"]:
                compiled = out["compiled"]
                self.ex.apply_repair(w, json.dumps(compiled))
                self.current[w] = compiled
                entry["actions"] = [a["id"] for a in compiled["actions"]]
                states = {a["id"]: a["state"] for a in fb["actions"]}
                if any(a["skill"] == "grasp" and states.get(a["id"]) is None for a in compiled["actions"]):
                    o = fb["object_observed"]
                    self.be.realign(w, (o["x"], o["y"], o["z"]), o["yaw"])
            else:
                entry["actions"] = None
                self.ex.apply_repair(w, None)
        self.log[w].append(entry)


def check_replan(replan: Any) -> int:
    from guidefetch.errors import argument

    if isinstance(replan, bool) or not isinstance(replan, int) or not 0 <= replan <= 16:
        raise ConfigError(f"{argument('replan')}: expected an integer 0..16 (repairs per episode), found {replan!r}")
    return replan
