"""How success depends on the hold's tilt threshold: one run per threshold, success plotted from ``.records``.

Each threshold is a :class:`guidefetch.GateConfig` (``tilt_max_deg``; every other gate at the paper's
value) of the same episode set, run with :meth:`guidefetch.Experiment.replace`. Success per
threshold and schedule comes from ``Run.records`` (column ``config.gates.tilt_max_deg``), with
Wilson 95 % intervals; the ticks under the curve are the hold tilts measured at the paper's 17°,
which is why the curve steps where it does (an episode fails ``hold.tilt`` once the threshold falls
below its tilt).

    python examples/tilt_threshold_study.py [OUT] [--scenes home] [--seeds 2] [--thresholds 4,5,6,8]

OUT (default ``$GUIDEFETCH_EXAMPLES_OUT/tilt_threshold_study``, else
``runs/examples/tilt_threshold_study``) gets one run directory per threshold, ``success_vs_tilt.csv``
and ``success_vs_tilt.png``. Rerunning continues the runs there (``resume=True``).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

import guidefetch as gf  # noqa: E402

PAPER_TILT_DEG = gf.GateConfig().tilt_max_deg


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", type=Path, default=None, help="output folder")
    p.add_argument("--scenes", default="home")
    p.add_argument("--seeds", default="2", help="count (2), range (3-7) or list (1,4,9)")
    p.add_argument("--thresholds", default="4,5,6,8",
                   help="tilt thresholds in degrees, comma-separated (the paper's 17 is always added)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    out = args.out or Path(os.environ.get("GUIDEFETCH_EXAMPLES_OUT", "runs/examples")) / "tilt_threshold_study"
    thresholds = sorted({float(t) for t in args.thresholds.split(",") if t.strip()} | {PAPER_TILT_DEG})

    base = gf.Experiment(scenes=args.scenes, seeds=args.seeds)
    runs = [base.replace(gates=gf.GateConfig(tilt_max_deg=t)).run(out / f"tilt_{t:g}deg", resume=True,
                                                                   progress=not args.no_progress)
            for t in thresholds]
    records = pl.concat([r.records for r in runs], how="diagonal_relaxed")
    tilt = "config.gates.tilt_max_deg"
    summary = pl.concat([r.summary(by=(tilt, "schedule")) for r in runs]).sort(tilt, "schedule")
    out.mkdir(parents=True, exist_ok=True)
    summary.write_csv(out / "success_vs_tilt.csv")
    print(summary.select(tilt, "schedule", "episodes", "success", "success_rate", "ci_lo", "ci_hi"))

    # measured hold tilts at the paper's threshold: where the curve can step
    measured = records.filter((pl.col(tilt) == PAPER_TILT_DEG) & pl.col("lift.max_tilt_deg").is_not_null())
    fig, ax = plt.subplots(figsize=(6.4, 4.0), constrained_layout=True)
    for i, (sched, colour) in enumerate((("sequential", "#0072B2"), ("parallel", "#E69F00"))):
        s = summary.filter(pl.col("schedule") == sched)
        if not s.height:
            continue
        x = s[tilt].to_numpy() + (i - 0.5) * 0.08       # a small offset keeps the two schedules apart
        y = s["success_rate"].to_numpy()
        err = [y - s["ci_lo"].to_numpy(), s["ci_hi"].to_numpy() - y]
        ax.errorbar(x, y, yerr=err, marker="o", linestyle="none", capsize=3, color=colour,
                    label=f"{sched}: runs (95% Wilson)")
        # what the tilts measured at 17° predict: an episode that succeeded there succeeds at
        # threshold t iff its hold tilt stays within t (the hold fails at its first failed check)
        at17 = measured.filter(pl.col("schedule") == sched)
        m = at17.filter(pl.col("success"))["lift.max_tilt_deg"].to_numpy()
        grid = np.linspace(0.0, max(thresholds) + 1.0, 400)
        n17 = records.filter((pl.col(tilt) == PAPER_TILT_DEG) & (pl.col("schedule") == sched)).height
        ax.step(grid, [(m <= t).sum() / max(n17, 1) for t in grid], where="post", color=colour, alpha=0.5,
                linewidth=1, label=f"{sched}: predicted from the tilts at 17°")
        ax.plot(at17["lift.max_tilt_deg"].to_numpy(), [-0.06 - 0.04 * i] * at17.height, "|", color=colour,
                markersize=10)
    ax.axvline(PAPER_TILT_DEG, color="0.5", linestyle="--", linewidth=1)
    ax.text(PAPER_TILT_DEG, 0.12, "paper 17° ", color="0.4", va="center", ha="right", fontsize=8)
    ax.set_xlabel("hold tilt threshold tilt_max_deg [°]")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.14, 1.12)
    n = records.select("scene", "seed").unique().height
    ax.set_title(f"Success vs tilt threshold ({', '.join(base.scenes)}; {n} scene-seed case(s); "
                 "ticks: tilts measured at 17°)", fontsize=9)
    ax.legend(loc="center", fontsize=7)
    fig.savefig(out / "success_vs_tilt.png", dpi=120)
    print(f"wrote {out / 'success_vs_tilt.png'} and {out / 'success_vs_tilt.csv'} ({len(runs)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
