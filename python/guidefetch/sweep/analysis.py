"""The sweep table: per variant and provenance, paired results with intervals.

One row per (variant, provenance), from ``OUT/variants/<id>/records.jsonl`` loaded with
:func:`guidefetch.analysis.load.load_runs` (so the loader's contract checks hold per variant):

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
from guidefetch.analysis.load import KEY, load_runs
from guidefetch.analysis.render import write_table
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
    return sorted(vs, key=lambda v: (v["id"] != PAPER_VARIANT, sorted(v["overrides"].items())))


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
            frames[v["id"]] = (v, load_runs(d).frame)
    if not frames:
        raise RecordError(f"{out}/{VARIANTS_DIR}: no records to analyze")
    paper = frames.get(PAPER_VARIANT, (None, None))[1]
    rows = []
    for vid, (v, df) in frames.items():
        param, value = _label(v["overrides"])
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


def write_sweep_tables(out: str | Path, **kw) -> list[Path]:
    """Write ``OUT/tables/sweep.{md,tex,csv}``; return the paths."""
    return write_table(sweep_table(out, **kw), Path(out) / TABLES_DIR)
