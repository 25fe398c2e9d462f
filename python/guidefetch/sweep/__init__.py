"""Sweeps: many gate-threshold variants × episodes, sharded across Ray workers, one record set.

- :mod:`.config` — the sweep file (TOML or JSON): episodes, backend, the threshold variants and
  their stable ids.
- :mod:`.shard` — the work list ``(variant, episode)`` and its split into shards.
- :mod:`.worker` — one shard: ``run_batch`` per variant into a worker-private staging folder.
- :mod:`.merge` — the driver's record set ``OUT/variants/<variant-id>/records.jsonl``, written
  once per episode key (duplicates from retried shards are dropped by key).
- :mod:`.driver` — ``run_sweep``: local fallback or Ray tasks with retries, resume.
- :mod:`.analysis` — the sweep table (success with Wilson CIs, paired makespan reduction).
"""
from guidefetch.sweep.config import SweepConfig, Variant, load_config, variant_id
from guidefetch.sweep.driver import run_sweep

__all__ = ["SweepConfig", "Variant", "load_config", "variant_id", "run_sweep"]
