"""Grasp controller of the fetcher's arm (paper 4.3): joint-space staging, world-frame IK to the
registered handle, gripper closing, lift, hold -- as reusable functions -- plus a C MuJoCo trial
that runs the whole sequence on a mission world with no scripted attachment.

Phases (the executor's modes 3..7) and what the arm is commanded to do, ``u`` = smoothstep of the
elapsed fraction of the phase:

- ``STAGE``    stow -> ``ARM_STAGE_Q_RAD`` (joint space), gripper open
- ``APPROACH`` stage -> pre-grasp (first half) -> grasp (second half), joint-space interpolation
  between IK solutions; pre-grasp sits ``pregrasp_back_m`` behind the handle along the approach axis
- ``CLOSE``    finger command ramps to ``GRIPPER_CLOSED_M`` minus an overshoot, so the fingers
  squeeze with their force limit (``GRIPPER_FORCE_LIMIT_N``) once the pads meet the handle
- ``LIFT``     grasp -> lift (``lift_m`` straight up, IK), gripper closed
- ``HOLD``     lift pose held

IK: damped least squares on the 6 arm DoFs, ``mujoco.mj_jacSite`` at ``fetcher_ee``;
:func:`ik_dls_step` has the batched signature of ``guidefetch._core.ik_dls_step``
(``(nworld, 6, nv)``, ``(nworld, 6)`` -> ``(nworld, nv)``) so the Rust step can replace it.
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from guidefetch.sim import constants as C
from guidefetch.sim.world import joint_qadr

PHASES = ("STAGE", "APPROACH", "CLOSE", "LIFT", "HOLD")


@dataclasses.dataclass(frozen=True)
class GraspConfig:
    stage_s: float = 1.5          # executor gate config stage_s
    approach_s: float = 2.0       # approach_s
    close_s: float = 0.6          # finger ramp; the executor's close_timeout_s (1.5) bounds CLOSE
    lift_s: float = 1.5           # lift_s
    hold_s: float = 1.0           # hold_s
    pregrasp_back_m: float = 0.08
    lift_m: float = 0.08
    close_overshoot_m: float = 0.012   # command past closed -> force-limited squeeze
    ik_damping: float = 0.05
    ik_iters: int = 200
    ik_tol_m: float = 1e-4


# ---------------------------------------------------------------------------------------------
def ik_dls_step(jac: np.ndarray, err: np.ndarray, damping: float) -> np.ndarray:
    """Batched damped least squares: ``dq = J^T (J J^T + d^2 I)^-1 err``.

    ``jac`` (nworld, 6, nv), ``err`` (nworld, 6) -> (nworld, nv)."""
    jac = np.asarray(jac, dtype=np.float64)
    err = np.asarray(err, dtype=np.float64)
    if jac.ndim != 3 or err.shape != jac.shape[:2]:
        raise ValueError(f"ik_dls_step: expected jac (nworld,m,nv) and err (nworld,m); found {jac.shape}, {err.shape}")
    A = jac @ np.swapaxes(jac, 1, 2) + (damping ** 2) * np.eye(jac.shape[1])
    return np.einsum("wmn,wm->wn", jac, np.linalg.solve(A, err[..., None])[..., 0])


def arm_index(model: mujoco.MjModel) -> dict:
    """qpos/dof addresses and actuator ids of the arm joints and fingers, site ids."""
    ob = mujoco.mjtObj
    j = [mujoco.mj_name2id(model, ob.mjOBJ_JOINT, f"fetcher_{n}") for n in C.ARM_JOINT_NAMES]
    return {
        "qadr": np.array([model.jnt_qposadr[i] for i in j]),
        "dadr": np.array([model.jnt_dofadr[i] for i in j]),
        "range": np.array([model.jnt_range[i] for i in j]),
        "act": np.array([mujoco.mj_name2id(model, ob.mjOBJ_ACTUATOR, f"fetcher_{n}") for n in C.ARM_JOINT_NAMES]),
        "finger_act": np.array([mujoco.mj_name2id(model, ob.mjOBJ_ACTUATOR, f"fetcher_finger_{s}")
                                for s in ("left", "right")]),
        "finger_qadr": np.array([joint_qadr(model, f"fetcher_finger_{s}_joint") for s in ("left", "right")]),
        "ee": mujoco.mj_name2id(model, ob.mjOBJ_SITE, "fetcher_ee"),
        "grasp_ref": mujoco.mj_name2id(model, ob.mjOBJ_SITE, "object_grasp_ref"),
    }


def _rot_err(target_mat: np.ndarray, mat: np.ndarray) -> np.ndarray:
    qt, qc, dq = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(qt, target_mat.reshape(9))
    mujoco.mju_mat2Quat(qc, mat.reshape(9))
    mujoco.mju_subQuat(dq, qt, qc)     # world-frame? no: expressed in the current frame
    return mat.reshape(3, 3) @ dq


def solve_ik(model, data, q_init, target_pos, target_mat, cfg: GraspConfig = GraspConfig(), idx=None):
    """Arm joint angles (6,) putting ``fetcher_ee`` at ``target_pos`` with orientation ``target_mat``.

    Works on a scratch copy of ``data`` (kinematics only); other joints and the mocap roots are as
    in ``data``. Returns ``(q, pos_err_m, rot_err_rad)``."""
    idx = idx or arm_index(model)
    scratch = mujoco.MjData(model)
    scratch.qpos[:] = data.qpos
    scratch.mocap_pos[:] = data.mocap_pos
    scratch.mocap_quat[:] = data.mocap_quat
    q = np.array(q_init, dtype=np.float64)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    target_mat = np.asarray(target_mat).reshape(3, 3)
    for _ in range(cfg.ik_iters):
        scratch.qpos[idx["qadr"]] = q
        mujoco.mj_kinematics(model, scratch)
        mujoco.mj_comPos(model, scratch)
        pos = scratch.site_xpos[idx["ee"]]
        err = np.concatenate([target_pos - pos, _rot_err(target_mat, scratch.site_xmat[idx["ee"]])])
        if np.linalg.norm(err[:3]) < cfg.ik_tol_m and np.linalg.norm(err[3:]) < 1e-3:
            break
        mujoco.mj_jacSite(model, scratch, jacp, jacr, idx["ee"])
        J = np.vstack([jacp, jacr])[:, idx["dadr"]]
        dq = ik_dls_step(J[None], err[None], cfg.ik_damping)[0]
        n = np.linalg.norm(dq)
        if n > 0.2:
            dq *= 0.2 / n
        q = np.clip(q + dq, idx["range"][:, 0], idx["range"][:, 1])
    scratch.qpos[idx["qadr"]] = q
    mujoco.mj_kinematics(model, scratch)
    pe = float(np.linalg.norm(target_pos - scratch.site_xpos[idx["ee"]]))
    re = float(np.linalg.norm(_rot_err(target_mat, scratch.site_xmat[idx["ee"]])))
    return q, pe, re


@dataclasses.dataclass
class GraspPlan:
    """Joint-space keyframes of one world's grasp, computed once when the base has stopped."""
    stow: np.ndarray
    stage: np.ndarray
    pregrasp: np.ndarray
    grasp: np.ndarray
    lift: np.ndarray
    ik_pos_err_m: float
    ik_rot_err_rad: float


