"""Alignment of the fetcher's arm with the registered handle (paper Sec. 3 and 4.3).

The base stops at pickup; then the arm aligns the gripper with the *registered* object handle, the
perception-free setting of the paper: the target is the handle pose in the scene registry, never
the simulated (perturbed) cup. World-frame IK runs once per world, at the tick the fetcher enters
STAGE, from the base pose the simulation actually reached. The simulated cup keeps its
perturbation, so the gripper meets the real error.

Keyframes (joint space, ``(NKEY, 6)``, slots ``K_*``), all with the grasp point ``fetcher_tcp`` in
the registered handle frame's orientation:

- stow: the Z1's folded rest pose (``ARM_STOW_Q_RAD``);
- stage: the pregrasp point raised by ``stage_rise_m``, from Menagerie's home pose turned toward the handle;
- the approach line: ``APPROACH_SEGMENTS + 1`` IK solutions evenly spaced on the straight line from
  the pregrasp point (``pregrasp_back_m`` behind the handle along its approach axis) to the
  registered handle frame. The gripper is 82 mm wide and pinches horizontally, so its lower edge
  passes about 4 mm above the support: the approach must follow the line, not a joint-space arc;
- lift: the handle frame raised by ``lift_m``.

The controller that blends them per executor mode is :func:`guidefetch.sim.control.controllers.arm_targets`;
the warp backend's kernel is its port. IK is damped least squares, one Rust step
(``guidefetch._core.ik_dls_step``, nalgebra) per iteration, on a small arm-only model.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import mujoco
import numpy as np

from guidefetch.sim.control.controllers import APPROACH_SEGMENTS, K_GRASP, K_LIFT, K_PREGRASP, K_STAGE, K_STOW, NKEY  # noqa: F401
from guidefetch.sim.model import constants, robots
from guidefetch.vocab import Mode


@dataclasses.dataclass(frozen=True)
class GraspConfig:
    """Geometry of the grasp sequence and the IK settings (units in names)."""

    # approach start behind the handle along its approach axis (robots.pregrasp_back_m: 20 mm)
    pregrasp_back_m: float = dataclasses.field(default_factory=robots.pregrasp_back_m)
    stage_rise_m: float = 0.08       # staging point above the pregrasp point
    lift_m: float = 0.08             # lift target above the handle (the lift gate asks for 30 mm)
    close_s: float = 0.6             # jaw ramp open -> closed; the executor's close_timeout_s bounds CLOSE
    ik_damping: float = 0.05
    ik_iters: int = 200
    ik_tol_m: float = 1e-4
    ik_tol_rad: float = 1e-3

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------------------------
def registered_handle_pose(scene: str) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) and orientation (3, 3) of the handle's grasp reference as registered.

    From the registry's object pose at pickup and the cup's own grasp-reference frame
    (:func:`guidefetch.sim.model.objects.grasp_ref_local_m`; x toward the cup axis, z up). No perturbation."""
    from guidefetch.scenes.registry import scene_geometry
    from guidefetch.sim.model.objects import grasp_ref_local_m

    op = scene_geometry(scene)["pickup"]["object_pose"]
    c, s = math.cos(op["yaw"]), math.sin(op["yaw"])
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    local = np.array(grasp_ref_local_m())
    pos = np.array([op["x"], op["y"], op["z"]]) + rz @ local
    flip = np.diag([-1.0, -1.0, 1.0])             # the site's quat "0 0 0 1": pi about z
    return pos, rz @ flip


def handle_pose_of(object_xyz: np.ndarray, object_yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) and orientation (3, 3) of the handle's grasp reference of an upright
    cup at ``object_xyz`` (its body origin) with heading ``object_yaw`` (a repair's re-alignment
    to the observed pose; :func:`registered_handle_pose` is the same for the registered pose)."""
    from guidefetch.sim.model.objects import grasp_ref_local_m

    c, s = math.cos(object_yaw), math.sin(object_yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pos = np.asarray(object_xyz, float) + rz @ np.array(grasp_ref_local_m())
    return pos, rz @ np.diag([-1.0, -1.0, 1.0])


@functools.lru_cache(maxsize=1)
def _ik_model() -> mujoco.MjModel:
    """The fetcher's trunk (a mocap body) and arm only: the kinematics the IK needs."""
    return mujoco.MjModel.from_xml_string(f"""<mujoco model="fetcher_arm_ik">
  <compiler angle="radian" autolimits="true"/>
  <worldbody><body name="fetcher_root" mocap="true">{robots.arm_xml("fetcher")}</body></worldbody>
</mujoco>""")


