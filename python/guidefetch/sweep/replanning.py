"""Tables and figure of a replanning sweep (variants that differ in ``replan``, repairs per
episode, and ``perturbation_scale``; ``sweeps/replanning.toml``).

- ``replanning``: recovered success against K and the perturbation scale (Wilson intervals), and
  the paired comparison of K = 0 against each K > 0 on the same episodes (paired bootstrap of the
  success difference, sign-flip p value), as for the schedules in Table 1.
- ``repairs``: repairs by trigger gate (the first gate of each repair's feedback): how many were
  asked, how many the planner gave up on, how many were rejected, and how many episodes they led
  to success.

Success counts every episode (plan-invalid ones too). Planning time is not mission time: a repair's
latency is recorded in ``repairs[].latency_s`` and never enters a makespan; the tables say so.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import polars as pl

from guidefetch.analysis import stats
from guidefetch.analysis.config import BOOTSTRAP_RESAMPLES, DEFAULT_SEED, SIGNFLIP_DRAWS
from guidefetch.analysis.markdown import write_table
from guidefetch.analysis.tables import Table, fnum, fp, fsuccess
from guidefetch.errors import RecordError
from guidefetch.runner.store import read_json_lines
from guidefetch.sweep.merge import VARIANTS_DIR

NOTE_TIME = ("Makespans are mission time only: a repair's planning latency (repairs[].latency_s in the records) "
             "is off the mission clock.")


def _records(out: Path, variants: list[dict]) -> dict[tuple[float, int], list[dict]]:
    by = {}
    for v in variants:
        if v["overrides"]:
            continue
        f = out / VARIANTS_DIR / v["id"] / "records.jsonl"
        if f.exists() and f.stat().st_size:
            key = (float(v.get("perturbation_scale", 1.0)), int(v.get("replan", 0)))
            by[key] = [r for _, r in read_json_lines(f)]
    return by


def replanning_frames(out: str | Path, variants: list[dict], *, seed: int = DEFAULT_SEED,
                      n_resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(success per scale and K with the paired comparison to K = 0, repairs by trigger gate)."""
    out = Path(out)
    recs = _records(out, variants)
    if not recs:
        raise RecordError(f"{out}/{VARIANTS_DIR}: no records of a replanning sweep to analyze")
    rows = []
    for (scale, k) in sorted(recs):
        rs = recs[(scale, k)]
        n, s = len(rs), sum(bool(r["success"]) for r in rs)
        lo, hi = stats.wilson_interval(s, n)
        row = {"perturbation_scale": scale, "replan": k, "k": s, "n": n, "rate": s / n if n else math.nan,
               "ci_lo": lo, "ci_hi": hi, "repairs": sum(len(r.get("repairs") or []) for r in rs),
               "pairs": None, "diff": None, "diff_lo": None, "diff_hi": None, "p_signflip": None}
        base = recs.get((scale, 0))
        if k and base is not None:
            b = {r["episode_id"]: float(r["success"]) for r in base}
            common = sorted(set(b) & {r["episode_id"] for r in rs})
            a = {r["episode_id"]: float(r["success"]) for r in rs}
            x, y = np.array([a[i] for i in common]), np.array([b[i] for i in common])
            if len(common):
                bs = stats.paired_bootstrap(x, y, n_resamples=n_resamples, seed=seed)
                sf = stats.sign_flip_test(x - y, n_draws=SIGNFLIP_DRAWS, seed=seed)
                row |= {"pairs": len(common), "diff": bs.mean, "diff_lo": bs.lo, "diff_hi": bs.hi,
                        "p_signflip": sf.p_value}
        rows.append(row)
    gates: dict[tuple[float, int, str], dict] = {}
    for (scale, k), rs in recs.items():
        for r in rs:
            for i, rep in enumerate(r.get("repairs") or []):
                failed = rep["trigger"]["failed"]
                g = failed[0]["gates"][0]["gate"] if failed and failed[0]["gates"] else "?"
                e = gates.setdefault((scale, k, g), {"perturbation_scale": scale, "replan": k, "trigger_gate": g,
                                                     "repairs": 0, "given_up": 0, "rejected": 0, "recovered": 0})
                e["repairs"] += 1
                e["given_up"] += rep["decision"] == "give_up"
                e["rejected"] += rep["decision"] == "repair" and not rep["accepted"]
                last = i == len(r["repairs"]) - 1
                e["recovered"] += bool(last and r["success"])
    schema = {"perturbation_scale": pl.Float64, "replan": pl.Int64, "trigger_gate": pl.Utf8, "repairs": pl.Int64,
              "given_up": pl.Int64, "rejected": pl.Int64, "recovered": pl.Int64}
    gdf = pl.DataFrame(list(gates.values()), schema=schema).sort(["perturbation_scale", "replan", "trigger_gate"])
    return pl.DataFrame(rows).sort(["perturbation_scale", "replan"]), gdf


