"""CPU fallback backend: C MuJoCo, one model copy per world, all worlds stepped by ``mujoco.rollout``.

Per tick the controllers (numpy over ``nworld``) produce, for every substep, the actuator targets
and the kinematic root poses (mocap) of both robots; one ``Rollout.rollout`` call steps all active
worlds ``nsub`` substeps on a persistent thread pool and returns every substep's state and
sensordata, from which the snapshot is assembled with array slicing only.

Per-world perturbations (object mass, contact friction, starts, object pose) go into the per-world
model copy and initial state once, before stabilization.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import mujoco
import mujoco.rollout
import numpy as np

from guidefetch.sim.control import controllers
from guidefetch.sim.control.start import mission_start
from guidefetch.sim.model import constants
from guidefetch.sim.model.index import ModelIndex
from guidefetch.sim.model.mjcf import build_mission_model
from guidefetch.sim.model.world import WorldSpec, apply_world_model
from guidefetch.vocab import NFIELD, ROBOTS, SNAPSHOT_FIELDS, Mode

if TYPE_CHECKING:
    from guidefetch.sim.control.policy import NavPolicy

SPEC_CTRL = int(mujoco.mjtState.mjSTATE_CTRL)
SPEC_MOCAP = int(mujoco.mjtState.mjSTATE_MOCAP_POS) | int(mujoco.mjtState.mjSTATE_MOCAP_QUAT)
SPEC_STATE = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)


class CpuBackend:
    """C MuJoCo backend (see module docstring)."""

    name = "cpu"

    def __init__(self, worlds: list[WorldSpec], controller: controllers.ControllerConfig | None = None,
                 nthread: int | None = None, gait: str | None = None):
        import os

        self.cfg = controller or controllers.ControllerConfig()
        self.worlds = list(worlds)
        self.nworld = n = len(worlds)
        self.nsub = int(self.cfg.control_substeps)
        self.dt_s = constants.TIMESTEP_S
        base = {s: build_mission_model(s) for s in sorted({w.scene for w in worlds})}
        self.ix = ModelIndex(next(iter(base.values())))
        ix = self.ix
        self.models = []
        for w in worlds:
            m = build_mission_model(w.scene)
            apply_world_model(m, w.perturbation, float(self.cfg.fault_object_mass_scale))
            self.models.append(m)
        m0 = self.models[0]
        self.nstate = mujoco.mj_stateSize(m0, SPEC_STATE)
        self.nu = m0.nu
        self.nctrl = mujoco.mj_stateSize(m0, SPEC_CTRL | SPEC_MOCAP)
        self.nsens = m0.nsensordata
        self.nthread = nthread or max(1, min(os.cpu_count() or 1, n))
        # rollout needs MjData of the same size signature as each model: scenes differ in ngeom,
        # so each scene has its own thread datas and is stepped in its own rollout call per tick
        self.scene_of = np.array([w.scene for w in worlds])
        self._datas_by_scene = {sc: [mujoco.MjData(base[sc]) for _ in range(self.nthread)] for sc in base}
        self._pool = mujoco.rollout.Rollout(nthread=self.nthread)

        # --- routes, starts, transport (model.mission_start: as the warp backend) --------------------
        ms = mission_start(self.worlds)
        geoms = self.geoms = ms.geoms
        self.routes, self.parked = ms.routes, ms.parked
        speed = {"guider": 0.0 if self.cfg.fault_guider_blocked else self.cfg.guider_speed_mps,
                 "fetcher": self.cfg.fetcher_speed_mps}
        self.transport = {r: controllers.RouteTransport(self.routes, ms.start_xy[r], ms.start_yaw[r],
                                                        ms.offset_xy[r], speed[r],
                                              self.cfg.turn_blend_m, self.cfg.yaw_rate_rps)
                          for r in ROBOTS}
        self.grasp_cfg, self.alignment, self.jaw_open_rad = ms.grasp_cfg, ms.alignment, ms.jaw_open_rad
        self.root_z = ms.root_z
        gait = gait or self.cfg.gait
        self.gait_kind = gait
        self.gait = {r: controllers.gait_from_config(gait, robot=r, stand_q=np.tile(ms.stand_q[r], 4),
                                           nworld=n, stride_m=self.cfg.gait_stride_m,
                                           thigh_amp=self.cfg.gait_thigh_amp_rad, calf_amp=self.cfg.gait_calf_amp_rad)
                     for r in ROBOTS}
        for g in self.gait.values():
            if hasattr(g, "LEG_PHASE"):
                g.LEG_PHASE = ix.leg_phase
        self.nav: NavPolicy | None = None
        if gait.startswith("policy"):
            self._init_nav(gait, geoms)

        # --- initial state -------------------------------------------------------------------------
        self.state = np.zeros((n, self.nstate))
        self.ctrl = np.zeros((n, self.nu))
        for i, (w, m) in enumerate(zip(worlds, self.models)):
            d = self._datas_by_scene[w.scene][0]
            mujoco.mj_resetData(m, d)
            self._place(m, d, i, w)
            mujoco.mj_forward(m, d)
            mujoco.mj_getState(m, d, self.state[i], SPEC_STATE)
            self.ctrl[i] = d.ctrl
        # mocap root poses for every substep of the current tick, (nworld, nsub, 2, 3|4)
        self._mpos = np.zeros((n, self.nsub, 2, 3))
        self._mquat = np.zeros((n, self.nsub, 2, 4))
        self.mocap_pos = np.zeros((n, 2, 3))
        self.mocap_quat = np.zeros((n, 2, 4))
        for r in ROBOTS:
            k = ix.mocap[r]
            self.mocap_pos[:, k, :2] = self.transport[r].xy
            self.mocap_pos[:, k, 2] = self.root_z[r]
            self.mocap_quat[:, k] = controllers.yaw_to_quat(self.transport[r].yaw)
        self.time_w = np.zeros(n)
        self.sync_rel: np.ndarray | None = None
        self.last_snapshot: np.ndarray | None = None
        self.active = np.ones(n, dtype=bool)
        self.fields = {f: i for i, f in enumerate(SNAPSHOT_FIELDS)}
        self.nfield = NFIELD
        self.stand_ctrl = self.ctrl.copy()
        self._was_sync = np.zeros(n, dtype=bool)
        self.steps_total = 0
        self.physics_s = 0.0          # wall time inside mujoco.rollout (stabilization included)

    def mocap_pose(self, world: int) -> tuple[np.ndarray, np.ndarray]:
        """The mocap root positions ``(2, 3)`` and quaternions ``(2, 4)`` of ``world`` at the last
        substep of the latest tick (what its physics saw)."""
        return self._mpos[world, -1], self._mquat[world, -1]

    # -- setup ------------------------------------------------------------------------------------
    def _init_nav(self, gait: str, geoms: dict) -> None:
        """With trained policies, the guider's recurrent lidar navigation policy gives its local
        planar commands (paper 4.3), fed to the guider's gait policy; the route shield still
        transports the root. Lidar: analytic batched casts against the registered scene boxes."""
        from guidefetch.sim.control.lidar import BatchLidar, scene_boxes
        from guidefetch.sim.control.policy import NavPolicy, policy_file

        path = policy_file(gait, "guider_nav.npz")
        if path.name != "guider_nav.npz":          # "policy:<file>": its neighbour
            path = path.parent / "guider_nav.npz"
        if not path.is_file():
            return
        self.nav = NavPolicy(path, nworld=self.nworld)
        self.lidar = BatchLidar([scene_boxes(geoms[w.scene]) for w in self.worlds], constants.GUIDER_LIDAR_RAYS,
                                constants.GUIDER_LIDAR_FOV_RAD, self.nav.lidar_range_m)
        self.nav_every = max(1, int(round(0.1 / (self.dt_s * self.nsub))))   # 10 Hz, as trained
        self.nav_cmd = np.zeros((self.nworld, 3))
        self.nav_route = np.full(self.nworld, -1)
        self.nav_goal = self.routes.end_xy[:, 0]          # guider.start_final's final waypoint
        self._tick = 0

    def _nav_step(self, mode: np.ndarray, route: np.ndarray) -> None:
        nav = self.nav
        assert nav is not None, "_nav_step runs only with a navigation policy loaded"
        active = (mode == Mode.NAVIGATE) & ~self.parked
        started = active & (route != self.nav_route)
        if started.any():
            nav.reset(started)
        self.nav_route = np.where(active, route, self.nav_route)
        if self._tick % self.nav_every == 0 and active.any():
            tr = self.transport["guider"]
            lidar = np.full((self.nworld, len(self.lidar.angles)), self.lidar.range_m)
            w = np.nonzero(active)[0]
            lidar[w] = self.lidar.scan(w, tr.xy[w], tr.yaw[w])
            vel_b = np.column_stack([np.full(self.nworld, tr.speed), np.zeros(self.nworld), np.zeros(self.nworld)])
            cmd = nav.commands(lidar, nav.state(tr.xy, tr.yaw, self.nav_goal, vel_b))
            self.nav_cmd[active] = cmd[active]
        self.nav_cmd[~active] = 0.0
        self._tick += 1

    def _place(self, m, d, i, w: WorldSpec) -> None:
        from guidefetch.sim.model.world import reset_mission_data

        reset_mission_data(m, d, w.scene, w.schedule, w.perturbation)

    def _align(self, fetcher_mode: np.ndarray) -> None:
        """Registered-pose alignment of the worlds whose fetcher has just stopped at pickup (STAGE):
        IK from the base pose the transport reached (grasp.RegisteredAlignment)."""
        due = self.alignment.due(fetcher_mode)
        if len(due):
            tr = self.transport["fetcher"]
            pos = np.column_stack([tr.xy[due], np.full(len(due), self.root_z["fetcher"])])
            self.alignment.solve(due, pos, controllers.yaw_to_quat(tr.yaw[due]))

    def robot_yaw(self, world: int) -> tuple[float, float]:
        """The guider's and the fetcher's headings (rad) of ``world`` now."""
        return float(self.transport["guider"].yaw[world]), float(self.transport["fetcher"].yaw[world])

    def restage(self, world: int) -> None:
        """A repair's grasp re-stages from where the arm is: its STAGE blends from the arm target
        of the last tick (into ``controllers.K_STOW``) to the stage pose."""
        w = int(world)
        self.alignment.keys[w, controllers.K_STOW] = self.ctrl[w, self.ix.arm_act]

    def realign(self, world: int, object_xyz, object_yaw: float) -> None:
        """Re-align ``world``'s arm for a repair's grasp once it has re-staged: the approach, grasp
        and lift keyframes solved from the base pose the fetcher holds to the handle of an upright
        object at ``object_xyz`` with heading ``object_yaw`` (the observed pose); the stow and stage
        keyframes stay, so the approach starts where the arm is."""
        w = int(world)
        tr = self.transport["fetcher"]
        self.alignment.realign(w, [tr.xy[w, 0], tr.xy[w, 1], self.root_z["fetcher"]],
                               controllers.yaw_to_quat(tr.yaw[w]), object_xyz, object_yaw)

    def route_end_xy(self) -> np.ndarray:
        return self.routes.end_xy

    # -- stepping -----------------------------------------------------------------------------------
    def control_block(self, idx, ctrl_seq, mpos_seq, mquat_seq) -> np.ndarray:
        blk = np.empty((len(idx), self.nsub, self.nctrl))
        blk[:, :, :self.nu] = ctrl_seq
        blk[:, :, self.nu:self.nu + 6] = mpos_seq.reshape(len(idx), self.nsub, 6)
        blk[:, :, self.nu + 6:] = mquat_seq.reshape(len(idx), self.nsub, 8)
        return blk

    def rollout(self, idx: np.ndarray, control: np.ndarray):
        t0 = time.perf_counter()
        state = np.empty((len(idx), self.nsub, self.nstate))
        sens = np.empty((len(idx), self.nsub, self.nsens))
        scenes = self.scene_of[idx]
        for sc, datas in self._datas_by_scene.items():
            sel = np.nonzero(scenes == sc)[0]
            if len(sel) == 0:
                continue
            w = idx[sel]
            st, se = self._pool.rollout([self.models[i] for i in w], datas, self.state[w], control[sel],
                                        control_spec=SPEC_CTRL | SPEC_MOCAP, nstep=self.nsub)
            state[sel], sens[sel] = st, se
        self.steps_total += len(idx) * self.nsub
        self.physics_s += time.perf_counter() - t0
        return state, sens

    def stabilize(self) -> None:
        n_ticks = max(1, int(round(self.cfg.stabilization_s / (self.dt_s * self.nsub))))
        idx = np.arange(self.nworld)
        ctrl = np.repeat(self.ctrl[:, None, :], self.nsub, 1)
        mp = np.repeat(self.mocap_pos[:, None], self.nsub, 1)
        mq = np.repeat(self.mocap_quat[:, None], self.nsub, 1)
        blk = self.control_block(idx, ctrl, mp, mq)
        for _ in range(n_ticks):
            state, sens = self.rollout(idx, blk)
            self.state[:] = state[:, -1]
        self._sens_last = sens[:, -1]
        # the last settled row is every world's anchor until its first simulated mission tick
        rows = np.empty((self.nworld, 1, self.nfield))
        self._rows(rows, sens[:, -1:], np.zeros((self.nworld, 1)), np.ones((self.nworld, 1)), np.ones((self.nworld, 1)))
        self.anchor = rows[:, 0].copy()
        self.anchor_yaw = self.transport["fetcher"].yaw.copy()
        self.time_w[:] = 0.0


    def _arm_targets(self, mode: np.ndarray, elapsed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arm joint targets ``(nworld, 6)`` and jaw targets ``(nworld,)`` (controllers.arm_targets)."""
        return controllers.arm_targets(mode, elapsed, self.alignment.keys, self.exec_cfg, self.grasp_cfg.close_s,
                             self.jaw_open_rad, constants.GRIPPER_RANGE_RAD[1], self.cfg.fault_gripper_never_closes)

    def set_executor_config(self, gate_cfg: dict) -> None:
        """Phase durations the controllers interpolate over (owned by the Rust gate config)."""
        self.exec_cfg = gate_cfg

    def tick(self, commands: dict[str, np.ndarray], advance: np.ndarray | None = None,
             physics: np.ndarray | None = None) -> np.ndarray:
        """One control tick of the active worlds in ``advance`` (default: all), each on its own
        clock; those in ``physics`` (default: all advanced) are stepped by ``mujoco.rollout``, the
        others get kinematic rows (``stepping.rigid_rows``) from their last simulated row."""
        from guidefetch.sim.backends.stepping import rigid_rows

        ix, n, ns = self.ix, self.nworld, self.nsub
        mode, route, elapsed = commands["mode"], commands["route"], commands["mode_elapsed_s"]
        active, sync = commands["active"], commands["sync_object"]
        adv = active if advance is None else active & advance
        phys = adv if physics is None else adv & physics
        idx = np.nonzero(adv)[0]
        out = np.empty((n, ns, self.nfield))
        if self.last_snapshot is not None:
            out[:] = self.last_snapshot[:, -1:, :]
        if len(idx) == 0:
            return out
        xy, yaw, prog = {}, {}, {}
        yaw_prev = self.transport["fetcher"].yaw.copy()
        for r, k in (("guider", 0), ("fetcher", 1)):
            before = self.transport[r].xy.copy()
            xy[r], yaw[r], prog[r] = self.transport[r].advance(mode[:, k], route[:, k], ns, self.dt_s,
                                                               None if advance is None else adv)
            step = np.linalg.norm(self.transport[r].xy - before, axis=1)
            moving = step > 0
            g = self.gait[r]
            if hasattr(g, "set_observation"):   # trained policy: give it the measured leg state
                nq = self.models[0].nq
                obs = {"joint_pos": self.state[:, 1 + ix.leg_qadr[r]],
                       "joint_vel": self.state[:, 1 + nq + ix.leg_dadr[r]]}
                if r == "guider" and self.nav is not None:
                    self._nav_step(mode[:, 0], route[:, 0])
                    obs["command"] = np.where(moving[:, None], self.nav_cmd, 0.0)
                g.set_observation(**obs)
            self.ctrl[:, ix.leg_act[r]] = g.targets(moving, step)
            m = ix.mocap[r]
            self._mpos[:, :, m, :2] = xy[r]
            self._mpos[:, :, m, 2] = self.root_z[r]
            self._mquat[:, :, m] = controllers.yaw_to_quat(yaw[r])
        self._align(mode[:, 1])
        qa, qg = self._arm_targets(mode[:, 1], elapsed[:, 1])
        self.ctrl[:, ix.arm_act] = qa
        self.ctrl[:, ix.gripper_act] = qg
        t = self.time_w[idx, None] + self.dt_s * np.arange(1, ns + 1)[None, :]
        tw = np.empty((n, ns))
        tw[idx] = t
        pidx = np.nonzero(phys)[0]
        if len(pidx):
            ctrl = np.repeat(self.ctrl[pidx, None, :], ns, 1)
            blk = self.control_block(pidx, ctrl, self._mpos[pidx], self._mquat[pidx])
            state, sens = self.rollout(pidx, blk)
            # object pose synchronization with the end effector, only after the hold gate passed
            self._sync(pidx, sync[pidx], state, sens, yaw["fetcher"][pidx, -1], yaw_prev[pidx])
            self.state[pidx] = state[:, -1]
            o = out[pidx]
            self._rows(o, sens, tw[pidx], prog["guider"][pidx], prog["fetcher"][pidx])
            out[pidx] = o
            self.anchor[pidx] = o[:, -1]
            self.anchor_yaw[pidx] = yaw["fetcher"][pidx, -1]
        kin = np.nonzero(adv & ~phys)[0]
        if len(kin):
            o = out[kin]
            rigid_rows(o, self.anchor[kin], self.anchor_yaw[kin], self.fields, tw[kin], xy["guider"][kin],
                       xy["fetcher"][kin], yaw["fetcher"][kin], prog["guider"][kin], prog["fetcher"][kin],
                       np.asarray(sync[kin], dtype=bool))
            out[kin] = o
        self.time_w[idx] = t[:, -1]
        self.last_snapshot = out
        return out

    # The window groups of the ``jump`` stepping mode. Every world reaches its window in the first
    # core calls, so the groups alone decide when records land: a batch of at least WINDOW_GROUPS
    # worlds is split into at least that many groups (groups of nworld // WINDOW_GROUPS), so an
    # interrupted run keeps most of its episodes, of at most WINDOW_GROUP_CAP worlds, so records
    # land every few seconds even in a sweep. Fewer, larger groups cost less: a window tick's host
    # work is paid once per group.
    WINDOW_GROUPS = 8
    WINDOW_GROUP_CAP = 256
    # One core call runs a world at most this many ticks (50 s of mission time): a world that is
    # not yet at its window goes on in the next call, so Ctrl-C is seen between calls even when a
    # blocked robot keeps a world kinematic until its timeout.
    JUMP_CHUNK_TICKS = 2500

    @property
    def window_group_max(self) -> int:
        """The most worlds one window group of the ``jump`` mode holds (see WINDOW_GROUPS)."""
        return max(1, min(self.WINDOW_GROUP_CAP, self.nworld // self.WINDOW_GROUPS))

    def jump(self, ex, worlds: np.ndarray) -> np.ndarray:
        """Run the active worlds in ``worlds`` (bool ``(nworld,)``, outside their windows) through
        their kinematic ticks to their next event, in the core (``_core.kinematic_run``,
        ``core/src/kinematic.rs``): each until its fetcher enters its window or it ends, at most
        ``JUMP_CHUNK_TICKS``. Their transport, gait phase, clock and last snapshot rows are updated
        as ``tick`` would have over the same ticks; returns the ticks each world ran."""
        from guidefetch import _core
        from guidefetch.sim.backends.stepping import WINDOW_MODES

        strides = {float(self.gait[r].stride) for r in ROBOTS}
        if len(strides) != 1 or not all(hasattr(self.gait[r], "phase") for r in ROBOTS):
            raise ValueError("jump: expected the scripted gait with one stride for both robots")
        if self.last_snapshot is None:
            self.last_snapshot = np.repeat(self.anchor[:, None, :], self.nsub, 1)
        robots = []
        for r in ROBOTS:
            tr, g = self.transport[r], self.gait[r]
            g.phase = np.require(g.phase, np.float64, ['C', 'W'])
            robots.append((*tr.core_state(), g.phase, tr.speed))
        tr, t = self.transport["fetcher"], self.routes
        g = self.transport["guider"]
        turn_g, turn_f = (g.blend, g.yaw_rate, g.turn_tol), (tr.blend, tr.yaw_rate, tr.turn_tol)
        if turn_g != turn_f:
            raise ValueError("jump: expected one turn blend, yaw rate and turn tolerance for both robots; found "
                             f"guider {turn_g}, fetcher {turn_f}")
        return _core.kinematic_run(
            ex, np.ascontiguousarray(worlds, dtype=bool), self.JUMP_CHUNK_TICKS, t.waypoints, t.cum_m, t.count,
            t.length_m, robots, tr.blend, tr.yaw_rate, tr.turn_tol, strides.pop(), self.anchor, self.anchor_yaw,
            self.time_w, [int(m) for m in controllers.MOVING_MODES],
            [bool(x) for x in controllers.mode_table(WINDOW_MODES)], self.dt_s, self.last_snapshot)

    @property
    def time_s(self) -> float:
        """The latest mission clock of any world (each world keeps its own)."""
        return float(self.time_w.max())

    def _rows(self, o: np.ndarray, sens: np.ndarray, t: np.ndarray, prog_g: np.ndarray, prog_f: np.ndarray) -> None:
        """Snapshot rows ``o (m, nsub, NFIELD)`` from sensordata ``(m, nsub, nsens)``."""
        S, F = self.ix.sensors, self.fields
        o[:, :, F["time_s"]] = t
        a, _ = S["guider_root_pos"]
        o[:, :, F["guider_x"]], o[:, :, F["guider_y"]] = sens[:, :, a], sens[:, :, a + 1]
        a, _ = S["fetcher_root_pos"]
        o[:, :, F["fetcher_x"]], o[:, :, F["fetcher_y"]] = sens[:, :, a], sens[:, :, a + 1]
        o[:, :, F["guider_route_progress"]] = prog_g
        o[:, :, F["fetcher_route_progress"]] = prog_f
        o[:, :, F["stator_contact"]] = sens[:, :, S["stator_contact"][0]] > 0
        o[:, :, F["jaw_contact"]] = sens[:, :, S["jaw_contact"][0]] > 0
        a, _ = S["object_pos"]
        o[:, :, F["object_x"]:F["object_z"] + 1] = sens[:, :, a:a + 3]
        a, _ = S["object_quat"]
        o[:, :, F["object_qw"]:F["object_qz"] + 1] = sens[:, :, a:a + 4]
        o[:, :, F["separation_m"]] = sens[:, :, S["separation"][0]]
        a, _ = S["ee_pos"]
        o[:, :, F["ee_x"]:F["ee_z"] + 1] = sens[:, :, a:a + 3]
        a, _ = S["grasp_ref_pos"]
        o[:, :, F["grasp_ref_x"]:F["grasp_ref_z"] + 1] = sens[:, :, a:a + 3]

    def _sync(self, idx, sync, state, sens, root_yaw, yaw_prev) -> None:
        """Kinematically carry the object with the end effector (assisted delivery).

        The object's pose relative to the end effector (in the fetcher's heading frame) is captured
        from the last substep before synchronization starts (the end of the passed hold), then
        imposed at the end of every tick; its velocity is zeroed."""
        ix, F = self.ix, self.fields
        if self.sync_rel is None:
            self.sync_rel = np.zeros((self.nworld, 3))
            self.sync_q = np.zeros((self.nworld, 4))
        q0 = 1 + ix.obj_qadr      # FULLPHYSICS state = [time, qpos, qvel, act, ...]
        v0 = 1 + self.models[0].nq + ix.obj_dadr
        ee_a = ix.sensors["ee_pos"][0]
        new = sync & ~self._was_sync[idx]
        if new.any():
            assert self.last_snapshot is not None, "a world starts its object sync after a simulated tick"
            w = idx[new]
            prev = self.last_snapshot[w, -1]
            rel = prev[:, F["object_x"]:F["object_z"] + 1] - prev[:, F["ee_x"]:F["ee_z"] + 1]
            self.sync_rel[w, :2] = controllers.rot2(rel[:, :2], -yaw_prev[new])
            self.sync_rel[w, 2] = rel[:, 2]
            self.sync_q[w] = controllers.quat_mul(controllers.yaw_to_quat(-yaw_prev[new]),
                                                 prev[:, F["object_qw"]:F["object_qz"] + 1])
        if sync.any():
            w = idx[sync]
            pos = sens[sync, -1, ee_a:ee_a + 3].copy()
            pos[:, :2] += controllers.rot2(self.sync_rel[w, :2], root_yaw[sync])
            pos[:, 2] += self.sync_rel[w, 2]
            st = state[sync, -1]
            st[:, q0:q0 + 3] = pos
            st[:, q0 + 3:q0 + 7] = controllers.quat_mul(controllers.yaw_to_quat(root_yaw[sync]), self.sync_q[w])
            st[:, v0:v0 + 6] = 0.0
            state[sync, -1] = st
        self._was_sync[idx] = sync

