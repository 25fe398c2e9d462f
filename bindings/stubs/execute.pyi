# --- execution: gate config, batched executor, IK (bindings/src/{execute,ik}.rs)
# Arrays are numpy, leading dimension nworld, float64 C-contiguous on the way in (read in place).
# Errors: ShapeError (array shape/dtype/contiguity, list lengths), ConfigError (gate config),
# PlanValidationError (compiled plan the executor cannot run; rules execute.*).
from typing import Any

import numpy as np
import numpy.typing as npt

SNAPSHOT_FIELDS: list[str]
"""Snapshot column names in order (time_s, guider_x, ..., grasp_ref_z); index by name."""

NFIELD: int
"""len(SNAPSHOT_FIELDS) == 23."""

ROUTES: list[str]
"""Route names by route id: guider.start_final, fetcher.start_final, fetcher.final_pickup,
fetcher.start_pickup, fetcher.pickup_final."""

NROUTE: int
"""len(ROUTES) == 5."""

ROBOTS: list[str]
"""Robot names by column of the mode/route command arrays: guider, fetcher."""

MODES: dict[str, int]
"""Mode name -> command code: IDLE 0, NAVIGATE 1, MOVE 2, STAGE 3, APPROACH 4, CLOSE 5, LIFT 6,
HOLD 7, CARRY 8, PARKED 9, DONE 10."""

SKILLS: tuple[str, ...]
"""The plan schema's skill ids in schema order: navigate, move, grasp, carry."""

GATES: tuple[str, ...]
"""Every gate id a result or run record can name in first_failed_gate / failed_checks, in mission
order: navigate.timeout, move.timeout, grasp.bilateral_contact, grasp.timeout (unreachable with
the current config), lift.peak_rise, hold.retained_rise, hold.contact_fraction,
hold.final_contact, hold.separation, hold.tilt, hold.grasp_reference, carry.timeout,
episode.timeout, plan.invalid, snapshot.non_finite (Rust guidefetch_core::gates::Gate)."""

def gate_config_json() -> str:
    """Default gate thresholds, grasp phase durations and timeouts as JSON (units in the names)."""

class Executor:
    """Batched branch state machines over nworld worlds (docs/ARCHITECTURE.md, "Executor contract")."""

    def __init__(
        self,
        plans_json: list[str],
        schedules: list[str],
        pickup_ids: list[str],
        final_ids: list[str],
        object_ids: list[str],
        config_json: str,
        route_end_xy: npt.NDArray[np.float64],
        dt_s: float,
    ) -> None:
        """plans_json: compile_plan output per world, "" = plan-invalid (never simulated);
        schedules: "sequential" | "parallel"; pickup/final/object ids: the scene's registered ids;
        config_json: a (partial) gate config, "{}" = defaults; route_end_xy: (nworld, NROUTE, 2)
        final waypoint per route (NaN if absent); dt_s: physics timestep."""

    def step(self, snapshot: npt.NDArray[np.float64],
             advance: npt.NDArray[np.bool_] | None = None) -> dict[str, np.ndarray]:
        """Advance over one snapshot (nworld, nsub, NFIELD) of every physics substep of a tick.
        ``advance`` (bool (nworld,), optional): step only these worlds; the others keep their
        clock and commands and their rows are not read (event stepping).
        Returns {"mode": (nworld, 2) int32, "route": (nworld, 2) int32,
        "mode_elapsed_s": (nworld, 2) float64, "active": (nworld,) bool, "sync_object": (nworld,) bool}."""

    def commands(self) -> dict[str, np.ndarray]:
        """The current commands (same dict as step returns; before the first step: IDLE/PARKED)."""

    def done(self) -> bool:
        """True when no world is active."""

    def results_json(self) -> list[str]:
        """One JSON object per world: world, schedule, actions [{id, step, robot, skill, target, state,
        start_s, end_s}], terminal {b_visit..b_delivery}, success, first_failed_gate, failed_action,
        failed_checks, makespan_s (null unless success), sim_time_s, active, lift {...} | null,
        hold_frames, paths_m {guider, fetcher, total}, segments_m {route: m | null},
        mode_transitions [{robot, mode, route, time_s}]."""

    def results(self, worlds: list[int] | None = None) -> list[dict[str, Any]]:
        """The same results as dicts, converted from the core's typed results (no JSON text); with
        ``worlds``, only those worlds', in that order (IndexError past nworld)."""

    def config_json(self) -> str:
        """The validated gate config in force (all fields), as JSON."""

    @property
    def replan(self) -> list[int]:
        """Repairs allowed per world's episode (``--replan K``); 0 (the default): a failed gate ends it.
        Set it to an int (every world) or one count per world."""
    @replan.setter
    def replan(self, k: int | list[int]) -> None: ...

    def feedback(self) -> list[dict[str, Any]]:
        """The feedback events of the worlds waiting for a repair: world, time_s, attempt, failed
        [{action, robot, skill, target, time_s, gates [{gate, measurement, threshold, threshold_field}]}],
        actions [{id, step, robot, skill, target, state, start_s, end_s}], robots_xy [[x, y]] * 2,
        object_pose [x, y, z, qw, qx, qy, qz] (the true pose)."""

    def apply_repair(self, world: int, plan_json: str | None = None) -> None:
        """Resume a waiting world with a compiled effective plan (validate_repair's "compiled", as
        JSON), or give up with None (the world ends, failed). PlanValidationError (execute.*) for a
        plan the loader rejects; the world then still waits."""

    @property
    def nworld(self) -> int: ...
    @property
    def dt_s(self) -> float: ...