def plan_grasp(model, data, cfg: GraspConfig = GraspConfig()) -> GraspPlan:
    """IK keyframes to the registered handle (``object_grasp_ref`` as it is now in ``data``)."""
    idx = arm_index(model)
    mujoco.mj_kinematics(model, data)
    tpos = data.site_xpos[idx["grasp_ref"]].copy()
    tmat = data.site_xmat[idx["grasp_ref"]].reshape(3, 3).copy()
    approach = tmat[:, 0]
    stage = np.array(C.ARM_STAGE_Q_RAD)
    # yaw the staging pose toward the handle so IK starts on the right branch
    root = data.xpos[model.body("fetcher_arm_base").id]
    head = math.atan2(tpos[1] - root[1], tpos[0] - root[0])
    fmat = data.xmat[model.body("fetcher_root").id].reshape(3, 3)
    stage[0] = (head - math.atan2(fmat[1, 0], fmat[0, 0]) + math.pi) % (2 * math.pi) - math.pi
    pre, _, _ = solve_ik(model, data, stage, tpos - cfg.pregrasp_back_m * approach, tmat, cfg, idx)
    grasp, pe, re = solve_ik(model, data, pre, tpos, tmat, cfg, idx)
    lift, _, _ = solve_ik(model, data, grasp, tpos + np.array([0, 0, cfg.lift_m]), tmat, cfg, idx)
    return GraspPlan(np.array(C.ARM_STOW_Q_RAD), stage, pre, grasp, lift, pe, re)


