"""One shard on one worker: ``run_batch`` per variant into a worker-private staging folder.

The staging folder ``STAGING/<shard-id>/<variant-id>/`` is an ordinary run directory (crash-safe
``records.jsonl``), always run with ``resume=True``: a retried shard on the same host skips the
episodes its dead predecessor already finished. An exclusive ``flock`` on
``STAGING/<shard-id>/lock`` keeps two live attempts of one shard out of each other's files (the
kernel drops the lock when a worker dies); a second live attempt uses a fresh private folder.
``STAGING/<shard-id>/worker.json`` names the process running the shard (pid, host, Ray worker id),
so an operator (or a test) can see which process to inspect or kill.

The records of the shard are returned to the driver, which alone writes the merged record set.
"""
from __future__ import annotations

import os
import socket
import time
import uuid
from pathlib import Path

from guidefetch.errors import RecordError
from guidefetch.runner.store import RecordStore, record_key, try_lock_exclusive, write_json_atomic
from guidefetch.sweep.shard import Shard


def _ray_ids() -> dict:
    try:
        import ray
    except ModuleNotFoundError as e:   # a shard runs without Ray too (no ids then)
        if e.name != "ray":
            raise
        return {}
    if ray.is_initialized():
        ctx = ray.get_runtime_context()
        return {"worker_id": ctx.get_worker_id(), "node_id": ctx.get_node_id(), "task_id": ctx.get_task_id()}
    return {}


def batch_kw(backend: str, gait: str, threads: int | None) -> dict:
    """``run_batch`` keywords of a sweep batch: the gait goes into the controller config (so the
    records say which gait ran), the thread count to the CPU backend."""
    from guidefetch.sim.control.controllers import ControllerConfig

    return {"controller": ControllerConfig(gait=gait),
            "backend_kw": {"nthread": threads} if backend == "cpu" else {}}


def run_shard(shard: Shard, variants: dict, staging_root: str, *, backend: str = "cpu",
              gait: str = "scripted", threads: int | None = 1, progress: bool = False) -> dict:
    """Run every unit of ``shard``; return ``{"shard", "records": [{"variant", "record"}], ...}``.

    ``variants`` maps each variant id of the shard to ``(gate overrides, perturbation scale)``
    (a bare overrides dict means scale 1).
    """
    from guidefetch.runner.batch import run_batch

    t0 = time.perf_counter()
    root = Path(staging_root) / shard.id
    root.mkdir(parents=True, exist_ok=True)
    lock = try_lock_exclusive(root / "lock")
    work = root
    if lock is None:
        work = root / f"attempt-{uuid.uuid4().hex[:8]}"  # another live attempt owns the shared folder
        work.mkdir()
    try:
        info = {"pid": os.getpid(), "host": socket.gethostname(), "shard": shard.id, "units": len(shard.units),
                "started_unix_s": time.time(), "dir": str(work)} | _ray_ids()
        write_json_atomic(work / "worker.json", info)
        out, summaries = [], {}
        for vid, eps in shard.by_variant().items():
            d = work / vid
            over, scale = variants[vid] if isinstance(variants[vid], (tuple, list)) else (variants[vid], 1.0)
            summaries[vid] = run_batch(eps, d, backend=backend, resume=True, gate_overrides=over,
                                       progress=progress, perturbation_scale=scale,
                                       **batch_kw(backend, gait, threads))
            want = {e.key for e in eps}
            got = 0
            for rec in RecordStore(d).read():
                key = record_key(rec)
                if key in want:
                    out.append({"variant": vid, "record": rec})
                    got += 1
            if got < len(want):
                raise RecordError(f"shard {shard.id} variant {vid}: run_batch finished but {d / 'records.jsonl'} "
                                  f"holds {got} of {len(want)} episodes")
        return {"shard": shard.id, "records": out, "pid": os.getpid(), "host": info["host"],
                "wall_s": time.perf_counter() - t0, "batches": summaries, "dir": str(work)}
    finally:
        if lock is not None:
            lock.close()
