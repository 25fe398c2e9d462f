"""Batched physics behind the training environments: mujoco-warp on CUDA, C MuJoCo on CPU.

Both backends expose the same torch views, shaped with a leading ``nworld`` axis (renamed
``num_envs`` only in the VecEnv adapters):

- ``qpos (nworld, nq)``, ``qvel (nworld, nv)``, ``ctrl (nworld, nu)``, ``mocap_pos (nworld, nmocap, 3)``,
  ``mocap_quat (nworld, nmocap, 4)``
- ``geom_xpos (nworld, ngeom, 3)``, ``actuator_force (nworld, nu)`` (valid after :meth:`step`)
- ``geom_friction (nworld, ngeom, 3)``, ``body_mass (nworld, nbody)`` (per-world model parameters,
  for domain randomization; call :meth:`model_changed` after writing them)

The tensors are authoritative: write ``qpos``/``qvel``/``ctrl``/``mocap_*`` in place, then call
:meth:`step` (``nsub`` physics substeps) or :meth:`kinematics`. On CUDA they are zero-copy views
of the mujoco-warp arrays (``wp.to_torch``), so nothing is copied per step, and the substeps run as
one captured CUDA graph. On CPU (CI smoke, debugging) the backend keeps one ``MjData`` (and one
``MjModel`` copy, for per-world parameters) per world and copies through numpy.
"""
from __future__ import annotations

import copy
from typing import Any

import mujoco
import numpy as np
import torch


def make_physics(mjm: mujoco.MjModel, nworld: int, device: str, nsub: int, nconmax: int, njmax: int):
    """The backend for ``device`` (``"cuda"``/``"cuda:N"`` → mujoco-warp, ``"cpu"`` → C MuJoCo)."""
    if str(device).startswith("cuda"):
        return WarpPhysics(mjm, nworld, device, nsub, nconmax, njmax)
    if str(device) == "cpu":
        return CpuPhysics(mjm, nworld, nsub)
    if str(device) == "warp-cpu":
        return WarpPhysics(mjm, nworld, device, nsub, nconmax, njmax)
    raise ValueError(f"device: expected 'cuda' or 'cpu', found {device!r}")


