"""The sweep table: per variant and provenance, paired results with intervals.

One row per (variant, provenance), from ``OUT/variants/<id>/records.jsonl`` loaded with
:func:`guidefetch.analysis.load.load_runs` (so the loader's contract checks hold per variant), its
fixed-schedule episodes (those of ``schedules = ["auto"]``: ``guidefetch analyze`` on a variant's
folder gives their choice tables):

- success per schedule ``k/n`` with its Wilson interval (every episode of the group in the
  denominator, failures and plan-invalid episodes included);
- over the (scene, seed) pairs where both schedules succeeded
  (:func:`guidefetch.analysis.tables.common_success_pairs`): mean makespans and the paired
  reduction ``mean(T_seq − T_par)`` with its percentile-bootstrap interval and sign-flip p-value
  (:mod:`guidefetch.analysis.stats`, seeded, the paper's Sec. 5.4 settings);
- against the ``paper`` variant (when the sweep has it), matched by episode key: how many
  episodes this threshold turns from failure to success (``gained``) and from success to failure
  (``lost``) — the paired view of a threshold's effect.

Written to ``OUT/tables/sweep.{md,tex,csv}`` by :func:`write_sweep_tables`.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import polars as pl

from guidefetch.analysis import stats
from guidefetch.analysis.config import BOOTSTRAP_RESAMPLES, DEFAULT_SEED, SIGNFLIP_DRAWS
from guidefetch.analysis.load import KEY, fixed_schedule_episodes, load_runs
from guidefetch.analysis.markdown import write_table
from guidefetch.analysis.tables import Table, common_success_pairs, fnum, fp, fsuccess, provenances_of
from guidefetch.errors import RecordError
from guidefetch.sweep.config import PAPER_VARIANT
from guidefetch.sweep.merge import VARIANTS_DIR

TABLES_DIR = "tables"


def _variants(out: Path) -> list[dict]:
    """Variants in sweep.json order (paper first), falling back to the folders present."""
    f = out / "sweep.json"
    if f.exists():
        vs = json.loads(f.read_text())["variants"]
    else:
        vs = [json.loads(p.read_text()) for p in sorted((out / VARIANTS_DIR).glob("*/variant.json"))]
    if not vs:
        raise RecordError(f"{out}: no sweep.json and no {VARIANTS_DIR}/*/variant.json; is this a sweep folder?")
    return sorted(vs, key=lambda v: (v["id"] != PAPER_VARIANT, sorted(_axes(v).items())))


def _axes(v: dict) -> dict:
    """A variant's gate overrides plus its perturbation scale where that is not the paper's 1."""
    ov = dict(v["overrides"])
    if float(v.get("perturbation_scale", 1.0)) != 1.0:
        ov["perturbation_scale"] = float(v["perturbation_scale"])
    if int(v.get("replan", 0)):
        ov["replan"] = int(v["replan"])
    return ov


def _label(overrides: dict) -> tuple[str, float | None]:
    if not overrides:
        return "paper values", None
    if len(overrides) == 1:
        (k, v), = overrides.items()
        return k, float(v)
    return ", ".join(f"{k}={v:g}" for k, v in overrides.items()), None


def _success(df: pl.DataFrame, prov: str, schedule: str) -> tuple[int, int, float, float]:
    g = df.filter((pl.col("provenance") == prov) & (pl.col("schedule") == schedule))
    k, n = int(g["success"].sum()), g.height
    lo, hi = stats.wilson_interval(k, n)
    return k, n, lo, hi


def sweep_frame(out: str | Path, *, seed: int = DEFAULT_SEED, n_resamples: int = BOOTSTRAP_RESAMPLES,
                n_draws: int = SIGNFLIP_DRAWS) -> pl.DataFrame:
    """The numbers of the sweep table, one row per (variant, provenance)."""
    out = Path(out)
    frames = {}
    for v in _variants(out):
        d = out / VARIANTS_DIR / v["id"]
        if (d / "records.jsonl").exists() and (d / "records.jsonl").stat().st_size:
            frames[v["id"]] = (v, fixed_schedule_episodes(load_runs(d).frame))
    if not frames:
        raise RecordError(f"{out}/{VARIANTS_DIR}: no records to analyze")
    paper = frames.get(PAPER_VARIANT, (None, None))[1]
    rows = []
    for vid, (v, df) in frames.items():
        param, value = _label(_axes(v))
        for prov in provenances_of(df):
            row = {"variant": vid, "parameter": param, "value": value, "provenance": prov}
            for sched, tag in (("sequential", "seq"), ("parallel", "par")):
                k, n, lo, hi = _success(df, prov, sched)
                row |= {f"{tag}_k": k, f"{tag}_n": n, f"{tag}_rate": k / n if n else math.nan,
                        f"{tag}_ci_lo": lo, f"{tag}_ci_hi": hi}
            pairs = common_success_pairs(df, prov)
            seq = pairs["makespan_s_seq"].to_numpy().astype(np.float64)
            par = pairs["makespan_s_par"].to_numpy().astype(np.float64)
            b = stats.paired_bootstrap(seq, par, seed=seed, n_resamples=n_resamples)
            s = stats.sign_flip_test(seq - par, seed=seed, n_draws=n_draws)
            row |= {"pairs": pairs.height,
                    "seq_makespan_s": float(seq.mean()) if seq.size else math.nan,
                    "par_makespan_s": float(par.mean()) if par.size else math.nan,
                    "reduction_s": b.mean, "reduction_ci_lo_s": b.lo, "reduction_ci_hi_s": b.hi,
                    "sign_flip_p": s.p_value}
            gained = lost = matched = None
            if paper is not None:
                j = (df.filter(pl.col("provenance") == prov).select(*KEY, "success")
                     .join(paper.select(*KEY, pl.col("success").alias("paper_success")), on=list(KEY), how="inner"))
                matched = j.height
                gained = int((j["success"] & ~j["paper_success"]).sum())
                lost = int((~j["success"] & j["paper_success"]).sum())
            row |= {"matched_vs_paper": matched, "gained_vs_paper": gained, "lost_vs_paper": lost}
            rows.append(row)
    return pl.DataFrame(rows, schema_overrides={"value": pl.Float64, "matched_vs_paper": pl.Int64,
                                                "gained_vs_paper": pl.Int64, "lost_vs_paper": pl.Int64})


def sweep_table(out: str | Path, **kw) -> Table:
    f = sweep_frame(out, **kw)
    disp = []
    for r in f.iter_rows(named=True):
        ci = ("—" if r["pairs"] == 0 else
              f"{fnum(r['reduction_s'])} [{fnum(r['reduction_ci_lo_s'])}, {fnum(r['reduction_ci_hi_s'])}]")
        disp.append({
            "Variant": r["parameter"] if r["value"] is None else f"{r['parameter']} = {r['value']:g}",
            "Prov.": r["provenance"],
            "Seq. success": fsuccess(r["seq_k"], r["seq_n"], r["seq_ci_lo"], r["seq_ci_hi"]),
            "Par. success": fsuccess(r["par_k"], r["par_n"], r["par_ci_lo"], r["par_ci_hi"]),
            "Pairs": str(r["pairs"]),
            "Reduction (s) [95% CI]": ci,
            "p": fp(r["sign_flip_p"]) if r["pairs"] else "—",
            "vs paper (+/−)": "—" if r["gained_vs_paper"] is None else f"+{r['gained_vs_paper']}/−{r['lost_vs_paper']}",
        })
    notes = ["Success: k/n with the Wilson 95% interval; every episode counts in n.",
             "Reduction: mean paired T_seq − T_par over (scene, seed) with both schedules successful; "
             "percentile bootstrap 95% CI and two-sided sign-flip p.",
             "vs paper: episodes (same key) this variant turns to success (+) or to failure (−) "
             "relative to the paper thresholds."]
    return Table("sweep", "Gate-threshold sensitivity: success and paired makespan reduction per variant",
                 f, pl.DataFrame(disp), notes)


def robustness_frames(out: str | Path) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Success against perturbation scale per (scale, scene, schedule, provenance) with Wilson
    intervals, and the first failed gate counted by (scale, gate). Only variants with the paper's
    gate thresholds take part (a scale axis crossed with gate overrides is in the sweep table)."""
    out = Path(out)
    rows, gates = [], []
    for v in _variants(out):
        if v["overrides"] or int(v.get("replan", 0)):      # replanning variants: sweep/replanning.py
            continue
        d = out / VARIANTS_DIR / v["id"]
        if not ((d / "records.jsonl").exists() and (d / "records.jsonl").stat().st_size):
            continue
        df = fixed_schedule_episodes(load_runs(d).frame)
        scale = float(v.get("perturbation_scale", 1.0))
        for (scene, sched, prov), g in sorted(df.group_by(["scene", "schedule", "provenance"]),
                                              key=lambda t: t[0]):
            k, n = int(g["success"].sum()), g.height
            lo, hi = stats.wilson_interval(k, n)
            rows.append({"perturbation_scale": scale, "scene": scene, "schedule": sched, "provenance": prov,
                         "k": k, "n": n, "rate": k / n if n else math.nan, "ci_lo": lo, "ci_hi": hi})
        fails = df.filter(~pl.col("success")).group_by("first_failed_gate").len()
        for gate, cnt in fails.iter_rows():
            gates.append({"perturbation_scale": scale, "first_failed_gate": gate, "episodes": int(cnt),
                          "of": df.height})
    if not rows:
        raise RecordError(f"{out}/{VARIANTS_DIR}: no records to analyze")
    gate_df = (pl.DataFrame(gates, schema={"perturbation_scale": pl.Float64, "first_failed_gate": pl.Utf8,
                                           "episodes": pl.Int64, "of": pl.Int64})
               .sort(["perturbation_scale", "first_failed_gate"]))
    return pl.DataFrame(rows).sort(["perturbation_scale", "scene", "schedule"]), gate_df


