"""``run_sweep``: the driver of a sweep, locally or on a Ray cluster.

Output folder ``OUT/``:

- ``sweep.json`` — the validated config (variants with full gate configs, episode list), code
  version, mode; rewritten atomically at every start.
- ``variants/<variant-id>/records.jsonl`` — the merged record set (:mod:`.merge`), one record per
  (variant, episode), written by the driver only.
- ``staging/<shard-id>/...`` — worker-private run folders (:mod:`.worker`); a shard's folder is
  removed once its records are committed.
- ``tables/`` — written by :mod:`.analysis`.

**Local** (no Ray): one batch per gate configuration straight into the variant folders
(``runner.run_groups``: variants that differ only in their perturbation scale share one backend
launch), as ``guidefetch reproduce`` does (all cores, per-episode fsynced records).

**Ray**: the missing units are split into shards (:func:`~.shard.plan_shards`; by default one per
worker) and each shard is one Ray task: ``num_gpus=1`` with backend ``warp`` (one batched launch
per GPU), ``num_cpus=cpus_per_worker`` with backend ``cpu``. A task whose worker process dies is
retried by Ray (``max_retries``); the retry resumes the shard's staging folder when it lands on the
same host. The driver commits each returned shard through :class:`~.merge.MergedRecords`, which
drops any duplicate by key, so every episode is written exactly once whatever was retried.

**Resume** (``resume=True``): keys already in a variant's ``records.jsonl`` are skipped, and
finished episodes left in local staging folders (a dead shard, a killed driver) are committed
first, so nothing finished is simulated twice.
"""
from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from guidefetch.errors import ConfigError
from guidefetch.runner.store import check_folder, code_version, write_json_atomic
from guidefetch.sweep.config import SweepConfig
from guidefetch.sweep.merge import MergedRecords, variant_dir
from guidefetch.sweep.shard import Shard, plan_shards
from guidefetch.sweep.worker import batch_kw, run_shard

SWEEP_FILE = "sweep.json"
STAGING_DIR = "staging"


def _log(progress: bool, msg: str) -> None:
    if progress:
        print(f"sweep: {msg}", file=sys.stderr, flush=True)


def run_sweep(cfg: SweepConfig, out: str | Path, *, use_ray: bool = False, ray_address: str | None = None,
              workers: int | None = None, shard_size: int | None = None, resume: bool = False,
              progress: bool = True, staging: str | Path | None = None) -> dict:
    """Run every (variant, episode) of ``cfg`` into ``out``; return a summary dict.

    ``summary["missing"]`` counts planned episodes without a record (0 on success).
    """
    out = Path(out)
    check_folder(out, "--out")
    if (out / SWEEP_FILE).exists() and not resume:
        raise ConfigError(f"{out / SWEEP_FILE} exists: pass --resume to continue that sweep, or choose a new --out")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers: expected at least 1, found {workers}")
    if not use_ray and workers not in (None, 1):
        raise ConfigError(f"--workers {workers} needs --ray (the local fallback is one batch per variant)")
    out.mkdir(parents=True, exist_ok=True)
    staging_root = Path(staging) if staging else out / STAGING_DIR
    planned = {v.id: {e.key for e in cfg.episodes} for v in cfg.variants}
    merged = MergedRecords(out, cfg.variants, planned)
    harvested = merged.harvest(staging_root) if resume else 0
    already = sum(merged.counts().values()) - harvested
    write_json_atomic(out / SWEEP_FILE, cfg.to_json() | {
        "code_version": code_version(), "mode": "ray" if use_ray else "local", "ray_address": ray_address,
        "argv": sys.argv, "started_unix_s": time.time()})
    todo = [(vid, e) for vid, e in cfg.units() if e.key not in merged.done[vid]]
    n_planned = sum(len(k) for k in planned.values())
    _log(progress, f"{cfg.name}: {len(cfg.variants)} variants x {len(cfg.episodes)} episodes = {n_planned}; "
                   f"{already} already recorded, {harvested} recovered from staging, {len(todo)} to run")
    summary: dict[str, Any] = {
        "sweep": cfg.name, "variants": len(cfg.variants), "episodes_per_variant": len(cfg.episodes),
        "planned": n_planned, "already_recorded": already, "harvested": harvested, "to_run": len(todo),
        "mode": "ray" if use_ray else "local", "backend": cfg.backend, "failures": []}
    t0 = time.perf_counter()
    if todo:
        if use_ray:
            summary |= _run_ray(cfg, todo, merged, staging_root, ray_address, workers, shard_size, progress)
            summary["harvested"] += merged.harvest(staging_root)  # salvage shards that failed for good
        else:
            _run_local(cfg, todo, merged, progress)
    summary["wall_s"] = time.perf_counter() - t0
    summary["written"] = merged.written if use_ray else sum(merged.counts().values()) - already - harvested
    summary["dropped_duplicates"] = merged.dropped_duplicates
    missing = merged.missing()
    summary["missing"] = sum(len(k) for k in missing.values())
    summary["missing_examples"] = [f"{vid}:{sorted(k)[0]}" for vid, k in list(missing.items())[:5]]
    summary["records"] = merged.counts()
    if summary["wall_s"] > 0 and summary["to_run"]:
        summary["episodes_per_s"] = (summary["to_run"] - summary["missing"]) / summary["wall_s"]
    if staging_root.is_dir() and not any(staging_root.iterdir()):
        staging_root.rmdir()
    return summary


