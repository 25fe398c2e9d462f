"""GPU backend: every world of the batch in ONE mujoco_warp model/data pair, controllers as warp
kernels (``sim/warp_kernels.py``), ``nsub`` physics substeps per control tick replayed as one CUDA
graph.

The device model -- one stripped mission model shared by every scene of the batch, with the
scene geometry and the per-world perturbations in batched model fields -- is prepared on the host
by :mod:`guidefetch.sim.warp_model`; this module puts it on the device and runs it. The mission
start (routes, start poses and offsets, parked guiders, standing pose, grasp alignment) is
:func:`guidefetch.sim.model.mission_start`, the same as the CPU backend's.

One control tick (``tick``)::

    host: pack executor commands -> pinned (nworld, NCMD) float64; launch the tick graph; synchronize
    graph: H2D commands, control_tick (transport, gait, arm, sync capture)
           nsub x [substep_begin (snapshot row k-1 | mocap of k, frozen hold), mjw.step, pad_contacts]
           tick_finish (last snapshot row, object sync, frozen rows, anchors), advance_clock,
           D2H snapshot (nworld, nsub, NFIELD) float64 -> pinned numpy view -> executor

The device model carries no sensors (``warp_model.strip_visual``): the snapshot rows read what the
CPU backend's sensors read from the step's kinematics and contacts, and compute the separation.

Event stepping (``sim/stepping.py``) marks per tick which worlds advance (``CMD_ACTIVE``) and
which of those the physics steps (``CMD_PHYS``); the others get rigid rows from their anchors
(``_rigid_row``), and a tick that steps no world launches the graph captured without the physics
steps. Worlds the physics does not step are held as finished worlds are (below) and resume from
the positions, velocities and warm start they were frozen with; each world keeps its own clock.

Finished worlds (``active`` False) are held at their final state by ``substep_begin``, parked
out of contact (robots ``constants.WARP_PARK_DZ_M`` up, the cup twice that) so they cost the
batch no collision or solver work, and skipped by every controller/snapshot kernel; their rows
repeat the last values (as on the CPU, which stops stepping them).
Sequential worlds park the guider far outside the scene (its geoms never collide in mission
models). Grasp keyframes are solved on the host per world, when its fetcher enters STAGE, from the
device's float64 transport state (the base pose reached; ``grasp.RegisteredAlignment``, as the CPU
backend) and copied in place into the array the tick graph reads.

Importable without warp: the warp imports happen in the constructor, which raises
:class:`guidefetch.errors.BackendUnavailable` when warp, mujoco_warp or a CUDA device is missing
(``device="cpu"`` runs warp's CPU device, for smoke tests only).
"""
from __future__ import annotations

import os
import time

import mujoco
import numpy as np

from guidefetch.errors import BackendUnavailable, ConfigError
from guidefetch.sim import constants as C
from guidefetch.sim import controllers as K
from guidefetch.sim import warp_model as WM
from guidefetch.sim.backend import WorldSpec
from guidefetch.sim.model import SEPARATION_CUTOFF_M, MissionStart, ModelIndex, mission_start
from guidefetch.vocab import ROBOTS


def _import_warp(device: str | None):
    try:
        import warp as wp
        import mujoco_warp as mjw
    except ImportError as e:
        raise BackendUnavailable(f"backend warp: needs warp-lang and mujoco-warp importable; found: {e}") from None
    setattr(wp.config, "quiet", True)          # not in warp's config stubs
    wp.init()
    dev = device or os.environ.get("GUIDEFETCH_WARP_DEVICE") or "cuda:0"
    if dev.startswith("cuda") and wp.get_cuda_device_count() == 0:
        raise BackendUnavailable("backend warp: expected a CUDA device; found none "
                                 "(use --backend cpu, or GUIDEFETCH_WARP_DEVICE=cpu for a slow smoke test)")
    return wp, mjw, dev