def robustness_table(out: str | Path) -> Table:
    f, gates = robustness_frames(out)
    scales = sorted(set(f["perturbation_scale"].to_list()))
    disp = []
    for (scene, sched, prov), g in sorted(f.group_by(["scene", "schedule", "provenance"]), key=lambda t: t[0]):
        row = {"Scene": scene, "Schedule": sched, "Prov.": prov}
        for sc in scales:
            r = g.filter(pl.col("perturbation_scale") == sc)
            row[f"x{sc:g}"] = "—" if r.is_empty() else fsuccess(r["k"][0], r["n"][0], r["ci_lo"][0], r["ci_hi"][0])
        disp.append(row)
    for gate in sorted(set(gates["first_failed_gate"].to_list())):
        row = {"Scene": "first failed gate", "Schedule": gate, "Prov.": ""}
        for sc in scales:
            r = gates.filter((pl.col("perturbation_scale") == sc) & (pl.col("first_failed_gate") == gate))
            row[f"x{sc:g}"] = "0" if r.is_empty() else f"{r['episodes'][0]}"
        disp.append(row)
    notes = ["Columns: the perturbation scale (x the paper's bounds, sim/model/perturb.py). Success: k/n with the "
             "Wilson 95% interval; every episode counts in n.",
             "Lower rows: episodes by first failed gate at each scale, all scenes and schedules together."]
    return Table("robustness", "Success against perturbation scale per scene and schedule", f, pl.DataFrame(disp),
                 notes)