def _run_local(cfg: SweepConfig, todo, merged: MergedRecords, progress: bool) -> None:
    """One batch per gate configuration; variants that differ only in their perturbation scale
    or their repairs per episode share it (one backend launch over all their worlds)."""
    import json

    from guidefetch.runner.batch import RunGroup, run_groups

    by_gates: dict[str, list] = {}
    for vid in dict.fromkeys(v for v, _ in todo):
        v = cfg.variant(vid)
        by_gates.setdefault(json.dumps(v.overrides, sort_keys=True), []).append(v)
    for vs in by_gates.values():
        n = sum(1 for x, _ in todo if x in {v.id for v in vs})
        _log(progress, f"variants {', '.join(v.id for v in vs)}: one batch of {n} episodes")
        # the full list goes in (run_groups skips recorded keys), so each manifest names every episode
        run_groups([RunGroup(cfg.episodes, variant_dir(merged.out, v.id), v.perturbation_scale, v.replan) for v in vs],
                   backend=cfg.backend, resume=True, gate_overrides=vs[0].overrides, progress=progress,
                   **batch_kw(cfg.backend, cfg.gait, None))
        for v in vs:
            merged.done[v.id] = merged.stores[v.id].done_keys()


def _shard_task(shard: Shard, variants: dict, staging_root: str, backend: str, gait: str,
                threads: int | None) -> dict:
    """The Ray task body (module level, so workers import it by name)."""
    return run_shard(shard, variants, staging_root, backend=backend, gait=gait, threads=threads, progress=False)


def _ray_init(ray, address: str | None, workers: int | None, cfg: SweepConfig) -> bool:
    """Connect to ``address`` or start a local cluster; return True if we started it."""
    if ray.is_initialized():
        return False
    import logging

    if address and address != "local":
        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
        return True
    kw = {}
    if workers is not None and cfg.backend == "cpu":
        kw["num_cpus"] = workers * cfg.cpus_per_worker
    ray.init(include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False, **kw)
    return True


def _run_ray(cfg: SweepConfig, todo, merged: MergedRecords, staging_root: Path, address, workers, shard_size,
             progress) -> dict:
    try:
        import ray
        from ray.exceptions import RayError
    except ModuleNotFoundError as e:
        if e.name != "ray":             # installed, but something it needs is not: a broken install
            raise
        raise ConfigError("--ray: the ray package is not installed (pip install 'guidefetch[sweep]')") from None
    started = _ray_init(ray, address, workers, cfg)
    try:
        res = ray.cluster_resources()
        if cfg.backend == "warp":
            slots = int(res.get("GPU", 0))
            if slots < 1:
                raise ConfigError("--ray with backend warp: the cluster has no GPU (ray.cluster_resources() "
                                  f"= {res}); use backend cpu or a GPU cluster")
            opts = {"num_gpus": 1, "num_cpus": 1}
        else:
            slots = max(1, int(res.get("CPU", 1)) // cfg.cpus_per_worker)
            opts = {"num_cpus": cfg.cpus_per_worker}
        n_workers = workers or slots
        shards = plan_shards(todo, n_workers, shard_size)
        variants = {v.id: (v.overrides, v.perturbation_scale) for v in cfg.variants}
        task = ray.remote(_shard_task).options(max_retries=cfg.max_retries, retry_exceptions=False, **opts)
        _log(progress, f"ray: {n_workers} workers ({slots} slots: {res}), {len(shards)} shards of "
                       f"{min(len(s.units) for s in shards)}-{max(len(s.units) for s in shards)} episodes, "
                       f"backend {cfg.backend}, max_retries {cfg.max_retries}")
        threads = cfg.cpus_per_worker if cfg.backend == "cpu" else None
        pending = {task.remote(s, {vid: variants[vid] for vid in s.by_variant()}, str(staging_root),
                               cfg.backend, cfg.gait, threads): s for s in shards}
        failures, shard_walls, shard_pids = [], [], {}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                s = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except RayError as e:
                    msg = str(e).strip().splitlines()
                    failures.append({"shard": s.id, "units": len(s.units), "error": " ".join(msg[-3:])[:800]})
                    _log(progress, f"{s.id}: FAILED after retries ({type(e).__name__}); its finished episodes "
                                   f"stay in staging and are recovered by --resume")
                    continue
                n = merged.commit_all(result["records"])
                shard_walls.append(result["wall_s"])
                shard_pids[s.id] = result["pid"]
                _log(progress, f"{s.id}: {len(result['records'])} records ({n} new) in {result['wall_s']:.1f} s "
                               f"[pid {result['pid']} on {result['host']}]")
                shutil.rmtree(staging_root / s.id, ignore_errors=True)
        return {"workers": n_workers, "shards": len(shards), "failures": failures, "shard_wall_s": shard_walls,
                "shard_pids": shard_pids}
    finally:
        if started:
            ray.shutdown()


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)