class ArmIK:
    """World-frame IK of the grasp point ``fetcher_tcp`` over the 6 arm joints."""

    def __init__(self, cfg: GraspConfig = GraspConfig()):
        self.cfg = cfg
        self.m = _ik_model()
        self.d = mujoco.MjData(self.m)
        ob = mujoco.mjtObj
        j = [mujoco.mj_name2id(self.m, ob.mjOBJ_JOINT, f"fetcher_{n}") for n in constants.ARM_JOINT_NAMES]
        self.qadr = np.array([self.m.jnt_qposadr[i] for i in j])
        self.dadr = np.array([self.m.jnt_dofadr[i] for i in j])
        self.lo, self.hi = np.array([self.m.jnt_range[i] for i in j]).T
        self.tcp = mujoco.mj_name2id(self.m, ob.mjOBJ_SITE, "fetcher_tcp")
        self.jacp, self.jacr = np.zeros((3, self.m.nv)), np.zeros((3, self.m.nv))

    def set_base(self, pos, quat) -> None:
        self.d.mocap_pos[0] = pos
        self.d.mocap_quat[0] = quat

    def _fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        self.d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.m, self.d)
        return self.d.site_xpos[self.tcp].copy(), self.d.site_xmat[self.tcp].reshape(3, 3).copy()

    def solve(self, q_init, target_pos, target_mat) -> tuple[np.ndarray, float, float]:
        """Joint angles putting ``fetcher_tcp`` at the target; ``(q, pos_err_m, rot_err_rad)``."""
        from guidefetch import _core

        cfg = self.cfg
        q = np.clip(np.asarray(q_init, dtype=np.float64), self.lo, self.hi)
        target_mat = np.asarray(target_mat, dtype=np.float64).reshape(3, 3)
        for _ in range(cfg.ik_iters):
            pos, mat = self._fk(q)
            err = np.concatenate([target_pos - pos, rot_error(target_mat, mat)])
            if np.linalg.norm(err[:3]) < cfg.ik_tol_m and np.linalg.norm(err[3:]) < cfg.ik_tol_rad:
                break
            mujoco.mj_comPos(self.m, self.d)
            mujoco.mj_jacSite(self.m, self.d, self.jacp, self.jacr, self.tcp)
            jac = np.ascontiguousarray(np.vstack([self.jacp, self.jacr])[:, self.dadr])
            dq = np.asarray(_core.ik_dls_step(jac[None], err[None], cfg.ik_damping))[0]
            n = float(np.linalg.norm(dq))
            if n > 0.2:
                dq *= 0.2 / n
            q = np.clip(q + dq, self.lo, self.hi)
        pos, mat = self._fk(q)
        return q, float(np.linalg.norm(target_pos - pos)), float(np.linalg.norm(rot_error(target_mat, mat)))

    def keyframes(self, base_pos, base_quat, handle_pos, handle_mat) -> tuple[np.ndarray, np.ndarray]:
        """``(NKEY, 6)`` keyframes (module docstring) for a base at ``base_pos`` /
        ``base_quat`` (w, x, y, z) and a handle frame, and ``(NKEY, 2)`` IK position (m) and
        rotation (rad) errors per keyframe (0 for stow). Where a keyframe is out of reach (a
        joint limit) it is the closest pose IK found; the error says by how much."""
        cfg = self.cfg
        self.set_base(base_pos, base_quat)
        approach = handle_mat[:, 0]
        up = np.array([0.0, 0.0, 1.0])
        pre_pos = handle_pos - cfg.pregrasp_back_m * approach
        seed = np.array(constants.ARM_STAGE_SEED_Q_RAD)
        # turn the seed toward the handle so IK starts on the reaching branch
        mujoco.mj_kinematics(self.m, self.d)
        root = self.d.xpos[self.m.body("fetcher_link00").id]
        rmat = self.d.xmat[self.m.body("fetcher_link00").id].reshape(3, 3)
        to = rmat.T @ (handle_pos - root)
        seed[0] = np.clip(math.atan2(to[1], to[0]), self.lo[0], self.hi[0])
        keys = np.zeros((NKEY, 6))
        errs = np.zeros((NKEY, 2))
        keys[K_STOW] = constants.ARM_STOW_Q_RAD
        q, *errs[K_STAGE] = self.solve(seed, pre_pos + cfg.stage_rise_m * up, handle_mat)
        keys[K_STAGE] = q
        for i in range(APPROACH_SEGMENTS + 1):
            u = i / APPROACH_SEGMENTS
            q, *errs[K_PREGRASP + i] = self.solve(q, pre_pos + u * (handle_pos - pre_pos), handle_mat)
            keys[K_PREGRASP + i] = q
        q, *errs[K_LIFT] = self.solve(q, handle_pos + cfg.lift_m * up, handle_mat)
        keys[K_LIFT] = q
        return keys, errs