class WarpBackend:
    """mujoco_warp backend (see module docstring). Same interface as :class:`CpuBackend`."""

    name = "warp"

    def __init__(self, worlds: list[WorldSpec], controller: K.ControllerConfig | None = None,
                 gait: str | None = None, device: str | None = None, use_graph: bool | None = None,
                 solver_iterations: int | None = None, jacobian: str | None = None,
                 nconmax: int | None = None, njmax: int | None = None, box_box: str | None = None,
                 park_dz_m: float | None = None):
        """``solver_iterations`` / ``jacobian`` / ``nconmax`` / ``njmax`` / ``box_box`` /
        ``park_dz_m`` override constants.WARP_* (benchmarks and profiles only: run records carry
        the constants)."""
        gait = gait or (controller.gait if controller else "scripted")
        if gait != "scripted":
            raise ConfigError(f"backend warp: gait {gait!r} is not implemented as a kernel; expected 'scripted' "
                              "(use --backend cpu for policy gaits)")
        if not worlds:
            raise ConfigError("backend warp: expected at least one world; found none")
        wp, mjw, dev = _import_warp(device)
        self.wp, self.mjw, self.device = wp, mjw, dev
        from guidefetch.sim import warp_kernels as WK

        self.WK = WK
        t0 = time.perf_counter()
        self.cfg = controller or K.ControllerConfig()
        self.worlds = list(worlds)
        self.nworld = n = len(worlds)
        self.nsub = int(self.cfg.control_substeps)
        self.dt_s = C.TIMESTEP_S
        self.jacobian = jacobian or C.WARP_JACOBIAN
        self.mjm, scene_models = WM.shared_mission_model({w.scene for w in worlds}, self.jacobian)
        mjm = self.mjm
        if abs(mjm.opt.timestep - self.dt_s) > 1e-12:
            raise ConfigError(f"backend warp: model timestep {mjm.opt.timestep} != TIMESTEP_S {self.dt_s}")
        self.ix = ModelIndex(mjm)
        from guidefetch import _core

        self.fields = {f: i for i, f in enumerate(_core.SNAPSHOT_FIELDS)}
        self.nfield = len(self.fields)
        self._check_field_layout()

        # --- routes, starts, grasp alignment (model.mission_start: as the CPU backend) -------------
        ms = mission_start(self.worlds)
        self.geoms, self.routes, self.parked, self.root_z = ms.geoms, ms.routes, ms.parked, ms.root_z
        self.offset_xy = np.stack([ms.offset_xy[r] for r in ROBOTS], 1)             # (n, 2 robots, 2)
        from guidefetch.sim import grasp as G_

        if (WK.K_STOW, WK.K_STAGE, WK.K_PREGRASP, WK.K_GRASP, WK.K_LIFT, WK.NKEY) != (
                G_.K_STOW, G_.K_STAGE, G_.K_PREGRASP, G_.K_GRASP, G_.K_LIFT, G_.NKEY):
            raise ConfigError("backend warp: warp_kernels' keyframe slots differ from sim/controllers.py's")
        self.grasp_cfg, self.alignment, self.jaw_open_rad = ms.grasp_cfg, ms.alignment, ms.jaw_open_rad
        self.exec_cfg: dict | None = None

        # --- model with batched per-world fields (warp_model) --------------------------------------
        scale = float(getattr(self.cfg, "fault_object_mass_scale", 1.0))
        per_world = [WM.world_model_fields(mjm, scene_models[w.scene], w, scale) for w in worlds]
        self.model_fields = {f: np.stack([p[f] for p in per_world]) for f in WM.BATCHED_FIELDS}
        with wp.ScopedDevice(dev):
            self.m = mjw.put_model(mjm, batch_sizes={f: n for f in WM.BATCHED_FIELDS})
            for f in WM.BATCHED_FIELDS:
                getattr(self.m, f).assign(self.model_fields[f].astype(np.float32))
            self.solver_iterations = int(solver_iterations or C.WARP_SOLVER_ITERATIONS)
            self.box_box = box_box or C.WARP_BOX_BOX
            self.park_dz_m = float(C.WARP_PARK_DZ_M if park_dz_m is None else park_dz_m)
            if self.park_dz_m < 0.0:
                raise ConfigError(f"backend warp: park_dz_m expected >= 0 (0 = no parking); found {self.park_dz_m}")
            WM.set_device_options(self.m, mjw, self.solver_iterations, self.box_box)
            self.nconmax = int(nconmax or C.WARP_NCONMAX_PER_WORLD)
            self.njmax = int(njmax or C.WARP_NJMAX_PER_WORLD)
            self.d = mjw.make_data(mjm, nworld=n, nconmax=self.nconmax, njmax=self.njmax)
        self._initial_state()
        self._alloc(ms)
        self.use_graph = (dev.startswith("cuda") if use_graph is None else bool(use_graph))
        self._graph_tick = self._graph_phys = self._graph_kin = None
        self.time_w = np.zeros(n)
        self.steps_total = 0
        self.setup_s = time.perf_counter() - t0
        self.compile_s: float | None = None       # first graph capture / first launch (kernel compile), set lazily

    # -- setup ------------------------------------------------------------------------------------
    def _check_field_layout(self) -> None:
        WK = self.WK
        want = {"time_s": WK.F_TIME, "guider_x": WK.F_GX, "guider_y": WK.F_GY, "fetcher_x": WK.F_FX,
                "fetcher_y": WK.F_FY, "guider_route_progress": WK.F_GPROG, "fetcher_route_progress": WK.F_FPROG,
                "stator_contact": WK.F_STATOR, "jaw_contact": WK.F_JAW, "object_x": WK.F_OBJ,
                "object_qw": WK.F_OBJQ, "separation_m": WK.F_SEP, "ee_x": WK.F_EE, "grasp_ref_x": WK.F_REF}
        bad = {k: (v, self.fields.get(k)) for k, v in want.items() if self.fields.get(k) != v}
        if bad or self.nfield != 23:
            raise ConfigError(f"backend warp: snapshot layout (column: kernel, _core) mismatch {bad}; nfield {self.nfield}")

    def _initial_state(self) -> None:
        """Per-world initial state by the CPU path (world.reset_mission_data) on the shared model."""
        from guidefetch.sim.world import reset_mission_data

        mjm, n = self.mjm, self.nworld
        d = mujoco.MjData(mjm)
        self.qpos0 = np.zeros((n, mjm.nq))
        self.ctrl0 = np.zeros((n, mjm.nu))
        self.mocap_pos0 = np.zeros((n, mjm.nmocap, 3))
        self.mocap_quat0 = np.zeros((n, mjm.nmocap, 4))
        for i, w in enumerate(self.worlds):        # setup only, not in the tick loop
            reset_mission_data(mjm, d, w.scene, w.schedule, w.perturbation)
            self.qpos0[i], self.ctrl0[i] = d.qpos, d.ctrl
            self.mocap_pos0[i], self.mocap_quat0[i] = d.mocap_pos, d.mocap_quat
        wp = self.wp
        with wp.ScopedDevice(self.device):
            self.d.qpos.assign(self.qpos0.astype(np.float32))
            self.d.qvel.zero_()
            self.d.ctrl.assign(self.ctrl0.astype(np.float32))
            self.d.mocap_pos.assign(self.mocap_pos0.astype(np.float32))
            self.d.mocap_quat.assign(self.mocap_quat0.astype(np.float32))
            # world-static geoms (the scene's pickup support): their global pose per world
            xpos, xmat = WM.static_geom_poses(mjm, self.model_fields["geom_pos"], self.model_fields["geom_quat"],
                                              self.qpos0, self.mocap_pos0, self.mocap_quat0)
            self.geom_xpos0, self.geom_xmat0 = xpos, xmat
            self.d.geom_xpos.assign(xpos.astype(np.float32))
            self.d.geom_xmat.assign(xmat.astype(np.float32))

    def _alloc(self, ms: MissionStart) -> None:
        wp, n, ns, ix, WK = self.wp, self.nworld, self.nsub, self.ix, self.WK
        dev = self.device
        f64, i32 = wp.float64, wp.int32

        def A(x, dt=f64):
            return wp.array(np.ascontiguousarray(x), dtype=dt, device=dev)

        self.wpts = A(self.routes.waypoints)
        self.cum = A(self.routes.cum_m)
        self.count = A(self.routes.count.astype(np.int32), i32)
        self.length = A(np.nan_to_num(self.routes.length_m, nan=0.0))
        self.offset = A(self.offset_xy)
        self.stand_q = A(np.stack([ms.stand_q[r] for r in ROBOTS]))
        self.leg_phase = A(ix.leg_phase)
        self.leg_act = A(np.stack([ix.leg_act[r] for r in ROBOTS]).astype(np.int32), i32)
        self.arm_act = A(ix.arm_act.astype(np.int32), i32)
        self.jaw_act = int(ix.gripper_act)
        self.mocap_id = A(np.array([ix.mocap["guider"], ix.mocap["fetcher"]], np.int32), i32)
        kid = [ix.obj_body, ix.ee_site, ix.grasp_ref_site, ix.root_body["guider"], ix.root_body["fetcher"],
               *ix.gripper_body]
        assert len(kid) == WK.NKID
        self.kid = A(np.array(kid, np.int32), i32)
        self.pad = wp.zeros((n, 2), dtype=i32, device=dev)
        from mujoco_warp._src.types import ContactType

        self._constraint_bit = int(ContactType.CONSTRAINT)
        sep_g = WM.separation_geoms(self.mjm)
        self.sep_geom = A(np.array(sep_g, np.int32), i32)
        self.sep_half = wp.array(np.ascontiguousarray(self.model_fields["geom_size"][:, sep_g]), dtype=wp.vec3d, device=dev)
        xy0 = np.stack([ms.start_xy[r] for r in ROBOTS], 1) + self.offset_xy
        self.t_route = A(np.full((n, 2), -1, np.int32), i32)
        self.t_s = A(np.zeros((n, 2)))
        self.t_xy = A(xy0)
        self.t_yaw = A(np.stack([ms.start_yaw[r] for r in ROBOTS], 1))
        self.travelled = A(np.zeros((n, 2)))
        self.phase = A(np.zeros((n, 2)))
        self.was_sync = A(np.zeros(n, np.int32), i32)
        self.sync_rel = A(np.zeros((n, 3)))
        self.sync_q = A(np.zeros((n, 4)))
        self.was_active = A(np.ones(n, np.int32), i32)
        self.frozen_qpos = wp.zeros((n, self.mjm.nq), dtype=wp.float32, device=dev)
        self.frozen_qvel = wp.zeros((n, self.mjm.nv), dtype=wp.float32, device=dev)
        self.frozen_qacc = wp.zeros((n, self.mjm.nv), dtype=wp.float32, device=dev)
        self.mocap_seq = A(np.zeros((n, ns, 14)))
        self.progress = A(np.ones((n, ns, 2)))
        self.clock = A(np.zeros(n))                 # each world's mission clock
        self.anchor = A(np.zeros((n, self.nfield)))  # each world's last simulated row (event stepping)
        self.anchor_yaw = A(np.zeros(n))
        self.arm_key = A(self.alignment.keys)
        self.snap_dev = A(np.zeros((n, ns, self.nfield)))
        self.cmd_dev = A(np.zeros((n, WK.NCMD)))
        pinned = dev.startswith("cuda")
        self.cmd_host = wp.zeros((n, WK.NCMD), dtype=f64, device="cpu", pinned=pinned)
        self.snap_host = wp.zeros((n, ns, self.nfield), dtype=f64, device="cpu", pinned=pinned)
        self._cmd_np = self.cmd_host.numpy()        # zero-copy views of the pinned buffers
        self._snap_np = self.snap_host.numpy()
        # d.overflow (per-world bitmask) comes back with every snapshot: a buffer overflow means
        # dropped contacts or constraints, i.e. wrong physics, so it stops the run (tick)
        self.overflow_host = wp.zeros(n, dtype=wp.int32, device="cpu", pinned=pinned)
        self._overflow_np = self.overflow_host.numpy()
        OT = self.mjw.OverflowType
        # solver/line-search iteration limits are budgets, not buffers: counted (solver_cap_hits), not fatal
        self._overflow_soft = int(OT.ITERATIONS) | int(OT.LS_ITERATIONS)
        self._overflow_fatal = int(OT.ALL) & ~self._overflow_soft
        # contacts live in ONE pool of nconmax x nworld shared by all worlds; mujoco_warp flags every
        # world when the pool overflows, so those flags name no culprit world
        self._overflow_pool = int(OT.BROADPHASE) | int(OT.NARROWPHASE)
        self.par = A(np.zeros(WK.NPAR))

    def _params(self) -> np.ndarray:
        WK, cfg, g = self.WK, self.cfg, self.exec_cfg
        if g is None:
            raise ConfigError("backend warp: set_executor_config(gates) must be called before stabilize()/tick()")
        p = np.zeros(WK.NPAR)
        p[WK.P_SPEED0] = 0.0 if getattr(cfg, "fault_guider_blocked", False) else cfg.guider_speed_mps
        p[WK.P_SPEED1] = cfg.fetcher_speed_mps
        p[WK.P_BLEND] = cfg.turn_blend_m
        p[WK.P_YAWRATE] = cfg.yaw_rate_rps
        p[WK.P_TURNTOL] = 0.05                      # RouteTransport default turn_tol_rad
        p[WK.P_DT] = self.dt_s
        p[WK.P_ROOTZ0], p[WK.P_ROOTZ1] = self.root_z["guider"], self.root_z["fetcher"]
        p[WK.P_STRIDE] = cfg.gait_stride_m
        p[WK.P_THIGH_AMP] = cfg.gait_thigh_amp_rad
        p[WK.P_CALF_AMP] = cfg.gait_calf_amp_rad
        p[WK.P_STAGE_S], p[WK.P_APPROACH_S], p[WK.P_LIFT_S] = g["stage_s"], g["approach_s"], g["lift_s"]
        p[WK.P_CLOSE_S] = self.grasp_cfg.close_s
        p[WK.P_JAW_OPEN] = self.jaw_open_rad
        p[WK.P_JAW_CLOSED] = C.GRIPPER_RANGE_RAD[1]
        p[WK.P_FAULT_OPEN] = float(bool(getattr(cfg, "fault_gripper_never_closes", False)))
        p[WK.P_SEP_CUTOFF] = SEPARATION_CUTOFF_M
        p[WK.P_PARK_DZ] = self.park_dz_m
        p[WK.P_OBJ_QADR] = self.ix.obj_qadr
        return p

    def set_executor_config(self, gate_cfg: dict) -> None:
        """Phase durations the controllers interpolate over (owned by the Rust gate config)."""
        self.exec_cfg = gate_cfg
        self.par.assign(self._params())

    def route_end_xy(self) -> np.ndarray:
        return self.routes.end_xy

    # -- graphs -----------------------------------------------------------------------------------
    def _launch_physics(self) -> None:
        for _ in range(self.nsub):
            self.mjw.step(self.m, self.d)

    def _launch_tick(self, physics: bool = True) -> None:
        """One control tick on the device, copies included: the pinned command buffer in, the
        snapshot out to pinned memory. Captured as one graph, so a tick costs the host one
        ``capture_launch`` and one synchronize. ``physics=False`` leaves out the ``mjw.step``
        calls and nothing else (sim/warp_attribution.py times that graph to split a tick's device
        time into physics and the harness's own kernels and copies)."""
        wp, WK, d, n, ns = self.wp, self.WK, self.d, self.nworld, self.nsub
        wp.copy(self.cmd_dev, self.cmd_host)
        wp.launch(WK.control_tick, dim=(n, 2), inputs=[
            self.cmd_dev, self.par, self.wpts, self.cum, self.count, self.length, self.offset, self.stand_q,
            self.leg_phase, self.leg_act, self.arm_act, self.jaw_act, self.arm_key, self.snap_dev, ns,
            self.t_route, self.t_s, self.t_xy, self.t_yaw, self.travelled, self.phase, self.was_sync,
            self.sync_rel, self.sync_q, self.was_active, self.frozen_qpos, d.qpos,
            self.mocap_seq, self.progress, d.ctrl])
        snap_in, contacts_in = self._snapshot_inputs(), self._contact_inputs()
        for k in range(ns):
            wp.launch(WK.substep_begin, dim=n, inputs=[self.cmd_dev, self.mocap_seq, self.mocap_id, k,
                                                       self.frozen_qpos, d.qpos, d.qvel, d.mocap_pos, d.mocap_quat,
                                                       *snap_in, self.was_active, self.frozen_qvel,
                                                       self.frozen_qacc, d.qacc_warmstart, self.snap_dev])
            if physics:
                self.mjw.step(self.m, d)
            wp.launch(WK.pad_contacts, dim=d.naconmax, inputs=contacts_in)
        wp.launch(WK.tick_finish, dim=n, inputs=[self.cmd_dev, *snap_in, self.t_yaw, self.sync_rel, self.sync_q,
                                                 self.ix.obj_qadr, self.ix.obj_dadr, ns, d.qpos, d.qvel,
                                                 self.snap_dev, d.qacc_warmstart, self.frozen_qvel, self.frozen_qacc])
        wp.launch(WK.advance_clock, dim=n, inputs=[self.cmd_dev, self.clock, self.par, ns])
        wp.copy(self.snap_host, self.snap_dev)
        wp.copy(self.overflow_host, d.overflow)

    def _snapshot_inputs(self) -> list:
        """The arrays the snapshot-row kernels read (``_snapshot_row``'s arguments after ``cmd``)."""
        d = self.d
        return [d.xpos, d.xquat, d.site_xpos, self.kid, self.pad, d.geom_xpos, d.geom_xmat, self.sep_geom,
                self.sep_half, self.progress, self.clock, self.par, self.mocap_seq, self.anchor, self.anchor_yaw]

    def _contact_inputs(self) -> list:
        """``pad_contacts``' arguments."""
        d = self.d
        return [d.nacon, d.contact.geom, d.contact.worldid, d.contact.type, self.m.geom_bodyid, self.kid,
                self._constraint_bit, self.pad]

    def _capture(self, fn):
        wp = self.wp
        with wp.ScopedDevice(self.device):
            fn()                                    # eager first run compiles/loads every module
            wp.synchronize_device()
            with wp.ScopedCapture() as cap:
                fn()
        return cap.graph

    def _run(self, which: str) -> None:
        wp = self.wp
        fn = {"phys": self._launch_physics, "tick": self._launch_tick,
              "kin": lambda: self._launch_tick(physics=False)}[which]
        if not self.use_graph:
            with wp.ScopedDevice(self.device):
                fn()
            return
        attr = f"_graph_{which}"
        g = getattr(self, attr)
        if g is None:
            t0 = time.perf_counter()
            g = self._capture(fn)     # the eager run is this call's step; the capture records only
            setattr(self, attr, g)
            self.compile_s = (self.compile_s or 0.0) + time.perf_counter() - t0
            return
        wp.capture_launch(g)

    # -- interface --------------------------------------------------------------------------------
    def stabilize(self) -> None:
        """Settle all worlds with standing controls (as CpuBackend.stabilize). The arm keyframes are
        solved later, per world, when its fetcher stops at pickup (``_align``)."""
        wp = self.wp
        n_ticks = max(1, int(round(self.cfg.stabilization_s / (self.dt_s * self.nsub))))
        if self._graph_tick is None:
            # compile/load the controller and snapshot kernels now, so that a cold kernel cache
            # costs setup time (compile_s) and not the mission's first tick
            t0 = time.perf_counter()
            wp.load_module(self.WK, device=self.device)
            self.compile_s = (self.compile_s or 0.0) + time.perf_counter() - t0
        for _ in range(n_ticks):
            self._run("phys")      # the first call runs eagerly (compiles) and captures; capture does not step
        wp.synchronize_device(self.device)
        self._overflow_np[:] = self.d.overflow.numpy()
        if (self._overflow_np & self._overflow_fatal).any():
            self._raise_overflow()
        self._clear_soft_overflow()                 # iteration-cap counts start with the mission
        self.steps_total += n_ticks * self.nsub * self.nworld
        self.time_w[:] = 0.0
        self.clock.zero_()
        # every world's anchor row (stepping.rigid_rows): the settled state and its contacts
        d, WK = self.d, self.WK
        with wp.ScopedDevice(self.device):
            settle = np.zeros((self.nworld, WK.NCMD))
            settle[:, WK.CMD_ACTIVE] = settle[:, WK.CMD_PHYS] = 1.0
            wp.launch(WK.pad_contacts, dim=d.naconmax, inputs=self._contact_inputs())
            wp.launch(WK.settled_anchor, dim=self.nworld, inputs=[
                *self._snapshot_inputs(), self.t_yaw, wp.array(settle, dtype=wp.float64), self.snap_dev, d.qvel,
                d.qacc_warmstart, self.frozen_qvel, self.frozen_qacc])
            wp.synchronize_device(self.device)

    def _pack_commands(self, commands: dict[str, np.ndarray], adv: np.ndarray | None = None,
                       phys: np.ndarray | None = None) -> None:
        c, WK = self._cmd_np, self.WK
        adv = commands["active"] if adv is None else adv
        phys = adv if phys is None else phys
        c[:, 0:2] = commands["mode"]
        c[:, 2:4] = commands["route"]
        c[:, 4:6] = commands["mode_elapsed_s"]
        c[:, WK.CMD_ACTIVE] = adv
        c[:, WK.CMD_SYNC] = commands["sync_object"]
        c[:, WK.CMD_PHYS] = phys

    def _align(self, fetcher_mode: np.ndarray) -> None:
        """Registered-pose alignment of the worlds whose fetcher has just stopped (STAGE), on the
        host from the device's float64 transport state (the base pose reached), as CpuBackend;
        the new keyframes go up in place (the tick graph reads ``arm_key``)."""
        due = self.alignment.due(fetcher_mode)
        if len(due):
            xy = self.t_xy.numpy()[due, 1]
            yaw = self.t_yaw.numpy()[due, 1]
            pos = np.column_stack([xy, np.full(len(due), self.root_z["fetcher"])])
            self.alignment.solve(due, pos, K.yaw_to_quat(yaw))
            self.arm_key.assign(self.alignment.keys)

    def tick(self, commands: dict[str, np.ndarray], advance: np.ndarray | None = None,
             physics: np.ndarray | None = None) -> np.ndarray:
        """One control tick (module docstring) of the active worlds in ``advance`` (default: all),
        each on its own clock; those in ``physics`` (default: all advanced) are stepped, the others
        get rigid rows from their anchors (``_rigid_row``). A tick that steps no world launches
        the graph without the physics steps. Returns the pinned host snapshot, a zero-copy view
        valid until the next call."""
        active = np.asarray(commands["active"], dtype=bool)
        adv = active if advance is None else active & advance
        phys = adv if physics is None else adv & physics
        self._align(commands["mode"][:, 1])
        self._pack_commands(commands, adv, phys)
        self._run("tick" if phys.any() else "kin")  # H2D commands, controllers, physics, D2H snapshot
        self.time_w[adv] += self.dt_s * self.nsub
        return self._finish_tick(int(np.count_nonzero(phys)))

    @property
    def time_s(self) -> float:
        """The latest mission clock of any world (each world keeps its own)."""
        return float(self.time_w.max())

    def _finish_tick(self, nact: int) -> np.ndarray:
        """Wait for the tick on the device, refuse overflowed physics, advance the counters."""
        self.wp.synchronize_device(self.device)
        if (self._overflow_np & self._overflow_fatal).any():
            self._raise_overflow()
        self.steps_total += nact * self.nsub
        return self._snap_np

    def _clear_soft_overflow(self) -> None:
        """Drop the (sticky) iteration-limit bits of d.overflow, keeping any others."""
        ov = self.d.overflow.numpy() & ~self._overflow_soft
        self.d.overflow.assign(ov.astype(np.int32))
        self._overflow_np[:] = ov

    def _raise_overflow(self) -> None:
        from guidefetch.errors import BackendError

        flags = self._overflow_np & self._overflow_fatal
        allf = int(np.bitwise_or.reduce(flags))
        names = [f.name for f in self.mjw.OverflowType
                 if f.value and (allf & f.value) and f.name not in ("ALL", "NONE")]
        where = f"within the {self.time_s + self.dt_s * self.nsub:.2f} s tick"
        parts = []
        if allf & self._overflow_pool:
            nacon = int(self.d.nacon.numpy()[0])
            parts.append(f"the shared contact pool holds {self.nconmax} x {self.nworld} worlds = "
                         f"{self.nconmax * self.nworld} contacts and {nacon} were detected; raise "
                         "GUIDEFETCH_WARP_NCONMAX (constants.WARP_NCONMAX_PER_WORLD)")
        rest = np.nonzero(flags & ~self._overflow_pool)[0]
        if rest.size:
            parts.append(f"{rest.size} world(s) exceeded njmax={self.njmax} constraint rows or another per-world "
                         f"buffer, first {[self.worlds[i].scene + '/' + self.worlds[i].schedule for i in rest[:3]]}; "
                         "raise GUIDEFETCH_WARP_NJMAX (constants.WARP_NJMAX_PER_WORLD)")
        raise BackendError(f"backend warp: mujoco_warp buffer overflow ({', '.join(names)}) {where}; contacts or "
                           f"constraints were dropped, so the physics is wrong: " + "; ".join(parts))

    _STATE = ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat", "time", "qacc_warmstart", "overflow")

    def physics_step_latency_s(self, repeats: int = 30) -> float:
        """Median wall time of ONE batched physics step (the nsub-step physics graph / nsub), warm.
        The state is saved first and restored after, so the mission is unaffected."""
        wp = self.wp
        saved = {k: getattr(self.d, k).numpy().copy() for k in self._STATE if getattr(self.d, k, None) is not None}
        self._run("phys")
        wp.synchronize_device(self.device)
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            self._run("phys")
            wp.synchronize_device(self.device)
            ts.append(time.perf_counter() - t0)
        for k, v in saved.items():
            getattr(self.d, k).assign(v)
        wp.synchronize_device(self.device)
        return float(np.median(ts)) / self.nsub

    def separation_m(self) -> np.ndarray:
        """``(nworld,)`` separation from the device's current geom poses (what the next snapshot row
        of a world at rest would read; tests and diagnostics). A finished world is parked out of
        contact, so its value is the parked cup's, not its final one."""
        wp = self.wp
        out = wp.zeros(self.nworld, dtype=wp.float64, device=self.device)
        wp.launch(self.WK.separation_now, dim=self.nworld, device=self.device,
                  inputs=[self.d.geom_xpos, self.d.geom_xmat, self.sep_geom, self.sep_half, self.par, out])
        return out.numpy()

    def solver_niter(self) -> np.ndarray:
        return self.d.solver_niter.numpy()

    def solver_cap_hits(self) -> np.ndarray:
        """``(nworld,)`` bool: since the mission clock started, the world's solve stopped at the
        Newton iteration cap at least once (stabilization is not counted)."""
        return (self.d.overflow.numpy() & int(self.mjw.OverflowType.ITERATIONS)) != 0

    def linesearch_cap_hits(self) -> np.ndarray:
        """``(nworld,)`` bool: since the mission clock started, a line search stopped at its limit."""
        return (self.d.overflow.numpy() & int(self.mjw.OverflowType.LS_ITERATIONS)) != 0

    def paths_m(self) -> dict[str, np.ndarray]:
        t = self.travelled.numpy()
        return {"guider": t[:, 0], "fetcher": t[:, 1]}