def ik_dls_step(
    jac: npt.NDArray[np.float64], err: npt.NDArray[np.float64], damping: float
) -> npt.NDArray[np.float64]:
    """Damped least squares per world: dq = J^T (J J^T + damping^2 I)^-1 err.
    jac (nworld, m, nv), err (nworld, m) float64 with m = 6 or 3; returns dq (nworld, nv)."""


def route_advance(waypoints: np.ndarray, cum_m: np.ndarray, count: np.ndarray, length_m: np.ndarray,
                  state_route: np.ndarray, s_m: np.ndarray, xy: np.ndarray, yaw: np.ndarray,
                  offset_xy: np.ndarray, mode: np.ndarray, route: np.ndarray, moving_modes: list[int],
                  nsub: int, dt_s: float, speed_mps: float, blend_m: float, yaw_rate_rps: float,
                  turn_tol_rad: float, worlds: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One robot role of every world through nsub substeps along its route (core/src/transport.rs).
    Table: waypoints (n, R, W, 2), cum_m (n, R, W), count (n, R) int64, length_m (n, R). State,
    updated in place: state_route (n,) int64, s_m (n,), xy (n, 2), yaw (n,); offset_xy (n, 2).
    mode (n,) int32, route (n,) int64; worlds (n,) bool selects who may move. Returns
    (xy (n, nsub, 2), yaw (n, nsub), progress (n, nsub)). Raises ShapeError naming the array."""

def rigid_rows(anchor: np.ndarray, anchor_yaw: np.ndarray, times: np.ndarray, guider_xy: np.ndarray,
               fetcher_xy: np.ndarray, fetcher_yaw: np.ndarray, guider_prog: np.ndarray,
               fetcher_prog: np.ndarray, sync: np.ndarray) -> np.ndarray:
    """Kinematic snapshot rows of m worlds advanced without physics (core/src/transport.rs):
    anchor (m, NFIELD), anchor_yaw (m,), times (m, nsub), guider_xy and fetcher_xy (m, nsub, 2),
    fetcher_yaw, guider_prog, fetcher_prog (m, nsub), sync (m,) bool. Returns (m, nsub, NFIELD).
    Raises ShapeError naming the array."""

def kinematic_run(executor: Executor, worlds: np.ndarray, max_ticks: int, waypoints: np.ndarray,
                  cum_m: np.ndarray, count: np.ndarray, length_m: np.ndarray,
                  robots: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]],
                  blend_m: float, yaw_rate_rps: float, turn_tol_rad: float, stride_m: float,
                  anchor: np.ndarray, anchor_yaw: np.ndarray, time_s: np.ndarray, moving_modes: list[int],
                  window: list[bool], dt_s: float, last_rows: np.ndarray) -> np.ndarray:
    """Run the worlds of worlds (n,) bool through their kinematic ticks to their next event
    (core/src/kinematic.rs): each until it is inactive, its fetcher's mode is one where window[mode]
    is set, or it has run max_ticks ticks. robots: per robot role (guider, fetcher) the tuple
    (state_route, s_m, xy, yaw, offset_xy, gait_phase, speed_mps), the arrays updated in place as
    route_advance's. anchor (n, NFIELD), anchor_yaw (n,); time_s (n,) and last_rows (n, nsub, NFIELD)
    are updated in place, the rows only for the worlds run. Returns the ticks each ran, (n,) uint64.
    Raises ShapeError naming the array."""