def rot_error(target_mat: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``mat`` to ``target_mat``."""
    qt, qc, dq = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(qt, np.ascontiguousarray(target_mat).reshape(9))
    mujoco.mju_mat2Quat(qc, np.ascontiguousarray(mat).reshape(9))
    mujoco.mju_subQuat(dq, qt, qc)          # in the current frame
    return mat.reshape(3, 3) @ dq


class RegisteredAlignment:
    """Per-world arm keyframes, solved when each world's fetcher enters STAGE (both backends).

    ``keys (nworld, NKEY, 6)`` starts as the stow pose everywhere (the only keyframe used before
    STAGE). :meth:`update` solves the worlds whose fetcher mode is STAGE for the first time, from
    the base pose given (the one the simulation reached), and returns their indices."""

    def __init__(self, scenes: list[str], cfg: GraspConfig = GraspConfig()):
        self.ik = ArmIK(cfg)
        n = len(scenes)
        poses = {s: registered_handle_pose(s) for s in set(scenes)}
        self.handle_pos = np.stack([poses[s][0] for s in scenes]) if n else np.zeros((0, 3))
        self.handle_mat = np.stack([poses[s][1] for s in scenes]) if n else np.zeros((0, 3, 3))
        self.keys = np.tile(np.array(constants.ARM_STOW_Q_RAD), (n, NKEY, 1))
        self.solved = np.zeros(n, dtype=bool)
        self.ik_err = np.full((n, NKEY, 2), np.nan)      # per keyframe: position m, rotation rad
        self.base_pose = np.full((n, 7), np.nan)     # where each world's base was when it aligned

    def due(self, fetcher_mode: np.ndarray) -> np.ndarray:
        return np.nonzero((fetcher_mode == Mode.STAGE) & ~self.solved)[0]

    def solve(self, worlds: np.ndarray, base_pos: np.ndarray, base_quat: np.ndarray) -> None:
        """Solve ``worlds`` for bases at ``base_pos (m, 3)`` / ``base_quat (m, 4)``."""
        for j, w in enumerate(worlds):
            self.keys[w], self.ik_err[w] = self.ik.keyframes(base_pos[j], base_quat[j], self.handle_pos[w],
                                                             self.handle_mat[w])
            self.base_pose[w] = np.concatenate([base_pos[j], base_quat[j]])
            self.solved[w] = True

    def realign(self, w: int, base_pos, base_quat, object_xyz, object_yaw: float) -> None:
        """A repair's re-alignment of world ``w`` (both backends): the approach, grasp and lift
        keyframes solved for a base at ``base_pos (3,)`` / ``base_quat (4,)`` to the handle of an
        upright cup at ``object_xyz`` with heading ``object_yaw``; the stow and stage keyframes
        stay (the re-staged arm starts its approach from them)."""
        keep = self.keys[w, [K_STOW, K_STAGE]].copy()
        self.handle_pos[w], self.handle_mat[w] = handle_pose_of(np.asarray(object_xyz, float), float(object_yaw))
        self.solve(np.array([w]), np.asarray(base_pos, float)[None], np.asarray(base_quat, float)[None])
        self.keys[w, [K_STOW, K_STAGE]] = keep