def write_robustness_figure(out: str | Path, path: Path) -> list[Path]:
    """Success rate against scale with Wilson intervals, one line per scene and schedule (PNG + PDF)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f, _ = robustness_frames(out)
    # Okabe-Ito, colour-blind safe; one panel per schedule, the Wilson 95 % interval as a band
    colors = {"home": "#E69F00", "supermarket": "#009E73", "hospital": "#56B4E9"}
    scheds = [s for s in ("sequential", "parallel") if s in set(f["schedule"].to_list())]
    scheds += sorted(set(f["schedule"].to_list()) - set(scheds))
    fig, axes = plt.subplots(1, len(scheds), figsize=(4.6 * len(scheds), 4.0), squeeze=False, sharey=True)
    for ax, sched in zip(axes[0], scheds):
        for (scene, prov), g in sorted(f.filter(pl.col("schedule") == sched).group_by(["scene", "provenance"]),
                                       key=lambda t: t[0]):
            g = g.sort("perturbation_scale")
            x = g["perturbation_scale"].to_numpy()
            c = colors.get(scene, "k")
            ls = "-" if prov == "scripted" else "--"
            ax.fill_between(x, g["ci_lo"].to_numpy(), g["ci_hi"].to_numpy(), color=c, alpha=0.2, lw=0)
            ax.plot(x, g["rate"].to_numpy(), color=c, ls=ls, marker="o", ms=4,
                    label=scene + ("" if prov == "scripted" else f" ({prov})"))
        ax.set_title(sched)
        _robustness_axes(ax)
    axes[0][0].set_ylabel("success rate (band: Wilson 95% CI)")
    axes[0][0].legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    paths = [path.with_suffix(".png"), path.with_suffix(".pdf")]
    for p in paths:
        fig.savefig(p, dpi=150)
    plt.close(fig)
    return paths


def _robustness_axes(ax) -> None:
    ax.set_xscale("symlog", base=2, linthresh=0.5)      # scale 0 (unperturbed) stays on the axis
    ax.set_xlabel("perturbation scale (x the paper's bounds)")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)


def write_sweep_tables(out: str | Path, **kw) -> list[Path]:
    """Write ``OUT/tables/sweep.{md,tex,csv}`` and, when the sweep varies the perturbation scale,
    ``robustness.{md,tex,csv,png,pdf}``, and when it varies ``replan``, ``replanning`` (with a
    figure) and ``repairs`` (``sweep/replanning.py``); return the paths."""
    out = Path(out)
    paths = write_table(sweep_table(out, **kw), out / TABLES_DIR)
    variants = _variants(out)
    scales = {float(v.get("perturbation_scale", 1.0)) for v in variants if not v["overrides"]}
    if len(scales) > 1:
        paths += write_table(robustness_table(out), out / TABLES_DIR)
        paths += write_robustness_figure(out, out / TABLES_DIR / "robustness")
    if any(int(v.get("replan", 0)) for v in variants):
        from guidefetch.sweep.replanning import write_replanning

        paths += write_replanning(out, variants, out / TABLES_DIR)
    return paths