def replanning_tables(out: str | Path, variants: list[dict], **kw) -> tuple[Table, Table]:
    f, g = replanning_frames(out, variants, **kw)
    disp = []
    for r in f.iter_rows(named=True):
        disp.append({"Scale": f"x{r['perturbation_scale']:g}", "K": r["replan"],
                     "Success": fsuccess(r["k"], r["n"], r["ci_lo"], r["ci_hi"]), "Repairs": r["repairs"],
                     "Δ vs K=0 [95% CI]": "—" if r["diff"] is None else
                     f"{100 * r['diff']:+.1f} pp [{100 * r['diff_lo']:+.1f}, {100 * r['diff_hi']:+.1f}]",
                     "Sign-flip p": "—" if r["p_signflip"] is None else fp(r["p_signflip"]),
                     "Pairs": "—" if r["pairs"] is None else r["pairs"]})
    t1 = Table("replanning", "Recovered success against repairs per episode (K) and perturbation scale", f,
               pl.DataFrame(disp),
               ["Success: k/n with the Wilson 95% interval; every episode counts in n. K = 0 is the paper's "
                "protocol (a failed gate ends the episode).",
                "Δ: paired success difference K − (K = 0) on the same episodes (paired bootstrap, "
                f"{BOOTSTRAP_RESAMPLES} resamples), with the sign-flip test's p.", NOTE_TIME])
    gd = [{"Scale": f"x{r['perturbation_scale']:g}", "K": r["replan"], "Trigger gate": r["trigger_gate"],
           "Repairs": r["repairs"], "Given up": r["given_up"], "Rejected": r["rejected"],
           "Recovered": r["recovered"]} for r in g.iter_rows(named=True)]
    t2 = Table("repairs", "Repairs by trigger gate", g, pl.DataFrame(gd) if gd else pl.DataFrame({"Scale": []}),
               ["Trigger gate: the first gate of the repair's feedback. Given up: the planner answered no "
                "actions; rejected: the repair validator refused the answer (the episode then ends); recovered: "
                "the episode's last repair was followed by success.", NOTE_TIME])
    return t1, t2


def write_replanning_figure(f: pl.DataFrame, path: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for k, g in sorted(f.group_by("replan"), key=lambda t: t[0]):
        g = g.sort("perturbation_scale")
        x, y = g["perturbation_scale"].to_numpy(), g["rate"].to_numpy()
        ax.errorbar(x, y, yerr=[y - g["ci_lo"].to_numpy(), g["ci_hi"].to_numpy() - y], marker="o", capsize=3,
                    label=f"K = {k[0]}")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("perturbation scale (x the paper's bounds)")
    ax.set_ylabel("success (Wilson 95% CI)")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    paths = []
    for ext in ("png", "pdf"):
        p = path.with_suffix(f".{ext}")
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=150)
        paths.append(p)
    plt.close(fig)
    return paths


def write_replanning(out: str | Path, variants: list[dict], tables_dir: Path, **kw) -> list[Path]:
    t1, t2 = replanning_tables(out, variants, **kw)
    paths = write_table(t1, tables_dir) + write_table(t2, tables_dir)
    return paths + write_replanning_figure(t1.frame, tables_dir / "replanning")


__all__ = ["fnum", "replanning_frames", "replanning_tables", "write_replanning"]