def _smooth(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3 - 2 * u)


def arm_command(plan: GraspPlan, phase: str, elapsed_s: float, cfg: GraspConfig = GraspConfig()):
    """``(arm q target (6,), finger target m)`` for ``phase`` after ``elapsed_s`` in it."""
    open_, closed = C.GRIPPER_OPEN_M, C.GRIPPER_CLOSED_M - cfg.close_overshoot_m
    if phase == "STAGE":
        u = _smooth(elapsed_s / cfg.stage_s)
        return plan.stow + u * (plan.stage - plan.stow), open_
    if phase == "APPROACH":
        half = cfg.approach_s / 2
        if elapsed_s < half:
            u = _smooth(elapsed_s / half)
            return plan.stage + u * (plan.pregrasp - plan.stage), open_
        u = _smooth((elapsed_s - half) / half)
        return plan.pregrasp + u * (plan.grasp - plan.pregrasp), open_
    if phase == "CLOSE":
        u = _smooth(elapsed_s / cfg.close_s)
        return plan.grasp.copy(), open_ + u * (closed - open_)
    if phase == "LIFT":
        u = _smooth(elapsed_s / cfg.lift_s)
        return plan.grasp + u * (plan.lift - plan.grasp), closed
    if phase == "HOLD":
        return plan.lift.copy(), closed
    raise ValueError(f"phase: expected one of {PHASES}, found {phase!r}")


def apply_arm_command(model, data, q6, finger_m, idx=None) -> None:
    idx = idx or arm_index(model)
    data.ctrl[idx["act"]] = q6
    data.ctrl[idx["finger_act"]] = finger_m


# ---------------------------------------------------------------------------------------------
def tilt_deg(quat_wxyz) -> float:
    """Angle between the object's z axis and world z."""
    w, x, y, z = quat_wxyz
    zz = 1 - 2 * (x * x + y * y)
    return math.degrees(math.acos(max(-1.0, min(1.0, zz))))


