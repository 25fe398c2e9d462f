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
4. resumes the world with the compiled plan (``Executor.apply_repair``), or gives up (an empty
   answer, a rejected one, or a planner error) and the world ends failed. A repair's grasp
   re-opens the jaw and re-stages from where the arm is (``restage``); when its STAGE ends, the
   object is observed again (the object has settled once the jaw opened) and the arm re-aligned to
   that observed handle pose (``realign``, :meth:`Repairs.realign_due`), then it grasps again.

Every repair goes into the record's ``repairs``: trigger, answer, its normalized plan, validation,
the compiled action ids, and planning latency (not mission time).
"""
from __future__ import annotations

import dataclasses
import json
import time
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np

from guidefetch import _core
from guidefetch.errors import ConfigError, GuideFetchError
from guidefetch.repairs import RepairRequest, quat_tilt_deg, quat_yaw, repair_messages, repair_schema

REALIGN_MODES = ("observed", "registered")


@dataclasses.dataclass(frozen=True)
class ObservationNoise:
    """Seeded Gaussian noise of the object pose a repair request reports (docs/SIM.md, "Repair
    feedback"). Position: ``pos_sigma_m`` on each axis, from a stereo depth camera's published
    error (Intel RealSense D435: RMS depth error below 2 % at 2 m, 40 mm) scaled with the square of
    range to the arm's working distance of 0.5 m: 40 mm x (0.5 / 2)^2 = 2.5 mm. Heading:
    ``yaw_sigma_rad`` is what that position noise gives for a heading read from two points one cup
    diameter (60 mm) apart: sqrt(2) x 2.5 mm / 60 mm = 0.059 rad.

    ``realign``: what a repair's grasp aims at once it has re-staged: ``"observed"`` (the default:
    the handle of the cup as observed then) or ``"registered"`` (the registered handle pose, as the
    first grasp: a plain retry, the ablation of the re-alignment)."""

    pos_sigma_m: float = 0.0025
    yaw_sigma_rad: float = 0.059
    realign: str = "observed"

    def __post_init__(self) -> None:
        if self.realign not in REALIGN_MODES:
            from guidefetch.errors import argument

            raise ConfigError(f"{argument('repair_align')}: expected one of {', '.join(REALIGN_MODES)}, "
                              f"found {self.realign!r}")

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class Repairs:
    """The repair step of one batch (module doc). ``items``: the batch's worlds (``episode``,
    ``plan`` with ``compiled``); ``source(world, request) -> text`` (or ``(text, llm)``, the model's
    answer metadata for the record's ``repairs[].llm``): the plan source of each world."""

    def __init__(self, ex, be, episodes: list, compiled: list[str], source: Callable[[int, RepairRequest], str],
                 noise: ObservationNoise, gates: dict, labels: list[str], realign: list[str] | None = None):
        self.ex, self.be = ex, be
        self.episodes = episodes
        self.current = [json.loads(c) if c else None for c in compiled]
        self.source = source
        self.noise = noise
        self.gates = gates
        self.labels = labels
        self.log: list[list[dict]] = [[] for _ in episodes]
        self.pending: dict[int, dict] = {}      # repaired worlds to re-align when their APPROACH starts
        self.realign = realign or [noise.realign] * len(episodes)     # per world: observed | registered

    def _noisy(self, w: int, pose, attempt: int, look: int) -> dict:
        """The observed pose of a true pose ``[x, y, z, qw, qx, qy, qz]``: position and heading with
        the seeded noise (seeded by episode, attempt and ``look``: 0 the feedback, 1 the re-alignment);
        the tilt as it is (docs/SIM.md, "Repair feedback")."""
        rng = np.random.default_rng([zlib.crc32(self.episodes[w].id.encode()), attempt, look])
        p = np.asarray(pose, dtype=float)
        d = rng.normal(0.0, self.noise.pos_sigma_m, 3)
        dyaw = float(rng.normal(0.0, self.noise.yaw_sigma_rad))
        return {"x": float(p[0] + d[0]), "y": float(p[1] + d[1]), "z": float(p[2] + d[2]),
                "yaw": float(quat_yaw(p[3:]) + dyaw), "tilt_deg": float(quat_tilt_deg(p[3:]))}

    def observe(self, w: int, fb: dict) -> dict:
        """The feedback with the robots' poses and the object's observed pose in place of the true one."""
        yaws = self.be.robot_yaw(w)
        robots = {r: {"x": float(xy[0]), "y": float(xy[1]), "yaw": float(yaws[i])}
                  for i, (r, xy) in enumerate(zip(_core.ROBOTS, fb["robots_xy"]))}
        observed = self._noisy(w, fb["object_pose"], int(fb["attempt"]), 0)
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
                            messages=(), schema={}, planner=self.labels[w], gates=dict(self.gates))
        if self.labels[w] != "scripted":
            req = dataclasses.replace(req, messages=repair_messages(req.scene, req.schedule, e.seed, fb, plan),
                                      schema=repair_schema(req.scene, req.schedule))
        t0 = time.perf_counter()
        error = None
        meta = None
        try:
            answer = self.source(w, req)
            text, meta = answer if isinstance(answer, tuple) else (answer, None)
            if not isinstance(text, str):
                raise TypeError(f"a planner answers a repair request with a str, found {type(text).__name__}")
        except Exception as exc:  # noqa: BLE001 - a planner's failure is recorded, and the episode gives up
            text, error = None, f"{type(exc).__name__}: {exc}"
        latency = time.perf_counter() - t0
        entry: dict[str, Any] = {"attempt": req.attempt, "trigger": fb, "source": self.labels[w],
                                 "answer": text if text is None else text[:65536], "latency_s": latency}
        if meta is not None:
            entry["llm"] = meta
        if error is not None or text is None:
            entry |= {"decision": "give_up", "accepted": False, "errors": [{"rule": "repair.planner_error",
                                                                         "message": error or "no answer"}],
                      "actions": None}
            self.ex.apply_repair(w, None)
        else:
            out = json.loads(_core.validate_repair(text, json.dumps(plan), json.dumps(fb), req.scene, req.schedule))
            entry |= {"decision": out["decision"], "accepted": out["accepted"], "errors": out["errors"],
                      "plan": out["plan"]}
            loaded = False
            if out["decision"] == "repair" and out["accepted"]:
                compiled = out["compiled"]
                try:
                    self.ex.apply_repair(w, json.dumps(compiled))
                    loaded = True
                except GuideFetchError as exc:       # the executor's loader refused it (rules execute.*)
                    entry |= {"accepted": False, "errors": list(out["errors"]) + [
                        {"rule": v.get("rule", "execute"), "message": v.get("message", str(exc))}
                        for v in (getattr(exc, "violations", None) or [{"message": str(exc)}])]}
            if loaded:
                self.current[w] = compiled
                entry["actions"] = [a["id"] for a in compiled["actions"]]
                states = {a["id"]: a["state"] for a in fb["actions"]}
                if any(a["skill"] == "grasp" and states.get(a["id"]) is None for a in compiled["actions"]):
                    self.be.restage(w)          # STAGE from where the arm is; realigned as APPROACH starts
                    if self.realign[w] == "observed":
                        self.pending[w] = entry
                    else:                       # "registered": the first alignment's keyframes stay
                        entry["realigned_to"] = None
            else:
                entry["actions"] = None
                self.ex.apply_repair(w, None)
        self.log[w].append(entry)

    def realign_due(self, commands: dict, snapshot: np.ndarray) -> None:
        """Re-align the repaired worlds whose grasp has re-opened and re-staged (its fetcher enters
        APPROACH with the next tick) to the object as observed now: its pose in the last row of
        ``snapshot`` with the seeded noise (seeded by episode, attempt and this second look)."""
        from guidefetch.vocab import SNAPSHOT_FIELDS, Mode

        if not self.pending:
            return
        f = {n: i for i, n in enumerate(SNAPSHOT_FIELDS)}
        for w in [w for w in self.pending if int(commands["mode"][w, 1]) == int(Mode.APPROACH)]:
            entry = self.pending.pop(w)
            row = snapshot[w, -1]
            pose = [float(row[f[k]]) for k in ("object_x", "object_y", "object_z", "object_qw", "object_qx",
                                                "object_qy", "object_qz")]
            o = self._noisy(w, pose, int(entry["attempt"]), 1)
            self.be.realign(w, (o["x"], o["y"], o["z"]), o["yaw"])
            entry["realigned_to"] = o | {"time_s": float(row[f["time_s"]])}


def check_replan(replan: Any) -> int:
    from guidefetch.errors import argument

    if isinstance(replan, bool) or not isinstance(replan, int) or not 0 <= replan <= 16:
        raise ConfigError(f"{argument('replan')}: expected an integer 0..16 (repairs per episode), found {replan!r}")
    return replan
