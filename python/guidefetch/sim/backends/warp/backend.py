"""GPU backend: every world of the batch in ONE mujoco_warp model/data pair, controllers as warp
kernels, ``nsub`` physics substeps per control tick replayed as one CUDA graph.

The kernels, one job per module (as on the CPU side): :mod:`~guidefetch.sim.backends.warp.abi` (the
structs and codes they share with this module), :mod:`~guidefetch.sim.backends.warp.control` (the
controllers), :mod:`~guidefetch.sim.backends.warp.geometry` (box-box distance),
:mod:`~guidefetch.sim.backends.warp.snapshot` (snapshot rows, sensors) and
:mod:`~guidefetch.sim.backends.warp.tick` (the launches around the physics steps). The tick launches
the kernels of :func:`kernel_modules`; abi and geometry hold none (warp builds them into those).

The device model -- one stripped mission model shared by every scene of the batch, with the
scene geometry and the per-world perturbations in batched model fields -- is prepared on the host
by :mod:`guidefetch.sim.backends.warp.batch_model`; this module puts it on the device and runs it. The mission
start (routes, start poses and offsets, parked guiders, standing pose, grasp alignment) is
:func:`guidefetch.sim.control.start.mission_start`, the same as the CPU backend's.

One control tick (``tick``)::

    host: pack executor commands -> pinned (nworld,) abi.Command; launch the tick graph; synchronize
    graph: H2D commands, control_tick (transport, gait, arm, sync capture)
           nsub x [substep_begin (snapshot row k-1 | mocap of k, frozen hold), mjw.step, pad_contacts]
           tick_finish (last snapshot row, object sync, frozen rows, anchors), advance_clock,
           D2H snapshot (nworld, nsub, NFIELD) float64 -> pinned numpy view -> executor

The kernels take the controllers' constants as a :class:`~guidefetch.sim.backends.warp.abi.ControlParams`
and the model's indices as a :class:`~guidefetch.sim.backends.warp.abi.ModelIds` (both by value, held by
the captured graphs), the commands as the ``Command`` array the one H2D copy fills. The device
model carries no sensors (``batch_model.strip_visual``): the snapshot rows read what the CPU
backend's sensors read from the step's kinematics and contacts, and compute the separation.

Event stepping (``sim/backends/stepping.py``) marks per tick which worlds advance (``Command.active``) and
which of those the physics steps (``Command.phys``); the others get rigid rows from their anchors
(``_rigid_row``), and a tick that steps no world launches the graph captured without the physics
steps. Worlds the physics does not step are held as finished worlds are (below) and resume from
the positions, velocities and warm start they were frozen with; each world keeps its own clock.

Finished worlds (``active`` False) are held at their final state by ``substep_begin``, parked
out of contact (robots ``settings.park_dz_m`` up, the cup twice that) so they cost the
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
from types import ModuleType
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from guidefetch.errors import BackendUnavailable, ConfigError
from guidefetch.sim.backends.warp import batch_model
from guidefetch.sim.backends.warp.settings import WarpSettings
from guidefetch.sim.control import controllers
from guidefetch.sim.control.start import MissionStart, mission_start
from guidefetch.sim.model import constants
from guidefetch.sim.model.index import ModelIndex
from guidefetch.sim.model.mjcf import SEPARATION_CUTOFF_M
from guidefetch.sim.model.world import WorldSpec
from guidefetch.vocab import NFIELD, ROBOTS, SNAPSHOT_FIELDS

if TYPE_CHECKING:      # warp is imported in the constructor (module docstring)
    from guidefetch.sim.backends.warp.abi import ControlParams, ModelIds


def kernel_modules() -> tuple[ModuleType, ...]:
    """The modules whose kernels a tick (and stabilization) launches: control, snapshot, tick. warp
    builds, caches and loads per module; :meth:`WarpBackend.stabilize` loads each before the first
    tick, and ``tools/stage_kernel_cache.py`` checks it built each. abi and geometry hold no
    kernels (warp builds their structs and functions into these). Imports warp."""
    from guidefetch.sim.backends.warp import control, snapshot, tick

    return (control, snapshot, tick)


def _import_warp(device: str | None):
    try:
        import mujoco_warp as mjw
        import warp as wp
    except ModuleNotFoundError as e:
        if e.name not in ("warp", "mujoco_warp"):   # installed, but broken: not "unavailable"
            raise
        raise BackendUnavailable(f"backend warp: needs warp-lang and mujoco-warp installed; found: {e}") from None
    setattr(wp.config, "quiet", True)  # noqa: B010  (not in warp's config stubs)
    wp.init()
    dev = device or os.environ.get("GUIDEFETCH_WARP_DEVICE") or "cuda:0"
    if dev.startswith("cuda") and wp.get_cuda_device_count() == 0:
        raise BackendUnavailable("backend warp: expected a CUDA device; found none "
                                 "(use --backend cpu, or GUIDEFETCH_WARP_DEVICE=cpu for a slow smoke test)")
    return wp, mjw, dev


class WarpBackend:
    """mujoco_warp backend (see module docstring). Same interface as :class:`CpuBackend`."""

    name = "warp"

    def __init__(self, worlds: list[WorldSpec], controller: controllers.ControllerConfig | None = None,
                 gait: str | None = None, device: str | None = None, use_graph: bool | None = None,
                 settings: WarpSettings | None = None, **overrides):
        """``settings``: the solver, collider and buffer settings (:class:`WarpSettings`, its
        defaults where omitted); ``overrides`` (``iterations=``, ``njmax=``, ...) replace single
        fields of it. Run records carry ``self.settings`` (``config.solver``)."""
        gait = gait or (controller.gait if controller else "scripted")
        if gait != "scripted":
            raise ConfigError(f"backend warp: gait {gait!r} is not implemented as a kernel; expected 'scripted' "
                              "(use --backend cpu for policy gaits)")
        if not worlds:
            raise ConfigError("backend warp: expected at least one world; found none")
        wp, mjw, dev = _import_warp(device)
        self.wp, self.mjw, self.device = wp, mjw, dev
        t0 = time.perf_counter()
        self.cfg = controller or controllers.ControllerConfig()
        self.worlds = list(worlds)
        self.nworld = n = len(worlds)
        self.nsub = int(self.cfg.control_substeps)
        self.dt_s = constants.TIMESTEP_S
        self.settings = st = (settings or WarpSettings()).replace(**overrides)
        self.jacobian = st.jacobian
        self.mjm, scene_models = batch_model.shared_mission_model({w.scene for w in worlds}, self.jacobian)
        mjm = self.mjm
        if abs(mjm.opt.timestep - self.dt_s) > 1e-12:
            raise ConfigError(f"backend warp: model timestep {mjm.opt.timestep} != TIMESTEP_S {self.dt_s}")
        self.ix = ModelIndex(mjm)
        self.fields = {f: i for i, f in enumerate(SNAPSHOT_FIELDS)}
        self.nfield = NFIELD

        # --- routes, starts, grasp alignment (model.mission_start: as the CPU backend) -------------
        ms = mission_start(self.worlds)
        self.geoms, self.routes, self.parked, self.root_z = ms.geoms, ms.routes, ms.parked, ms.root_z
        self.offset_xy = np.stack([ms.offset_xy[r] for r in ROBOTS], 1)             # (n, 2 robots, 2)
        self.grasp_cfg, self.alignment, self.jaw_open_rad = ms.grasp_cfg, ms.alignment, ms.jaw_open_rad
        self.exec_cfg: dict | None = None

        # --- model with batched per-world fields (batch_model) ------------------------------------
        scale = float(getattr(self.cfg, "fault_object_mass_scale", 1.0))
        per_world = [batch_model.world_model_fields(mjm, scene_models[w.scene], w, scale) for w in worlds]
        self.model_fields = {f: np.stack([p[f] for p in per_world]) for f in batch_model.BATCHED_FIELDS}
        with wp.ScopedDevice(dev):
            self.m = mjw.put_model(mjm, batch_sizes={f: n for f in batch_model.BATCHED_FIELDS})
            for f in batch_model.BATCHED_FIELDS:
                getattr(self.m, f).assign(self.model_fields[f].astype(np.float32))
            self.solver_iterations, self.box_box, self.park_dz_m = st.iterations, st.box_box, float(st.park_dz_m)
            batch_model.set_device_options(self.m, mjw, st)
            self.nconmax, self.njmax = st.nconmax, st.njmax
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
    def _initial_state(self) -> None:
        """Per-world initial state by the CPU path (world.reset_mission_data) on the shared model."""
        from guidefetch.sim.model.world import reset_mission_data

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
            xpos, xmat = batch_model.static_geom_poses(mjm, self.model_fields["geom_pos"],
                                                       self.model_fields["geom_quat"],
                                              self.qpos0, self.mocap_pos0, self.mocap_quat0)
            self.geom_xpos0, self.geom_xmat0 = xpos, xmat
            self.d.geom_xpos.assign(xpos.astype(np.float32))
            self.d.geom_xmat.assign(xmat.astype(np.float32))

    def _model_ids(self, sep_geom: list[int]) -> ModelIds:
        """The kernels' :class:`~guidefetch.sim.backends.warp.abi.ModelIds`, from :class:`ModelIndex`."""
        from guidefetch.sim.backends.warp import abi

        wp, ix = self.wp, self.ix
        ids = abi.ModelIds()
        i32 = wp.int32
        ids.obj_body, ids.obj_qadr, ids.obj_dadr = i32(ix.obj_body), i32(ix.obj_qadr), i32(ix.obj_dadr)
        ids.ee_site, ids.grasp_ref_site = i32(ix.ee_site), i32(ix.grasp_ref_site)
        ids.root_body = wp.vec2i(*(ix.root_body[r] for r in ROBOTS))
        ids.root_mocap = wp.vec2i(*(ix.mocap[r] for r in ROBOTS))
        ids.pad_body = wp.vec2i(*ix.gripper_body)
        ids.jaw_act = i32(ix.gripper_act)
        ids.sep_geom = wp.vec2i(*sep_geom)
        return ids

    def _alloc(self, ms: MissionStart) -> None:
        from guidefetch.sim.backends.warp import abi

        wp, n, ns, ix = self.wp, self.nworld, self.nsub, self.ix
        dev = self.device
        f64, i32 = wp.float64, wp.int32

        def A(x, dt=f64):
            return wp.array(np.ascontiguousarray(x), dtype=dt, device=dev)

        # setup-time constants (the kernels' "Model" arguments)
        self.wpts = A(self.routes.waypoints)
        self.cum = A(self.routes.cum_m)
        self.count = A(self.routes.count.astype(np.int32), i32)
        self.length = A(np.nan_to_num(self.routes.length_m, nan=0.0))
        self.offset = A(self.offset_xy)
        self.stand_q = A(np.stack([ms.stand_q[r] for r in ROBOTS]))
        self.leg_phase = A(ix.leg_phase)
        self.leg_act = A(np.stack([ix.leg_act[r] for r in ROBOTS]).astype(np.int32), i32)
        self.arm_act = A(ix.arm_act.astype(np.int32), i32)
        sep_g = batch_model.separation_geoms(self.mjm)
        self.ids = self._model_ids(sep_g)
        self.sep_half = wp.array(np.ascontiguousarray(self.model_fields["geom_size"][:, sep_g]), dtype=wp.vec3d,
                                 device=dev)
        self.par = abi.ControlParams()                   # filled by set_executor_config
        from mujoco_warp._src.types import ContactType  # not exported by mujoco_warp

        self._constraint_bit = int(ContactType.CONSTRAINT)
        # controller, sync and snapshot state
        self.pad = wp.zeros((n, 2), dtype=i32, device=dev)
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
        # the tick's commands: one H2D copy of (nworld,) Command from pinned host memory
        self.cmd_dev = wp.zeros(n, dtype=abi.Command, device=dev)
        pinned = dev.startswith("cuda")
        self.cmd_host = wp.zeros(n, dtype=abi.Command, device="cpu", pinned=pinned)
        self.snap_host = wp.zeros((n, ns, self.nfield), dtype=f64, device="cpu", pinned=pinned)
        self._cmd_np = self.cmd_host.numpy()        # zero-copy views of the pinned buffers (a structured array)
        self.snapshot_np = self.snap_host.numpy()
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

    def control_params(self) -> ControlParams:
        """The kernels' :class:`~guidefetch.sim.backends.warp.abi.ControlParams` for the executor config
        set by :meth:`set_executor_config`."""
        wp, cfg, g = self.wp, self.cfg, self.exec_cfg
        if g is None:
            raise ConfigError("backend warp: set_executor_config(gates) must be called before stabilize()/tick()")
        from guidefetch.sim.backends.warp import abi

        p = abi.ControlParams()
        f64 = wp.float64
        p.dt = f64(self.dt_s)
        p.speed = wp.vec2d(0.0 if getattr(cfg, "fault_guider_blocked", False) else cfg.guider_speed_mps,
                           cfg.fetcher_speed_mps)
        p.root_z = wp.vec2d(*(self.root_z[r] for r in ROBOTS))
        p.turn_blend = f64(cfg.turn_blend_m)
        p.yaw_rate = f64(cfg.yaw_rate_rps)
        p.turn_tol = f64(0.05)                      # RouteTransport default turn_tol_rad
        p.stride = f64(cfg.gait_stride_m)
        p.thigh_amp = f64(cfg.gait_thigh_amp_rad)
        p.calf_amp = f64(cfg.gait_calf_amp_rad)
        p.stage_s, p.approach_s, p.lift_s = f64(g["stage_s"]), f64(g["approach_s"]), f64(g["lift_s"])
        p.close_s = f64(self.grasp_cfg.close_s)
        p.jaw_open = f64(self.jaw_open_rad)
        p.jaw_closed = f64(constants.GRIPPER_RANGE_RAD[1])
        p.fault_open = wp.bool(bool(getattr(cfg, "fault_gripper_never_closes", False)))
        p.sep_cutoff = f64(SEPARATION_CUTOFF_M)
        p.park_dz = f64(self.park_dz_m)
        return p

    def set_executor_config(self, gate_cfg: dict) -> None:
        """Phase durations the controllers interpolate over (owned by the Rust gate config). The
        tick graphs hold the parameters by value: any captured before are captured again."""
        self.exec_cfg = gate_cfg
        self.par = self.control_params()
        self._graph_tick = self._graph_kin = None

    def route_end_xy(self) -> np.ndarray:
        return self.routes.end_xy

    # -- graphs -----------------------------------------------------------------------------------
    def launch_physics(self) -> None:
        for _ in range(self.nsub):
            self.mjw.step(self.m, self.d)

    def launch_tick(self, physics: bool = True) -> None:
        """One control tick on the device, copies included: the pinned command buffer in, the
        snapshot out to pinned memory. Captured as one graph, so a tick costs the host one
        ``capture_launch`` and one synchronize. ``physics=False`` leaves out the ``mjw.step``
        calls and nothing else (sim/backends/warp/attribution.py times that graph to split a tick's device
        time into physics and the harness's own kernels and copies)."""
        from guidefetch.sim.backends.warp import control, snapshot, tick

        wp, d, n, ns = self.wp, self.d, self.nworld, self.nsub
        wp.copy(self.cmd_dev, self.cmd_host)
        wp.launch(control.control_tick, dim=(n, 2), inputs=[
            # Model:
            self.par, self.ids, ns, self.wpts, self.cum, self.count, self.length, self.offset, self.stand_q,
            self.leg_phase, self.leg_act, self.arm_act,
            # Data in:
            d.qpos,
            # In:
            self.cmd_dev, self.arm_key, self.snap_dev,
            # Data out:
            d.ctrl,
            # Out:
            self.t_route, self.t_s, self.t_xy, self.t_yaw, self.travelled, self.phase, self.was_sync,
            self.sync_rel, self.sync_q, self.was_active, self.frozen_qpos, self.mocap_seq, self.progress])
        model, kin = self._snapshot_model(), self._snapshot_kinematics()
        contacts = self._contact_inputs()
        for k in range(ns):
            wp.launch(tick.substep_begin, dim=n, inputs=[
                *model,                                                     # Model
                *kin,                                                       # Data in
                k, self.cmd_dev, self.mocap_seq, self.progress, self.clock, self.anchor, self.anchor_yaw,
                self.frozen_qpos, self.frozen_qvel, self.frozen_qacc,       # In
                d.qpos, d.qvel, d.qacc_warmstart, d.mocap_pos, d.mocap_quat,  # Data out
                self.pad, self.was_active, self.snap_dev])                  # Out
            if physics:
                self.mjw.step(self.m, d)
            wp.launch(snapshot.pad_contacts, dim=d.naconmax, inputs=contacts)
        wp.launch(tick.tick_finish, dim=n, inputs=[
            self.par, self.ids, ns, self.sep_half,                          # Model
            *kin, d.qacc_warmstart,                                         # Data in
            self.cmd_dev, self.mocap_seq, self.progress, self.clock, self.t_yaw, self.sync_rel, self.sync_q,  # In
            d.qpos, d.qvel,                                                 # Data out
            self.pad, self.snap_dev, self.anchor, self.anchor_yaw, self.frozen_qvel, self.frozen_qacc])  # Out
        wp.launch(tick.advance_clock, dim=n, inputs=[self.par, ns, self.cmd_dev, self.clock])
        wp.copy(self.snap_host, self.snap_dev)
        wp.copy(self.overflow_host, d.overflow)

    def _snapshot_model(self) -> list:
        """The snapshot-row kernels' ``# Model:`` arguments (``snapshot_row``'s)."""
        return [self.par, self.ids, self.sep_half]

    def _snapshot_kinematics(self) -> list:
        """The snapshot-row kernels' ``# Data in:`` arguments: the step's kinematics."""
        d = self.d
        return [d.xpos, d.xquat, d.site_xpos, d.geom_xpos, d.geom_xmat]

    def _contact_inputs(self) -> list:
        """``pad_contacts``' arguments."""
        d = self.d
        return [self.ids, self.m.geom_bodyid, self._constraint_bit,
                d.nacon, d.contact.geom, d.contact.worldid, d.contact.type,
                self.pad]

    def capture_graph(self, fn):
        wp = self.wp
        with wp.ScopedDevice(self.device):
            fn()                                    # eager first run compiles/loads every module
            wp.synchronize_device()
            with wp.ScopedCapture() as cap:
                fn()
        return cap.graph

    def run_graph(self, which: str) -> None:
        wp = self.wp
        fn = {"phys": self.launch_physics, "tick": self.launch_tick,
              "kin": lambda: self.launch_tick(physics=False)}[which]
        if not self.use_graph:
            with wp.ScopedDevice(self.device):
                fn()
            return
        attr = f"_graph_{which}"
        g = getattr(self, attr)
        if g is None:
            t0 = time.perf_counter()
            g = self.capture_graph(fn)     # the eager run is this call's step; the capture records only
            setattr(self, attr, g)
            self.compile_s = (self.compile_s or 0.0) + time.perf_counter() - t0
            return
        wp.capture_launch(g)

    # -- interface --------------------------------------------------------------------------------
    def stabilize(self) -> None:
        """Settle all worlds with standing controls (as CpuBackend.stabilize). The arm keyframes are
        solved later, per world, when its fetcher stops at pickup (``align``)."""
        from guidefetch.sim.backends.warp import abi, snapshot, tick

        wp = self.wp
        n_ticks = max(1, int(round(self.cfg.stabilization_s / (self.dt_s * self.nsub))))
        if self._graph_tick is None:
            # compile/load every kernel module of the tick now, so that a cold kernel cache
            # costs setup time (compile_s) and not the mission's first tick
            t0 = time.perf_counter()
            for module in kernel_modules():
                wp.load_module(module, device=self.device)
            self.compile_s = (self.compile_s or 0.0) + time.perf_counter() - t0
        for _ in range(n_ticks):
            self.run_graph("phys")      # the first call runs eagerly (compiles) and captures; capture does not step
        wp.synchronize_device(self.device)
        self._overflow_np[:] = self.d.overflow.numpy()
        if (self._overflow_np & self._overflow_fatal).any():
            self._raise_overflow()
        self._clear_soft_overflow()                 # iteration-cap counts start with the mission
        self.steps_total += n_ticks * self.nsub * self.nworld
        self.time_w[:] = 0.0
        self.clock.zero_()
        # every world's anchor row (stepping.rigid_rows): the settled state and its contacts
        d = self.d
        with wp.ScopedDevice(self.device):
            settle = wp.zeros(self.nworld, dtype=abi.Command, device="cpu")
            rows = settle.numpy()
            rows["active"] = rows["phys"] = True
            settle_dev = wp.clone(settle, device=self.device)
            wp.launch(snapshot.pad_contacts, dim=d.naconmax, inputs=self._contact_inputs())
            wp.launch(tick.settled_anchor, dim=self.nworld, inputs=[
                *self._snapshot_model(),                                    # Model
                *self._snapshot_kinematics(), d.qvel, d.qacc_warmstart,     # Data in
                settle_dev, self.mocap_seq, self.progress, self.clock, self.t_yaw,  # In
                self.pad, self.snap_dev, self.anchor, self.anchor_yaw, self.frozen_qvel, self.frozen_qacc])  # Out
            wp.synchronize_device(self.device)

    def pack_commands(self, commands: dict[str, np.ndarray], adv: np.ndarray | None = None,
                       phys: np.ndarray | None = None) -> None:
        """The executor's commands into the pinned ``Command`` rows the tick copies up."""
        c = self._cmd_np
        adv = commands["active"] if adv is None else adv
        phys = adv if phys is None else phys
        c["mode"] = commands["mode"]
        c["route"] = commands["route"]
        c["elapsed"] = commands["mode_elapsed_s"]
        c["active"] = adv
        c["phys"] = phys
        c["sync"] = commands["sync_object"]

    def robot_yaw(self, world: int) -> tuple[float, float]:
        """The guider's and the fetcher's headings (rad) of ``world`` now (the device's transport)."""
        yaw = self.t_yaw.numpy()[int(world)]
        return float(yaw[0]), float(yaw[1])

    def restage(self, world: int) -> None:
        """As ``CpuBackend.restage``: the arm target of the last tick (the control law
        ``controllers.arm_targets`` of its mode and time, as the tick kernel computed it) becomes
        the stow keyframe the repair's STAGE blends from; sent up in place."""
        w = int(world)
        c = self._cmd_np
        mode = np.array([int(c["mode"][w, 1])])
        elapsed = np.array([float(c["elapsed"][w, 1])])
        current, _ = controllers.arm_targets(mode, elapsed, self.alignment.keys[[w]], self.exec_cfg or {},
                                             self.grasp_cfg.close_s, self.jaw_open_rad, constants.GRIPPER_RANGE_RAD[1])
        self.alignment.keys[w, controllers.K_STOW] = current[0]
        self.arm_key.assign(self.alignment.keys)

    def realign(self, world: int, object_xyz, object_yaw: float) -> None:
        """As ``CpuBackend.realign``: the approach, grasp and lift keyframes solved on the host from
        the base pose reached to the handle of an upright cup at the observed pose (stow and stage
        kept), sent up in place."""
        w = int(world)
        xy, yaw = self.t_xy.numpy()[w, 1], float(self.t_yaw.numpy()[w, 1])
        self.alignment.realign(w, [xy[0], xy[1], self.root_z["fetcher"]], controllers.yaw_to_quat(np.array(yaw)),
                               object_xyz, object_yaw)
        self.arm_key.assign(self.alignment.keys)

    def align(self, fetcher_mode: np.ndarray) -> None:
        """Registered-pose alignment of the worlds whose fetcher has just stopped (STAGE), on the
        host from the device's float64 transport state (the base pose reached), as CpuBackend;
        the new keyframes go up in place (the tick graph reads ``arm_key``)."""
        due = self.alignment.due(fetcher_mode)
        if len(due):
            xy = self.t_xy.numpy()[due, 1]
            yaw = self.t_yaw.numpy()[due, 1]
            pos = np.column_stack([xy, np.full(len(due), self.root_z["fetcher"])])
            self.alignment.solve(due, pos, controllers.yaw_to_quat(yaw))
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
        self.align(commands["mode"][:, 1])
        self.pack_commands(commands, adv, phys)
        self.run_graph("tick" if phys.any() else "kin")  # H2D commands, controllers, physics, D2H snapshot
        self.time_w[adv] += self.dt_s * self.nsub
        return self.finish_tick(int(np.count_nonzero(phys)))

    @property
    def time_s(self) -> float:
        """The latest mission clock of any world (each world keeps its own)."""
        return float(self.time_w.max())

    def finish_tick(self, nact: int) -> np.ndarray:
        """Wait for the tick on the device, refuse overflowed physics, advance the counters."""
        self.wp.synchronize_device(self.device)
        if (self._overflow_np & self._overflow_fatal).any():
            self._raise_overflow()
        self.steps_total += nact * self.nsub
        return self.snapshot_np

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
                         "the warp setting nconmax (WarpSettings)")
        rest = np.nonzero(flags & ~self._overflow_pool)[0]
        if rest.size:
            parts.append(f"{rest.size} world(s) exceeded njmax={self.njmax} constraint rows or another per-world "
                         f"buffer, first {[self.worlds[i].scene + '/' + self.worlds[i].schedule for i in rest[:3]]}; "
                         "raise the warp setting njmax (WarpSettings)")
        raise BackendError(f"backend warp: mujoco_warp buffer overflow ({', '.join(names)}) {where}; contacts or "
                           f"constraints were dropped, so the physics is wrong: " + "; ".join(parts))

    _STATE = ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat", "time", "qacc_warmstart", "overflow")

    def physics_step_latency_s(self, repeats: int = 30) -> float:
        """Median wall time of ONE batched physics step (the nsub-step physics graph / nsub), warm.
        The state is saved first and restored after, so the mission is unaffected."""
        wp = self.wp
        saved = {k: getattr(self.d, k).numpy().copy() for k in self._STATE if getattr(self.d, k, None) is not None}
        self.run_graph("phys")
        wp.synchronize_device(self.device)
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            self.run_graph("phys")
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
        from guidefetch.sim.backends.warp import snapshot

        wp = self.wp
        out = wp.zeros(self.nworld, dtype=wp.float64, device=self.device)
        wp.launch(snapshot.separation_now, dim=self.nworld, device=self.device,
                  inputs=[*self._snapshot_model(), self.d.geom_xpos, self.d.geom_xmat, out])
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
