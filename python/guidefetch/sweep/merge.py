"""The merged record set of a sweep, written by the driver only.

Layout: ``OUT/variants/<variant-id>/records.jsonl`` (a :class:`~guidefetch.runner.store.RecordStore`, so
the per-key uniqueness of a run holds per variant) and ``OUT/variants/<variant-id>/variant.json``
(id, overrides, full gate config). Records of different variants never share a file, so the same
episode key under two thresholds cannot collide.

Exactly once: :meth:`MergedRecords.commit` appends a record only if its episode key is planned and
not yet in that variant's file; a duplicate (a retried shard, a harvested staging folder, a resumed
sweep) is dropped and counted. Every committed record passes ``_core.check_record`` and carries
the variant's own gate config, so a record cannot land under the wrong variant.
"""
from __future__ import annotations

import fcntl
import json
import shutil
from pathlib import Path

from guidefetch import _core
from guidefetch.errors import ConfigError, RecordError
from guidefetch.runner.store import RecordStore, write_json_atomic
from guidefetch.runner.store import record_key as store_record_key
from guidefetch.sweep.config import Variant

VARIANTS_DIR = "variants"


def variant_dir(out: str | Path, vid: str) -> Path:
    return Path(out) / VARIANTS_DIR / vid


def record_key(rec: dict) -> tuple:
    """A record's episode key (``runner.store.record_key``: ``auto`` episodes keyed by ``auto``)."""
    return store_record_key(rec)


class MergedRecords:
    """Per-variant record stores with in-memory done sets; the only writer of ``OUT/variants``."""

    def __init__(self, out: str | Path, variants: list[Variant], planned: dict[str, set[tuple]]):
        self.out = Path(out)
        self.variants = {v.id: v for v in variants}
        self.planned = planned
        self.stores: dict[str, RecordStore] = {}
        self.done: dict[str, set[tuple]] = {}
        self.written = 0
        self.dropped_duplicates = 0
        self.ignored_unplanned = 0
        for v in variants:
            d = variant_dir(self.out, v.id)
            d.mkdir(parents=True, exist_ok=True)
            meta = d / "variant.json"
            if meta.exists():
                old = json.loads(meta.read_text())
                if old.get("gates") != v.gates:
                    raise ConfigError(
                        f"{meta}: variant {v.id} was run with gates {old.get('gates')}, this sweep asks for "
                        f"{v.gates} (paper defaults changed?); use a new --out")
                if float(old.get("perturbation_scale", 1.0)) != v.perturbation_scale:
                    raise ConfigError(f"{meta}: variant {v.id} was run at perturbation scale "
                                      f"{old.get('perturbation_scale', 1.0)}, this sweep asks for "
                                      f"{v.perturbation_scale}; use a new --out")
            else:
                write_json_atomic(meta, v.to_json())
            store = RecordStore(d)
            store.repair()
            self.stores[v.id] = store
            self.done[v.id] = store.done_keys()

    def commit(self, vid: str, rec: dict) -> bool:
        """Append ``rec`` to variant ``vid`` unless its key is already there; True if written."""
        if vid not in self.variants:
            raise RecordError(f"record {rec.get('episode_id')!r} names variant {vid!r}, not in this sweep "
                              f"({', '.join(self.variants)})")
        key = record_key(rec)
        if key not in self.planned.get(vid, set()):
            self.ignored_unplanned += 1
            return False
        if key in self.done[vid]:
            self.dropped_duplicates += 1
            return False
        gates = (rec.get("config") or {}).get("gates")
        if gates != self.variants[vid].gates:
            raise RecordError(f"record {rec.get('episode_id')!r} for variant {vid}: config.gates {gates} differ "
                              f"from the variant's {self.variants[vid].gates}")
        scale = (rec.get("config") or {}).get("perturbation_scale")
        scale = 1.0 if scale is None else float(scale)
        if scale != self.variants[vid].perturbation_scale:
            raise RecordError(f"record {rec.get('episode_id')!r} for variant {vid}: perturbation scale {scale} "
                              f"differs from the variant's {self.variants[vid].perturbation_scale}")
        canonical = _core.check_record(rec)
        self.stores[vid].append(canonical)
        self.done[vid].add(key)
        self.written += 1
        return True

    def commit_all(self, items) -> int:
        """Commit ``[{"variant", "record"}]``; return how many were written."""
        return sum(self.commit(it["variant"], it["record"]) for it in items)

    def harvest(self, staging_root: str | Path) -> int:
        """Commit finished episodes left in local staging folders (a dead shard, a killed driver)."""
        root = Path(staging_root)
        n = 0
        if not root.is_dir():
            return 0
        for shard in sorted(root.glob("shard-*")):
            with open(shard / "lock", "a+") as lock:
                try:  # a live attempt still owns this shard: leave its files alone
                    fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    continue
                for f in sorted(shard.glob("**/records.jsonl")):
                    vid = f.parent.name
                    if vid not in self.variants:
                        continue
                    store = RecordStore(f.parent)
                    store.repair()  # a worker killed mid-append leaves at most a torn last line
                    for rec in store.read():
                        n += self.commit(vid, rec)
            # everything useful is committed now (written, or a duplicate / unplanned key)
            shutil.rmtree(shard, ignore_errors=True)
        return n

    def missing(self) -> dict[str, set[tuple]]:
        return {vid: keys - self.done[vid] for vid, keys in self.planned.items() if keys - self.done[vid]}

    def counts(self) -> dict[str, int]:
        return {vid: len(self.done[vid] & self.planned.get(vid, set())) for vid in self.variants}
