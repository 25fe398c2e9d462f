"""Stepping modes: which worlds a tick advances, and which of those the physics steps.

``full`` steps every active world by physics at every tick (the reference). ``event`` steps by
physics only the fetcher's manipulation window (STAGE, APPROACH, CLOSE, LIFT, HOLD); every other
phase is kinematic in the mission models, so its snapshot rows are computed, not simulated:

- both robot roots are transported along their routes by the route shield (mocap, collision
  response off), which the backends already compute on the host or in kernels;
- the legs collide with nothing, so nothing any gate reads depends on their joint state;
- the arm is servoed at its stow pose with gravity compensation, and the root turns only about
  the vertical, so the arm's joint state is that of the last simulated row: the end effector moves
  rigidly with the fetcher's root;
- before the window the cup rests on its support (its pose, contacts and separation are those of
  the last simulated row: the end of stabilization); after the hold it is synchronized to the end
  effector (paper 4.3), so it moves rigidly with the fetcher's root too.

:func:`rigid_rows` builds such rows from a world's last simulated row (its *anchor*); both
backends use it. Each world keeps its own mission clock.

:class:`EventSchedule` lands work as it goes while still stepping the windows' physics in groups
(on a GPU every physics tick is a launch). Each tick it advances, kinematically, every active
world outside its window: the worlds before it and the worlds after it (CARRY and on), which run
on to their ends, so their records land when they end. A world that enters its window stops
advancing (its clock, modes and state wait) and joins the *waiting* worlds. When no group is
running, the waiting worlds are released as one group if they are at least ``group_min``
(default ``max(1, ceil(GROUP_FRACTION * nworld))``, 2 % of the batch), or no world is left before
its window, or ``wait_s`` (``GROUP_WAIT_S``, 30 s) of wall time (``clock``) have passed since the
last release or the last episode end. A released group is stepped by physics until all its worlds
have left their windows; worlds entering theirs meanwhile wait for the next group. A world's rows
depend only on its own state, so the grouping changes nothing in the records, only when they land
(``tests/test_event_grouping.py`` runs the same episodes grouped and as one group).

``jump`` keeps ``event``'s physics and moves its kinematic ticks into the core: each loop
iteration first runs every active world outside its window through its kinematic ticks to its next
event, in one core call (``core/src/kinematic.rs``, through the backend's ``jump``): its fetcher
enters the window, or the world ends. The host loop therefore ticks only the window groups' physics;
every other tick costs the core a few microseconds a world. The core repeats exactly ``event``'s kinematic
tick (transport, gait phase, clock, rigid rows, executor), so the records equal ``event``'s. Since
every world reaches its window in the first call, a group is at most ``group_max`` worlds (the
backend's ``window_group_max``: on the CPU backend an eighth of the batch, at most 256 worlds), so
that records land group by group and an interrupted run keeps most of its episodes.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from guidefetch.sim.control import controllers
from guidefetch.vocab import SNAPSHOT_FIELDS, Mode

_FIELDS = {f: i for i, f in enumerate(SNAPSHOT_FIELDS)}

STEPPING_MODES = ("full", "event", "jump")
WINDOW_MODES = (Mode.STAGE, Mode.APPROACH, Mode.CLOSE, Mode.LIFT, Mode.HOLD)
_IN_WINDOW = controllers.mode_table(WINDOW_MODES)


JUMP_BACKENDS = ("cpu",)    # backends with a ``jump`` (the warp backend's transport lives on the device)


def default_stepping(backend: str, gait: str = "scripted") -> str:
    """The stepping mode a run gets when it names none: ``jump`` where the backend has it,
    ``event`` elsewhere (both shown equal to ``full``: BENCHMARKS.md, "Stepping modes"), and
    ``full`` for policy gaits, whose legs must be simulated throughout."""
    if gait != "scripted":
        return "full"
    return "jump" if backend in JUMP_BACKENDS else "event"


# Modes whose records are equal (tests/test_jump_stepping.py), by the mode they are equal to: a
# run's resume compares configurations through this, so a run written in one resumes in the other.
SAME_RECORDS = {"jump": "event"}


def same_records_stepping(config):
    """``config`` (a run configuration dict) with its ``stepping`` mapped through SAME_RECORDS
    (a copy; anything else is returned as it is)."""
    if isinstance(config, dict) and config.get("stepping") in SAME_RECORDS:
        return config | {"stepping": SAME_RECORDS[config["stepping"]]}
    return config


def check_stepping(stepping: str, gait: str = "scripted", backend: str | None = None) -> str:
    """The stepping mode, or a ConfigError saying what was expected."""
    from guidefetch.errors import ConfigError, argument

    name = argument("stepping")          # the API's stepping=, the CLI's --stepping
    if stepping not in STEPPING_MODES:
        raise ConfigError(f"{name}: expected one of {', '.join(STEPPING_MODES)}; found {stepping!r}")
    if stepping in ("event", "jump") and gait != "scripted":
        raise ConfigError(f"{name} {stepping!r} computes the legs kinematically outside the manipulation window, "
                          f"but gait {gait!r} needs them simulated (its observations are the measured leg state): "
                          f"use {name} 'full' with policy gaits")
    if stepping == "jump" and backend is not None and backend not in JUMP_BACKENDS:
        raise ConfigError(f"{name} 'jump': expected a backend that runs the kinematic ticks in the core "
                          f"({', '.join(JUMP_BACKENDS)}); found {backend!r}: use {name} 'event' with it")
    return stepping


def in_window(commands: dict[str, np.ndarray]) -> np.ndarray:
    """``(nworld,)`` True where the world is active and its fetcher is in the manipulation window."""
    return commands["active"] & _IN_WINDOW[commands["mode"][:, 1]]


GROUP_FRACTION = 0.02       # a window group of at least 2 % of the batch's worlds ...
GROUP_WAIT_S = 30.0         # ... or whatever waits after 30 s of wall time without a release or an episode end


class EventSchedule:
    """Per tick, the worlds to advance and the worlds among them to step by physics (module doc).

    ``group_min`` (default ``max(1, ceil(GROUP_FRACTION * nworld))``): the waiting worlds that
    release a group; ``nworld`` holds every window until no world is left before its own (one
    group). ``wait_s`` (default ``GROUP_WAIT_S``; ``inf``: never): the wall time after the last
    release or episode end that releases whatever waits. ``clock``: wall time in seconds.
    ``group_max`` (default ``nworld``, at least ``group_min``): the most worlds one group
    releases, the first waiting ones by index; the rest wait for the next group."""

    def __init__(self, nworld: int, group_min: int | None = None, wait_s: float | None = None,
                 clock: Callable[[], float] = time.monotonic, group_max: int | None = None):
        self.group_min = max(1, math.ceil(GROUP_FRACTION * nworld)) if group_min is None else max(1, int(group_min))
        self.group_max = nworld if group_max is None else max(self.group_min, int(group_max))
        self.wait_s = GROUP_WAIT_S if wait_s is None else float(wait_s)
        self.clock = clock
        self.entered = np.zeros(nworld, dtype=bool)     # reached its window at some tick
        self.released = np.zeros(nworld, dtype=bool)    # the group stepped by physics now
        self.groups = 0                                 # groups released so far
        self._active: np.ndarray | None = None
        self._mark = clock()                            # the last release or episode end

    def plan(self, commands: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        active = np.asarray(commands["active"], dtype=bool)
        win = in_window(commands)
        self.entered |= win
        now = self.clock()
        if self._active is not None and (self._active & ~active).any():
            self._mark = now                            # an episode ended: its record landed
        self._active = active.copy()
        if not (self.released & win).any():             # no group running: release the waiting ones?
            self.released[:] = False
            n = int(win.sum())
            if n and (n >= self.group_min or not (active & ~self.entered).any() or now - self._mark >= self.wait_s):
                self.released[:] = win
                if n > self.group_max:
                    self.released[np.nonzero(win)[0][self.group_max:]] = False
                self.groups += 1
                self._mark = now
        phys = win & self.released
        return active & ~(win & ~self.released), phys


class Stepper:
    """One control tick of a batch (backend ``be``, executor ``ex``) under a stepping mode:
    ``snapshot, commands, physics = stepper.tick(commands)``, ``physics`` (bool ``(nworld,)``)
    saying which worlds the physics stepped. ``full`` calls the backend and executor without masks;
    ``event`` plans each tick with ``schedule`` (default: an :class:`EventSchedule` of the batch);
    ``jump`` first runs the worlds outside their windows to their next events in the core
    (``be.jump``), then ticks the released window group (module doc). ``kinematic_ticks``: the
    ticks the core ran that way."""

    def __init__(self, be, ex, stepping: str, schedule: EventSchedule | None = None,
                 resolve: Callable[[], int] | None = None):
        self.be, self.ex = be, ex
        self.resolve = resolve      # answers waiting worlds (replanning): called after the core's jump
        self.jump = stepping == "jump"
        if stepping == "jump" and not hasattr(be, "jump"):
            from guidefetch.errors import ConfigError, argument

            raise ConfigError(f"{argument('stepping')} 'jump': backend {getattr(be, 'name', be)!r} has no kinematic "
                              f"run in the core; use 'event'")
        group_max = getattr(be, "window_group_max", None) if self.jump else None
        self.schedule = ((schedule or EventSchedule(be.nworld, group_max=group_max))
                         if stepping in ("event", "jump") else None)
        self._every = np.ones(be.nworld, dtype=bool)
        self._none = np.zeros(be.nworld, dtype=bool)
        self.kinematic_ticks = 0

    def tick(self, commands: dict[str, np.ndarray]):
        if self.schedule is None:
            snap = self.be.tick(commands)
            return snap, self.ex.step(snap), self._every
        if self.jump:
            run = commands["active"] & ~in_window(commands)
            if run.any():
                self.kinematic_ticks += int(self.be.jump(self.ex, run).sum())
                if self.resolve is not None:
                    self.resolve()      # a world suspended in the jump waits for no window tick
                commands = self.ex.commands()
            adv, phys = self.schedule.plan(commands)
            if not phys.any():       # every world ended, or ended its window and ran to its end
                return self.be.last_snapshot, commands, self._none
            snap = self.be.tick(commands, phys, phys)
            return snap, self.ex.step(snap, phys), phys
        adv, phys = self.schedule.plan(commands)
        snap = self.be.tick(commands, adv, phys)
        return snap, self.ex.step(snap, adv), phys


def rigid_rows(out: np.ndarray, anchor: np.ndarray, anchor_yaw: np.ndarray, F: dict[str, int],
               times: np.ndarray, guider_xy: np.ndarray, fetcher_xy: np.ndarray, fetcher_yaw: np.ndarray,
               guider_prog: np.ndarray, fetcher_prog: np.ndarray, sync: np.ndarray) -> None:
    """Fill ``out (m, nsub, NFIELD)`` with kinematic rows of ``m`` worlds.

    ``anchor (m, NFIELD)``: each world's last simulated row, taken when its fetcher's heading was
    ``anchor_yaw (m,)``. ``times (m, nsub)``, root positions ``(m, nsub, 2)``, the fetcher's heading
    ``(m, nsub)`` and route progress ``(m, nsub)`` come from the route shield. The end effector,
    and with ``sync (m,)`` the cup and its grasp reference, move rigidly with the fetcher's root;
    every other field keeps its anchor value. Computed by the core (``_core.rigid_rows``, in the
    core's field order, which ``F`` must be); :func:`rigid_rows_reference` is the numpy port it is
    tested against."""
    from guidefetch import _core

    if F != _FIELDS:
        raise ValueError("rigid_rows: expected the core's snapshot field order (_core.SNAPSHOT_FIELDS)")
    c = np.ascontiguousarray
    out[:] = _core.rigid_rows(c(anchor, np.float64), c(anchor_yaw, np.float64), c(times, np.float64),
                              c(guider_xy, np.float64), c(fetcher_xy, np.float64), c(fetcher_yaw, np.float64),
                              c(guider_prog, np.float64), c(fetcher_prog, np.float64), c(sync, bool))


def rigid_rows_reference(out: np.ndarray, anchor: np.ndarray, anchor_yaw: np.ndarray, F: dict[str, int],
                         times: np.ndarray, guider_xy: np.ndarray, fetcher_xy: np.ndarray, fetcher_yaw: np.ndarray,
                         guider_prog: np.ndarray, fetcher_prog: np.ndarray, sync: np.ndarray) -> None:
    """The numpy port of :func:`rigid_rows` (the same contract), for parity tests."""
    out[:] = anchor[:, None, :]
    out[:, :, F["time_s"]] = times
    out[:, :, F["guider_x"]], out[:, :, F["guider_y"]] = guider_xy[..., 0], guider_xy[..., 1]
    out[:, :, F["fetcher_x"]], out[:, :, F["fetcher_y"]] = fetcher_xy[..., 0], fetcher_xy[..., 1]
    out[:, :, F["guider_route_progress"]] = guider_prog
    out[:, :, F["fetcher_route_progress"]] = fetcher_prog
    root_a = np.stack([anchor[:, F["fetcher_x"]], anchor[:, F["fetcher_y"]]], -1)[:, None, :]
    dyaw = fetcher_yaw - anchor_yaw[:, None]
    moved = [("ee_x", np.ones(len(anchor), dtype=bool)), ("object_x", sync), ("grasp_ref_x", sync)]
    for name, sel in moved:
        if sel.any():
            i = F[name]
            o = out[sel]
            o[:, :, i:i + 2] = fetcher_xy[sel] + controllers.rot2(anchor[sel, None, i:i + 2] - root_a[sel], dyaw[sel])
            out[sel] = o
    if sync.any():
        q = F["object_qw"]
        o = out[sync]
        o[:, :, q:q + 4] = controllers.quat_mul(controllers.yaw_to_quat(dyaw[sync]), anchor[sync, None, q:q + 4])
        out[sync] = o


# --------------------------------------------------------------------------- equivalence check
LENGTH_TOL_M = 50e-6          # issue acceptance: every gate length within 50 µm ...
ANGLE_TOL_DEG = 0.05          # ... and every angle within 0.05°


def compare_records(event: dict[str, dict], full: dict[str, dict], dt_s: float,
                    lift_measurements: bool = True) -> dict:
    """Compare two runs of the same episodes, stepped ``event`` and ``full`` (records by id).

    Per episode: the same verdict, terminal booleans, first failed gate and failed checks; the
    same makespan, action times and mode-transition times to the substep (``dt_s``); every lift
    and hold length within ``LENGTH_TOL_M``, the tilt within ``ANGLE_TOL_DEG``, the contact
    fraction within one hold frame, and the same final contact and hold-frame count; paths and
    segments within ``LENGTH_TOL_M``. Returns ``{"episodes", "mismatched": [{id, problems}],
    "max_abs": {measurement: largest |event - full|}}``.

    ``lift_measurements=False`` leaves out the lift and hold lengths, angles and fractions (their
    differences still go to ``max_abs``): for a grasp that slips, whose measurements are not a
    continuous function of the state at the window's start (a 10x cup's peak rise takes one of a
    few values, 7.6, 17 or 21 mm, as its mass moves by 0.01 % either way, in either mode;
    ``tests/test_sim_stepping.py``), so no tolerance on them can hold across CPUs."""
    common = sorted(set(event) & set(full))
    out: dict[str, Any] = {"episodes": len(common), "only_event": sorted(set(event) - set(full)),
                           "only_full": sorted(set(full) - set(event)), "mismatched": [], "max_abs": {}}

    def spread(key, a, b, tol, probs):
        if a is None or b is None:
            if a != b:
                probs.append(f"{key}: {a} vs {b}")
            return
        d = abs(float(a) - float(b))
        out["max_abs"][key] = max(out["max_abs"].get(key, 0.0), d)
        if not d <= tol:
            probs.append(f"{key}: {a} vs {b} (|d| {d:.3g} > {tol:.3g})")

    for eid in common:
        a, b, probs = event[eid], full[eid], []
        for k in ("success", "first_failed_gate", "failed_checks", "failed_action", "terminal", "hold_frames"):
            if a.get(k) != b.get(k):
                probs.append(f"{k}: {a.get(k)!r} vs {b.get(k)!r}")
        spread("makespan_s", a.get("makespan_s"), b.get("makespan_s"), 0.5 * dt_s, probs)
        spread("sim_time_s", a.get("sim_time_s"), b.get("sim_time_s"), 0.5 * dt_s, probs)
        la, lb = a.get("lift") or {}, b.get("lift") or {}
        if set(la) != set(lb) or la.get("final_contact") != lb.get("final_contact"):
            probs.append(f"lift: {la} vs {lb}")
        for k in sorted(set(la) & set(lb) - {"final_contact"}):
            tol = (ANGLE_TOL_DEG if k.endswith("_deg") else LENGTH_TOL_M if k.endswith("_m")
                   else 1.0 / max(1, int(a.get("hold_frames") or 1)))
            spread(f"lift.{k}", la[k], lb[k], tol if lift_measurements else math.inf, probs)
        for sec in ("paths_m", "segments_m"):
            sa, sb = a.get(sec) or {}, b.get(sec) or {}
            for k in sorted(set(sa) | set(sb)):
                spread(f"{sec}.{k}", sa.get(k), sb.get(k), LENGTH_TOL_M, probs)
        ta = [(t["robot"], t["mode"], t["route"]) for t in a.get("mode_transitions") or []]
        tb = [(t["robot"], t["mode"], t["route"]) for t in b.get("mode_transitions") or []]
        if ta != tb:
            probs.append("mode_transitions: different sequences")
        else:
            for x, y in zip(a.get("mode_transitions") or [], b.get("mode_transitions") or []):
                spread("mode_transitions.time_s", x["time_s"], y["time_s"], 0.5 * dt_s, probs)
        for x, y in zip(a.get("actions") or [], b.get("actions") or []):
            if x.get("state") != y.get("state"):
                probs.append(f"action {x.get('id')}: {x.get('state')} vs {y.get('state')}")
            for k in ("start_s", "end_s"):
                spread(f"actions.{k}", x.get(k), y.get(k), 0.5 * dt_s, probs)
        if probs:
            out["mismatched"].append({"episode_id": eid, "problems": probs})
    return out