class CpuPhysics:
    """C MuJoCo, one ``MjData`` per world, stepped in a Python loop (small batches only)."""

    backend = "cpu"

    def __init__(self, mjm: mujoco.MjModel, nworld: int, nsub: int):
        self.mjm = mjm
        self.nworld, self.nsub = nworld, nsub
        self.models = [copy.deepcopy(mjm) for _ in range(nworld)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        for m, d in zip(self.models, self.datas):
            mujoco.mj_forward(m, d)
        f32 = torch.float32
        self.qpos = torch.tensor(np.stack([d.qpos for d in self.datas]), dtype=f32)
        self.qvel = torch.tensor(np.stack([d.qvel for d in self.datas]), dtype=f32)
        self.ctrl = torch.zeros((nworld, mjm.nu), dtype=f32)
        self.mocap_pos = torch.tensor(np.stack([d.mocap_pos for d in self.datas]), dtype=f32)
        self.mocap_quat = torch.tensor(np.stack([d.mocap_quat for d in self.datas]), dtype=f32)
        self.geom_xpos = torch.tensor(np.stack([d.geom_xpos for d in self.datas]), dtype=f32)
        self.actuator_force = torch.zeros((nworld, mjm.nu), dtype=f32)
        self.geom_friction = torch.tensor(np.repeat(mjm.geom_friction[None], nworld, 0), dtype=f32)
        self.body_mass = torch.tensor(np.repeat(mjm.body_mass[None], nworld, 0), dtype=f32)

    def model_changed(self):
        fr, bm = self.geom_friction.numpy().astype(np.float64), self.body_mass.numpy().astype(np.float64)
        for w, m in enumerate(self.models):
            m.geom_friction[:] = fr[w]
            m.body_mass[:] = bm[w]

    def _push(self):
        qp, qv, u, mp, mq = (t.numpy().astype(np.float64)
                             for t in (self.qpos, self.qvel, self.ctrl, self.mocap_pos, self.mocap_quat))
        for w, d in enumerate(self.datas):
            d.qpos[:], d.qvel[:], d.ctrl[:] = qp[w], qv[w], u[w]
            if d.mocap_pos.size:
                d.mocap_pos[:], d.mocap_quat[:] = mp[w], mq[w]

    def _pull(self):
        self.qpos.copy_(torch.from_numpy(np.stack([d.qpos for d in self.datas])))
        self.qvel.copy_(torch.from_numpy(np.stack([d.qvel for d in self.datas])))
        self.geom_xpos.copy_(torch.from_numpy(np.stack([d.geom_xpos for d in self.datas])))
        self.actuator_force.copy_(torch.from_numpy(np.stack([d.actuator_force for d in self.datas])))

    def step(self):
        self._push()
        for m, d in zip(self.models, self.datas):
            for _ in range(self.nsub):
                mujoco.mj_step(m, d)
        self._pull()

    def kinematics(self):
        self._push()
        for m, d in zip(self.models, self.datas):
            mujoco.mj_kinematics(m, d)
        self._pull()

    def rays(self, pnt: torch.Tensor, vec: torch.Tensor, cutoff_m: float) -> torch.Tensor:
        """Distances ``(nworld, nray)`` along ``vec (nworld, nray, 3)`` from ``pnt (nworld, 3)``;
        ``cutoff_m`` where nothing is hit (``mj_multiRay`` over static and mocap geoms)."""
        nray = vec.shape[1]
        out = np.empty((self.nworld, nray))
        geomid = np.empty(nray, dtype=np.int32)
        dist = np.empty(nray)
        p, v = pnt.numpy().astype(np.float64), vec.numpy().astype(np.float64)
        for w, (m, d) in enumerate(zip(self.models, self.datas)):
            mujoco.mj_multiRay(m, d, p[w], v[w].reshape(-1), None, True, -1, geomid, dist, None, nray, cutoff_m)
            out[w] = np.where(dist < 0, cutoff_m, np.minimum(dist, cutoff_m))
        return torch.from_numpy(out).float()


class WarpPhysics:
    """mujoco-warp on one CUDA device; torch shares the arrays and the stream (no copies)."""

    backend = "warp"

    def __init__(self, mjm: mujoco.MjModel, nworld: int, device: str, nsub: int, nconmax: int, njmax: int):
        import mujoco_warp as mjw
        import warp as wp

        self.wp, self.mjw = wp, mjw
        self.mjm = mjm
        self.nworld, self.nsub = nworld, nsub
        wp.init()
        # "warp-cpu" runs the same mujoco-warp code on warp's CPU device (tests of this path only)
        self.on_cpu = device == "warp-cpu"
        if self.on_cpu:
            self.device, self.stream, wdev = torch.device("cpu"), None, "cpu"
        else:
            self.device = torch.device(device)
            torch.cuda.set_device(self.device)
            # One non-default stream shared by torch and warp: CUDA graphs cannot be captured on the
            # legacy default stream, and a shared stream orders torch writes before warp steps.
            self.torch_stream = torch.cuda.Stream(self.device)
            torch.cuda.set_stream(self.torch_stream)
            self.stream = wp.stream_from_torch(self.torch_stream)
            wdev = f"cuda:{self.device.index or 0}"
        self.wdev = wdev
        with wp.ScopedDevice(wdev), self._scoped_stream():
            self.m = mjw.put_model(mjm, batch_sizes={"geom_friction": nworld, "body_mass": nworld})
            self.d = mjw.make_data(mjm, nworld=nworld, nconmax=nconmax, njmax=njmax)
            mjw.forward(self.m, self.d)
            t = wp.to_torch
            self.qpos, self.qvel, self.ctrl = t(self.d.qpos), t(self.d.qvel), t(self.d.ctrl)
            self.mocap_pos, self.mocap_quat = t(self.d.mocap_pos), t(self.d.mocap_quat)
            self.geom_xpos = t(self.d.geom_xpos)
            self.actuator_force = t(self.d.actuator_force)
            self.geom_friction = t(self.m.geom_friction)
            self.body_mass = t(self.m.body_mass)
            self._step_fn = self._eager(lambda: [mjw.step(self.m, self.d) for _ in range(nsub)])
            self._kin_fn = self._eager(lambda: mjw.kinematics(self.m, self.d))
            self.graphs = False
            if not self.on_cpu:
                try:
                    self._step_fn = self._graph(self._capture(self._step_fn))
                    self._kin_fn = self._graph(self._capture(self._kin_fn))
                    self.graphs = True
                except Exception as e:  # noqa: BLE001  (eager launches are slower but equivalent)
                    print(f"warning: CUDA graph capture failed ({type(e).__name__}: {e}); stepping eagerly",
                          flush=True)
        # rays() buffers: pnt, vec, dist, gid, nrm, excl (warp arrays), then torch views of pnt, vec, dist
        self._ray_bufs: tuple[Any, ...] | None = None

    def _scoped_stream(self):
        import contextlib

        return contextlib.nullcontext() if self.stream is None else self.wp.ScopedStream(self.stream)

    def _eager(self, fn):
        def run():
            with self.wp.ScopedDevice(self.wdev), self._scoped_stream():
                fn()
        return run

    def _graph(self, graph):
        return lambda: self.wp.capture_launch(graph, stream=self.stream)

    def _capture(self, fn):
        wp = self.wp
        fn()  # warm-up: compiles and loads every kernel before capture
        wp.synchronize_stream(self.stream)
        with wp.ScopedCapture(stream=self.stream) as cap:
            fn()
        return cap.graph

    def model_changed(self):
        pass  # zero-copy views: the model arrays are already updated

    def step(self):
        self._step_fn()

    def kinematics(self):
        self._kin_fn()

    def rays(self, pnt: torch.Tensor, vec: torch.Tensor, cutoff_m: float) -> torch.Tensor:
        """Distances ``(nworld, nray)``: ``mujoco_warp.rays`` over all geoms, ``cutoff_m`` on a miss."""
        wp, mjw = self.wp, self.mjw
        nray = vec.shape[1]
        if self._ray_bufs is None or self._ray_bufs[0].shape[1] != nray:
            with wp.ScopedDevice(self.wdev), self._scoped_stream():
                pnt_wp = wp.zeros((self.nworld, nray), dtype=wp.vec3)
                vec_wp = wp.zeros((self.nworld, nray), dtype=wp.vec3)
                dist = wp.zeros((self.nworld, nray), dtype=float)
                gid = wp.zeros((self.nworld, nray), dtype=int)
                nrm = wp.zeros((self.nworld, nray), dtype=wp.vec3)
                excl = wp.full(nray, -1, dtype=int)
            self._ray_bufs = (pnt_wp, vec_wp, dist, gid, nrm, excl,
                              wp.to_torch(pnt_wp), wp.to_torch(vec_wp), wp.to_torch(dist))
        pnt_wp, vec_wp, dist, gid, nrm, excl, pnt_t, vec_t, dist_t = self._ray_bufs
        pnt_t.copy_(pnt[:, None, :].expand(-1, nray, -1))
        vec_t.copy_(vec)
        with wp.ScopedDevice(self.wdev), self._scoped_stream():
            mjw.rays(self.m, self.d, pnt_wp, vec_wp, mjw._src.types.vec6(-1, -1, -1, -1, -1, -1), True, excl,
                     dist, gid, nrm)
        return torch.where(dist_t < 0, torch.full_like(dist_t, cutoff_m), dist_t.clamp(max=cutoff_m))
