"""``guidefetch sweep``: gate-threshold variants x episodes, locally or sharded across Ray workers."""
from __future__ import annotations

import contextlib
import json
import sys


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="run a sweep file (threshold variants x episodes), optionally on Ray")
    p.add_argument("config", metavar="CONFIG",
                   help="sweep file (.toml or .json), e.g. sweeps/threshold_sensitivity.toml")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run on Ray: a local cluster without ADDRESS, else ray.init(address=ADDRESS)")
    p.add_argument("--workers", type=int, default=None,
                   help="Ray workers (default: one per GPU for warp, per cpus_per_worker CPUs for cpu)")
    p.add_argument("--shard-size", type=int, default=None, help="at most this many episodes per Ray task")
    p.add_argument("--out", default=None, help="output folder (default runs/sweeps/<name>)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep in --out")
    p.add_argument("--backend", default=None, choices=["cpu", "warp"], help="override the file's backend")
    p.add_argument("--scenes", default=None, help="override the file's scenes (comma-separated)")
    p.add_argument("--seeds", default=None, help="override the file's seeds: count, range 3-7 or list 1,4,9")
    p.add_argument("--provenance", default=None, help="override the file's provenance")
    p.add_argument("--schedules", default=None, help="override the file's schedules (sequential, parallel, auto)")
    p.add_argument("--no-analysis", action="store_true", help="skip writing OUT/tables/")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from guidefetch.sweep.config import load_config
    from guidefetch.sweep.driver import run_sweep

    cfg = load_config(args.config, backend=args.backend, scenes=args.scenes, seeds=args.seeds,
                      provenance=args.provenance, schedules=args.schedules)
    out = Path(args.out) if args.out else Path("runs") / "sweeps" / cfg.name
    # Ray prints cluster events (e.g. "(raylet) A worker died") to stdout; stdout carries only the summary
    with contextlib.redirect_stdout(sys.stderr):
        summary = run_sweep(cfg, out, use_ray=args.ray is not None, ray_address=args.ray, workers=args.workers,
                            shard_size=args.shard_size, resume=args.resume, progress=not args.no_progress)
    summary["out"] = str(out)
    if summary["missing"] == 0 and not args.no_analysis:
        from guidefetch.sweep.analysis import write_sweep_tables

        summary["tables"] = [str(p) for p in write_sweep_tables(out)]
    print(json.dumps(summary, indent=None if args.json else 2, default=str))
    if summary["missing"]:
        print(f"error: {summary['missing']} planned episodes have no record in {out} "
              f"({len(summary['failures'])} shards failed after retries); rerun with --resume", file=sys.stderr)
        return 1
    return 0