def run_grasp_trial(scene: str, rec: dict | None = None, cfg: GraspConfig = GraspConfig(),
                    settle_s: float = 0.5, frames: list | None = None) -> dict:
    """Fetcher fixed at its pickup stop pose (mocap), full grasp sequence in C MuJoCo.

    Returns the lift/hold measurements the executor's gates read, computed from the model's own
    sensors over every 200 Hz frame. ``frames``, if given, collects (time, phase, qpos copy)."""
    from guidefetch.sim.model import build_mission_model, snapshot_sensor_layout
    from guidefetch.sim.registry import scene_geometry
    from guidefetch.sim.world import apply_perturbation_to_model, reset_mission_data, set_root

    model = build_mission_model(scene, "parallel")
    if rec is not None:
        apply_perturbation_to_model(model, rec)
    data = mujoco.MjData(model)
    reset_mission_data(model, data, scene, "parallel", rec)
    stop = scene_geometry(scene)["pickup"]["fetcher_stop"]
    set_root(model, data, "fetcher", stop["x"], stop["y"], stop["yaw"])
    mujoco.mj_forward(model, data)
    lay = snapshot_sensor_layout(model)
    idx = arm_index(model)

    def sens(name):
        a, d = lay[name]
        return data.sensordata[a:a + d]

    for _ in range(int(round(settle_s / model.opt.timestep))):   # cup settles on the support
        mujoco.mj_step(model, data)
    z0 = float(sens("object_pos")[2])
    plan = plan_grasp(model, data, cfg)
    out = {"scene": scene, "seed": None if rec is None else rec["seed"], "ik_pos_err_m": plan.ik_pos_err_m,
           "ik_rot_err_rad": plan.ik_rot_err_rad, "z0_m": z0}
    durations = {"STAGE": cfg.stage_s, "APPROACH": cfg.approach_s, "CLOSE": cfg.close_s + 0.4,
                 "LIFT": cfg.lift_s, "HOLD": cfg.hold_s}
    dt = model.opt.timestep
    hold = {"contact": [], "rise": [], "sep": [], "tilt": [], "ref": []}
    peak = -math.inf
    contact_at_close = False
    max_ncon = max_nefc = 0
    for phase in PHASES:
        n = int(round(durations[phase] / dt))
        for k in range(n):
            q6, fing = arm_command(plan, phase, (k + 1) * dt, cfg)
            apply_arm_command(model, data, q6, fing, idx)
            mujoco.mj_step(model, data)
            max_ncon, max_nefc = max(max_ncon, data.ncon), max(max_nefc, data.nefc)
            both = sens("pad_left_contact")[0] > 0 and sens("pad_right_contact")[0] > 0
            rise = float(sens("object_pos")[2]) - z0
            if phase == "CLOSE":
                contact_at_close = bool(both)
            if phase in ("LIFT", "HOLD"):
                peak = max(peak, rise)
            if phase == "HOLD":
                hold["contact"].append(both)
                hold["rise"].append(rise)
                hold["sep"].append(float(sens("separation")[0]))
                hold["tilt"].append(tilt_deg(sens("object_quat")))
                hold["ref"].append(float(np.linalg.norm(sens("ee_pos") - sens("grasp_ref_pos"))))
            if frames is not None and k % 4 == 0:
                frames.append((data.time, phase, data.qpos.copy()))
    out.update({
        "bilateral_contact_at_close": contact_at_close,
        "peak_rise_m": peak,
        "retained_rise_m": min(hold["rise"]),
        "final_rise_m": hold["rise"][-1],
        "contact_fraction": float(np.mean(hold["contact"])),
        "final_contact": bool(hold["contact"][-1]),
        "min_separation_m": min(hold["sep"]),
        "max_tilt_deg": max(hold["tilt"]),
        "max_grasp_ref_distance_m": max(hold["ref"]),
        "max_ncon": max_ncon, "max_nefc": max_nefc,
    })
    return out


# paper section 4.3 thresholds (the executor's GateConfig carries the same values)
PAPER_GATES = {"lift_min_m": 0.030, "retained_rise_min_m": 0.020, "hold_contact_fraction_min": 0.80,
               "separation_min_m": 0.005, "tilt_max_deg": 17.0, "grasp_ref_distance_max_m": 0.25}


def gates() -> dict:
    """Gate thresholds: from the Rust core when it exposes them, else the paper's values."""
    try:
        import json
        from guidefetch import _core
        cfg = json.loads(_core.gate_config_json())
        return {k: cfg[k] for k in PAPER_GATES}
    except (ImportError, AttributeError, KeyError):
        return dict(PAPER_GATES)


def trial_passes(m: dict, g: dict | None = None) -> tuple[bool, list[str]]:
    """Whether a trial passes the paper's grasp/lift/hold gates; the failed checks if not."""
    g = g or gates()
    checks = {
        "grasp.bilateral_contact": m["bilateral_contact_at_close"],
        "lift.peak_rise": m["peak_rise_m"] >= g["lift_min_m"],
        "hold.retained_rise": m["retained_rise_m"] >= g["retained_rise_min_m"],
        "hold.contact_fraction": m["contact_fraction"] >= g["hold_contact_fraction_min"],
        "hold.final_contact": m["final_contact"],
        "hold.separation": m["min_separation_m"] >= g["separation_min_m"],
        "hold.tilt": m["max_tilt_deg"] <= g["tilt_max_deg"],
        "hold.grasp_reference": m["max_grasp_ref_distance_m"] <= g["grasp_ref_distance_max_m"],
    }
    failed = [k for k, ok in checks.items() if not ok]
    return not failed, failed
