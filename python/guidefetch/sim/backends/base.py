"""The backend interface shared by ``cpu`` (C MuJoCo) and ``warp`` (mujoco-warp).

A backend owns physics *and* the low-level controllers of all worlds of one batch; the Rust
executor owns every decision. One control tick is::

    snapshot = backend.tick(commands)      # (nworld, nsub, NFIELD) float64, every substep
    commands = executor.step(snapshot)     # dict of (nworld, ...) arrays

or, event-stepped (``sim/backends/stepping.py``), ``backend.tick(commands, advance, physics)`` and
``executor.step(snapshot, advance)``: only the worlds in ``advance`` move on (each keeps its own
clock), and only those in ``physics`` are stepped by physics; the others get computed rows.

Arrays always carry a leading ``nworld`` axis; there is no per-world Python in ``tick``.
Worlds whose ``commands["active"]`` is False are frozen: not stepped, their snapshot rows
repeat the last values (the executor skips them anyway).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from guidefetch.sim.control.ik import RegisteredAlignment
    from guidefetch.sim.model.world import WorldSpec  # noqa: F401  (the worlds a backend is built from)


class Backend(Protocol):
    """What the runner, the stepping modes and the diagnostics use of a backend; nothing else of
    a backend is read from outside it, except the optional members a backend may have and its
    callers look for with ``hasattr``/``getattr``: ``jump(executor, worlds)``, ``window_group_max``
    and ``last_snapshot`` (the ``jump`` stepping mode, ``stepping.Stepper``; the CPU backend) and
    ``physics_s`` (wall time inside the physics, the runner's statistics). Backend-specific
    diagnostics (the CPU backend's ``state`` and ``models``, the warp backend's solver counters)
    are typed against the backend class."""

    name: str
    nworld: int
    nsub: int
    dt_s: float
    steps_total: int                    # physics world-steps taken so far (world x substep)
    alignment: RegisteredAlignment      # the fetcher's registered-pose arm keyframes, per world

    @property
    def time_s(self) -> float:
        """The latest mission clock of any world (each world keeps its own), seconds."""

    def route_end_xy(self) -> np.ndarray:
        """``(nworld, NROUTE, 2)`` final waypoint of every route (for the executor)."""

    def set_executor_config(self, gate_cfg: dict) -> None:
        """Phase durations (stage/approach/lift) the controllers interpolate over, from the gate config."""

    def stabilize(self) -> None:
        """Settle all worlds (robots standing, object on its support); mission clock starts after."""

    def tick(self, commands: dict[str, np.ndarray], advance: np.ndarray | None = None,
             physics: np.ndarray | None = None) -> np.ndarray:
        """Apply one control tick (``nsub`` substeps) to the active worlds in ``advance`` (default
        all), by physics for those in ``physics`` (default all advanced), and return the snapshot."""

    def robot_yaw(self, world: int) -> tuple[float, float]:
        """The guider's and the fetcher's headings (rad) of ``world`` now (a repair's feedback)."""

    def restage(self, world: int) -> None:
        """A repair's grasp: ``world``'s STAGE blends from the arm's current target."""

    def realign(self, world: int, object_xyz, object_yaw: float) -> None:
        """Re-align ``world``'s arm, once re-staged, to an upright cup at ``object_xyz`` with heading
        ``object_yaw`` (the observed pose): the approach, grasp and lift keyframes."""

    # Path lengths are not a backend concern: the Rust executor measures them from the snapshots.
