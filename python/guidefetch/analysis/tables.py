"""The paper's tables (Sec. 6) computed from the flat record frame of :mod:`.load`.

Each builder returns a :class:`Table`: ``frame`` holds the numbers (written as CSV, one column
per quantity, units in the names), ``display`` the same rows as text for Markdown and LaTeX, and
``notes`` what the numbers need said (:meth:`Table.with_notes` puts them in a ``notes`` column,
as ``Run.tables()`` returns them).

Every table is keyed by *plan source*, the frame's ``planner`` column (:mod:`.load`):
``scripted``, ``online`` (the built-in LLM) or a custom planner's label, so runs of several planners
loaded together keep each planner apart. The tables' ``provenance`` column (the Experiment's
``provenance`` labels) holds that plan source; for the scripted plans and the LLM it is the
record's provenance, so the paper's tables are unchanged. Plan sources are ordered scripted,
online, then the custom labels alphabetically (:func:`plan_sources_of`).

Definitions (the paper's, made precise where it leaves a choice):

- **Denominators** count every episode of the group: failures and plan-invalid episodes
  (``first_failed_gate == "plan.invalid"``, never simulated) are included, never replaced.
- **Table 1** normalized-plan agreement: *pairs* are online episodes that have a scripted
  episode with the same (scene, seed, schedule); *matched* are those with
  ``plan.agreement_with_scripted == true`` (null counts as not matched); each non-scripted plan
  source (and each of its online conditions) has its pair of planning rows. Success is given per
  plan source and, per schedule, once per (scene, seed) *case* — the paper's view — but only when
  every plan source exists for every case and they agree on success in all of them; otherwise the
  case row says how many cases differ and gives no rate.
- **Table 1** schedule-choice agreement (only when episodes ran with ``--schedules auto``): per
  plan source, the auto episodes whose plan was accepted and chose the scripted reference's schedule
  (smaller estimated makespan, :mod:`guidefetch.schedule_choice`), over all auto episodes. Auto
  episodes are in no other row or table but **schedule_choice** (makespans by chosen schedule);
  every other table is computed from the episodes of a fixed schedule.
- **Table 2** (one per plan source, ``table2_makespan_<source>``): *pairs* are (scene, seed) with
  both schedules successful within that plan source (common successes). Makespans and distances
  are means over those pairs; distance is ``paths_m.total`` (all active robots). Ratio = mean
  T_seq / mean T_par, saving = 1 − mean T_par / mean T_seq, reduction = mean(T_seq − T_par) with a
  paired percentile bootstrap interval and a sign-flip p-value (:mod:`.stats`), per scene and over
  all scenes.
- **Table 3** object rise over every successful *scripted* episode (both schedules), in mm.
- **Discordance** per plan source: (scene, seed) with both schedules present, split into both
  succeed / sequential only / parallel only / neither.
- **Failure taxonomy** counts each distinct (scene, schedule, seed) case once. A case is a
  failure if any of its plan sources' episodes failed; its gate is the ``first_failed_gate`` of
  the first failed episode in plan-source order (scripted, online, custom labels). A case is
  *concordant* when every plan source's episode failed with that same gate; discordant cases (e.g. an online
  plan-invalid episode whose scripted twin succeeded) are counted once and reported in
  ``discordant_cases``. ``also_failed`` lists the other checks in the chosen episode's
  ``failed_checks`` (e.g. a lost final contact that also exceeded tilt). Failed episodes are
  also counted per plan source (``scripted_episodes``, ``online_episodes``, ``<label>_episodes``).
- **Trajectory decomposition** over the Table 2 common-success pairs: fetcher unloaded visit
  (``fetcher.start_final``), pickup approach (``fetcher.final_pickup`` + ``fetcher.start_pickup``,
  whichever the schedule used), loaded delivery (``fetcher.pickup_final``), guider route
  (``guider.start_final``); the parts sum to the Table 2 distance.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import polars as pl

from guidefetch.analysis import stats
from guidefetch.analysis.config import (
    BOOTSTRAP_RESAMPLES,
    CONFIDENCE,
    DEFAULT_SEED,
    PLAN_INVALID_GATE,
    PROVENANCE_ORDER,
    SCENE_ORDER,
    SCHEDULE_ORDER,
    SIGNFLIP_DRAWS,
)
from guidefetch.vocab import Gate

ALL = "All"  # the row over every scene


@dataclass
class Table:
    """One rendered table: numbers (``frame``) and their text form (``display``)."""

    name: str  # file stem in tables/
    caption: str
    frame: pl.DataFrame
    display: pl.DataFrame
    notes: list[str] = field(default_factory=list)

    def with_notes(self) -> pl.DataFrame:
        """``frame`` with a last column ``notes``: the table's notes, one per line (null when it has
        none), the same in every row, so they stay with the numbers through filters, selections
        and joins (polars keeps no frame-level metadata across operations). ``Run.tables()``
        returns these; ``.drop("notes")`` gives the numbers alone (the CSV)."""
        text = "\n".join(self.notes) or None
        return self.frame.with_columns(pl.lit(text, pl.Utf8).alias("notes"))


# ---------------------------------------------------------------- formatting helpers

def _nan(x) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x))


def fnum(x, digits: int = 2) -> str:
    return "—" if _nan(x) else f"{x:.{digits}f}"


def fpct(x, digits: int = 1) -> str:
    return "—" if _nan(x) else f"{100.0 * x:.{digits}f}%"


def fratio(x) -> str:
    return "—" if _nan(x) else f"{x:.2f}×"


def fp(p) -> str:
    if _nan(p):
        return "—"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def frac(k, n) -> str:
    return "—" if k is None or n is None else f"{k}/{n}"


def fsuccess(k, n, lo, hi) -> str:
    if k is None or n is None:
        return "—"
    rate = k / n if n else math.nan
    return f"{k}/{n} ({fpct(rate)}; 95% CI [{100 * lo:.1f}, {100 * hi:.1f}])"


def rank_expr(col: str, order: tuple[str, ...]) -> pl.Expr:
    """Sort key: known names in the paper's order, unknown ones after, alphabetically."""
    return pl.col(col).replace_strict({v: i for i, v in enumerate(order)}, default=len(order),
                                      return_dtype=pl.Int64)


def scenes_of(df: pl.DataFrame) -> list[str]:
    names = df.get_column("scene").unique().to_list()
    return sorted(names, key=lambda s: (SCENE_ORDER.index(s) if s in SCENE_ORDER else len(SCENE_ORDER), s))


def provenances_of(df: pl.DataFrame) -> list[str]:
    """The record provenances (``scripted``, ``online``) in the frame, in that order."""
    present = set(df.get_column("provenance").unique().to_list())
    return [p for p in PROVENANCE_ORDER if p in present]


#: the column that keys every table: the episode's plan source (:func:`guidefetch.analysis.load.plan_source_of`)
SOURCE = "planner"


def plan_sources_of(df: pl.DataFrame) -> list[str]:
    """The plan sources in the frame: ``scripted``, ``online``, then custom planners' labels (sorted)."""
    present = set(df.get_column(SOURCE).unique().to_list())
    return [p for p in PROVENANCE_ORDER if p in present] + sorted(present - set(PROVENANCE_ORDER))


def source_sort(col: str = SOURCE) -> list[pl.Expr]:
    """Sort keys of a plan-source column in :func:`plan_sources_of` order."""
    return [rank_expr(col, PROVENANCE_ORDER), pl.col(col)]


def _wilson_cols(k: int, n: int) -> dict:
    lo, hi = stats.wilson_interval(k, n)
    return {"k": k, "n": n, "rate": (k / n if n else math.nan), "ci_lo": lo, "ci_hi": hi}


# ---------------------------------------------------------------- Table 1

def condition_label(source: str, protocol: str | None, templates: str | None) -> str:
    """Table 1's name of one online condition of a plan source: ``online (paper, rotated)`` for the
    LLM, ``<label> (rotated)`` for a custom planner (whose protocol is ``planner:<label>``)."""
    if protocol is None and templates is None:
        return source
    if source != "online" and (protocol is None or protocol == f"planner:{source}"):
        return f"{source} ({templates})"
    return f"{source} ({protocol}, {templates})"


def _conditions(frame: pl.DataFrame) -> list[tuple]:
    return frame.select("llm.protocol", "llm.templates").unique().sort(
        "llm.protocol", "llm.templates", nulls_last=True).rows()


def choice_agreement_rows(auto: pl.DataFrame) -> list[dict]:
    """Table 1's "Schedule-choice agreement" rows: per plan source (and online condition), the
    episodes run with ``--schedules auto`` whose plan was accepted and chose the scripted
    reference's schedule (``schedule_choice.chosen == schedule_choice.reference``), over all of
    them (plan-invalid ones count as not agreeing)."""
    rows = []
    for source in plan_sources_of(auto):
        g = auto.filter(pl.col(SOURCE) == source)
        for protocol, templates in _conditions(g):
            cond = g.filter(pl.col("llm.protocol").eq_missing(protocol) & pl.col("llm.templates").eq_missing(templates))
            agree = cond.filter(pl.col("plan.validation.accepted")
                                & (pl.col("schedule_choice.chosen") == pl.col("schedule_choice.reference")))
            rows.append({"evaluation": "Schedule-choice agreement",
                         "provenance": condition_label(source, protocol, templates), "scope": "auto episodes",
                         "plan_invalid": int((cond.get_column("first_failed_gate") == PLAN_INVALID_GATE).sum()),
                         **_wilson_cols(agree.height, cond.height)})
    return rows


CHOICE_NOTE = ("Schedule-choice agreement: episodes run with --schedules auto (the prompt states the goal, the "
               "planner chooses the schedule, read from its plan by the validator) whose plan was accepted and "
               "chose the scripted reference's schedule, the one of smaller estimated makespan from the "
               "registered route lengths (guidefetch.schedule_choice); plan-invalid auto episodes count as not "
               "agreeing. Auto episodes are in no other row; the schedule_choice table gives their makespans by "
               "chosen schedule.")


def table1(df: pl.DataFrame, success_frame: pl.DataFrame | None = None, auto: pl.DataFrame | None = None) -> Table:
    """Normalized-plan agreement and operational success with Wilson 95 % intervals, per plan
    source. The planning rows come from ``df`` (one pair per non-scripted plan source and online
    condition), the success rows from ``success_frame`` (default ``df``; it must hold one online
    condition per plan source); with ``auto`` (episodes run with ``--schedules auto``, not in
    ``df``) a last "Schedule-choice agreement" row per plan source (:func:`choice_agreement_rows`)."""
    rows: list[dict] = []
    scripted = df.filter(pl.col(SOURCE) == "scripted")
    for source in plan_sources_of(df):
        if source == "scripted":
            continue
        online = df.filter(pl.col(SOURCE) == source)
        # one pair of planning rows per online condition: protocol (paper / constrained) and wordings
        # (rotated templates / held-out paraphrases), labelled "online (protocol, templates)"
        conditions = online.select("llm.protocol", "llm.templates").unique().sort(
            "llm.protocol", "llm.templates", nulls_last=True).rows()
        for protocol, templates in conditions:
            cond = online.filter(pl.col("llm.protocol").eq_missing(protocol)
                                 & pl.col("llm.templates").eq_missing(templates))
            label = condition_label(source, protocol, templates)
            paired = cond.join(scripted.select("scene", "seed", "schedule"), on=["scene", "seed", "schedule"],
                               how="semi")
            k = int(paired.get_column("plan.agreement_with_scripted").fill_null(False).sum())
            rows.append({"evaluation": "Normalized-plan agreement", "provenance": label, "scope": "pairs",
                         "plan_invalid": int((paired.get_column("first_failed_gate") == PLAN_INVALID_GATE).sum()),
                         **_wilson_cols(k, paired.height)})
            # the paper's "pass all checks on the first request": accepted with no re-ask
            first = cond.filter(pl.col("plan.validation.accepted").fill_null(False)
                                & (pl.col("llm.n_attempts") == 1))
            rows.append({"evaluation": "First-request validity", "provenance": label, "scope": "plans",
                         "plan_invalid": int((cond.get_column("first_failed_gate") == PLAN_INVALID_GATE).sum()),
                         **_wilson_cols(first.height, cond.height)})
    df = df if success_frame is None else success_frame
    for sched in SCHEDULE_ORDER:
        part = df.filter(pl.col("schedule") == sched)
        label = f"{sched.capitalize()} success"
        sources = plan_sources_of(part)
        for source in sources:
            g = part.filter(pl.col(SOURCE) == source)
            rows.append({"evaluation": label, "provenance": source, "scope": "episodes",
                         "plan_invalid": int((g.get_column("first_failed_gate") == PLAN_INVALID_GATE).sum()),
                         **_wilson_cols(int(g.get_column("success").sum()), g.height)})
        if len(sources) >= 2:
            # a case is (scene, seed); it collapses when every plan source ran it and all agree
            cases = part.group_by("scene", "seed").agg(pl.col(SOURCE).n_unique().alias("n_sources"),
                                                        pl.col("success").all().alias("all_ok"),
                                                        pl.col("success").any().alias("any_ok"))
            n_cases = cases.height
            agree = cases.filter((pl.col("n_sources") == len(sources)) & (pl.col("all_ok") == pl.col("any_ok")))
            differ = n_cases - agree.height
            base = {"evaluation": label, "provenance": "once per case", "scope": "cases",
                    "plan_invalid": int(part.filter(pl.col("first_failed_gate") == PLAN_INVALID_GATE)
                                        .select("scene", "seed").unique().height)}
            if differ == 0:
                rows.append(base | _wilson_cols(int(agree.get_column("all_ok").sum()), n_cases))
            else:
                rows.append(base | {"k": None, "n": n_cases, "rate": math.nan, "ci_lo": math.nan,
                                    "ci_hi": math.nan, "cases_differ": differ})
    if auto is not None and auto.height:
        rows += choice_agreement_rows(auto)
    frame = pl.DataFrame(rows, schema={"evaluation": pl.Utf8, "provenance": pl.Utf8, "scope": pl.Utf8,
                                       "k": pl.Int64, "n": pl.Int64, "rate": pl.Float64, "ci_lo": pl.Float64,
                                       "ci_hi": pl.Float64, "plan_invalid": pl.Int64, "cases_differ": pl.Int64})
    disp = []
    for r in frame.iter_rows(named=True):
        if r["scope"] == "pairs":
            result = f"{r['k']}/{r['n']} matched"
        elif r["scope"] == "plans":
            result = f"{r['k']}/{r['n']} valid on the first request"
        elif r["scope"] == "auto episodes":
            result = (f"{r['k']}/{r['n']} chose the reference schedule ({fpct(r['rate'])}; "
                      f"95% CI [{100 * r['ci_lo']:.1f}, {100 * r['ci_hi']:.1f}])")
        elif r["k"] is None:
            result = f"not collapsed: {r['cases_differ']} of {r['n']} cases differ between provenances"
        else:
            result = fsuccess(r["k"], r["n"], r["ci_lo"], r["ci_hi"])
        disp.append({"Evaluation": r["evaluation"], "Provenance": r["provenance"],
                     "Scope": f"{r['n']} {r['scope']}", "Result": result,
                     "Plan-invalid": str(r["plan_invalid"])})
    notes = [CHOICE_NOTE] if auto is not None and auto.height else []
    return Table("table1_success", "Normalized-plan agreement and operational success (Wilson 95% CI; "
                 "failures and plan-invalid episodes in every denominator).", frame, pl.DataFrame(disp), notes)


# ---------------------------------------------------------------- schedule choice (--schedules auto)

CHOICES = (*SCHEDULE_ORDER, "plan-invalid")


def schedule_choice_table(auto: pl.DataFrame) -> Table:
    """Episodes run with ``--schedules auto`` per plan source, scene and chosen schedule (a
    plan-invalid episode chose none): how many chose the scripted reference's schedule, success
    with its Wilson interval, the makespan of the successful ones and the estimated makespan of the
    chosen schedule (:mod:`guidefetch.schedule_choice`)."""
    chosen = (pl.when(pl.col("plan.validation.accepted")).then(pl.col("schedule_choice.chosen"))
              .otherwise(pl.lit("plan-invalid")))
    est = pl.when(pl.col("schedule_choice.chosen") == "sequential").then(
        pl.col("schedule_choice.estimated_makespan_s.sequential")).otherwise(
        pl.col("schedule_choice.estimated_makespan_s.parallel"))
    a = auto.with_columns(chosen.alias("_chosen"), est.alias("_est"))
    rows = []
    for source in plan_sources_of(a):
        g = a.filter(pl.col(SOURCE) == source)
        for scene in [*scenes_of(g), ALL]:
            sg = g if scene == ALL else g.filter(pl.col("scene") == scene)
            for ch in CHOICES:
                c = sg.filter(pl.col("_chosen") == ch)
                if not c.height:
                    continue
                ok = c.filter(pl.col("success")).get_column("makespan_s").drop_nulls()
                w = _wilson_cols(int(c.get_column("success").sum()), c.height)
                e = c.get_column("_est") if ch != "plan-invalid" else pl.Series([], dtype=pl.Float64)
                rows.append({
                    "provenance": source, "scene": scene, "chosen": ch, "episodes": c.height,
                    "reference": ",".join(sorted(set(c.get_column("schedule_choice.reference").drop_nulls()
                                                     .to_list()))),
                    "chose_reference": int(((c.get_column("_chosen") == c.get_column("schedule_choice.reference"))
                                            .fill_null(False)).sum()),
                    "success": w["k"], "success_rate": w["rate"], "ci_lo": w["ci_lo"], "ci_hi": w["ci_hi"],
                    "makespan_n": ok.len(),
                    "makespan_s": float(cast(float, ok.mean())) if ok.len() else math.nan,
                    "makespan_sd_s": float(cast(float, ok.std())) if ok.len() > 1 else math.nan,
                    "estimated_makespan_s": float(cast(float, e.mean())) if e.len() else math.nan,
                })
    schema = {"provenance": pl.Utf8, "scene": pl.Utf8, "chosen": pl.Utf8, "episodes": pl.Int64, "reference": pl.Utf8,
              "chose_reference": pl.Int64, "success": pl.Int64, "success_rate": pl.Float64, "ci_lo": pl.Float64,
              "ci_hi": pl.Float64, "makespan_n": pl.Int64, "makespan_s": pl.Float64, "makespan_sd_s": pl.Float64,
              "estimated_makespan_s": pl.Float64}
    frame = pl.DataFrame(rows, schema=schema)
    disp = pl.DataFrame([{
        "Provenance": r["provenance"], "Scene": r["scene"], "Chosen": r["chosen"], "Episodes": str(r["episodes"]),
        "Reference": r["reference"], "Chose reference": f"{r['chose_reference']}/{r['episodes']}",
        "Success": fsuccess(r["success"], r["episodes"], r["ci_lo"], r["ci_hi"]),
        "Makespan [s]": ("—" if r["makespan_n"] == 0 else
                         f"{fnum(r['makespan_s'])} ± {fnum(r['makespan_sd_s'], 3)} (n={r['makespan_n']})"),
        "Estimated [s]": fnum(r["estimated_makespan_s"]),
    } for r in frame.iter_rows(named=True)], schema={h: pl.Utf8 for h in (
        "Provenance", "Scene", "Chosen", "Episodes", "Reference", "Chose reference", "Success", "Makespan [s]",
        "Estimated [s]")})
    notes = ["Episodes run with --schedules auto, by the schedule their plan chose (plan-invalid: none was "
             "accepted). Reference: the scripted reference's choice, the schedule of smaller estimated makespan "
             "(guidefetch.schedule_choice). Makespan: mean ± sample SD over the successful episodes; Estimated: "
             "the mean estimate of the chosen schedule, an input of the choice, not a fit to the simulation."]
    return Table("schedule_choice", "Schedule chosen by the planner (--schedules auto): agreement with the "
                 "reference choice, success and makespan by chosen schedule.", frame, disp, notes)


# ---------------------------------------------------------------- Table 2

def common_success_pairs(df: pl.DataFrame, provenance: str) -> pl.DataFrame:
    """(scene, seed) where both schedules succeeded within the plan source ``provenance`` (a
    ``planner`` label: ``scripted``, ``online`` or a custom planner's), wide by schedule.

    Columns: scene, seed, and per schedule s ∈ {seq, par}: ``makespan_s_{s}``,
    ``distance_m_{s}`` (paths_m.total) and the four trajectory parts ``*_m_{s}``.
    """
    g = df.filter((pl.col(SOURCE) == provenance) & pl.col("success"))
    cols = [
        pl.col("makespan_s"),
        pl.col("paths_m.total").alias("distance_m"),
        pl.col("segments_m.fetcher.start_final").alias("unloaded_visit_m"),
        pl.sum_horizontal("segments_m.fetcher.final_pickup", "segments_m.fetcher.start_pickup")
        .alias("pickup_approach_m"),
        pl.col("segments_m.fetcher.pickup_final").alias("loaded_delivery_m"),
        pl.col("segments_m.guider.start_final").alias("guider_route_m"),
    ]
    seq = g.filter(pl.col("schedule") == "sequential").select("scene", "seed", *cols)
    par = g.filter(pl.col("schedule") == "parallel").select("scene", "seed", *cols)
    return (seq.join(par, on=["scene", "seed"], how="inner", suffix="_par")
            .rename({c: f"{c}_seq" for c in seq.columns if c not in ("scene", "seed")})
            .sort(rank_expr("scene", SCENE_ORDER), "scene", "seed"))


def _reduction(seq: np.ndarray, par: np.ndarray, seed: int, n_resamples: int, n_draws: int) -> dict:
    b = stats.paired_bootstrap(seq, par, seed=seed, n_resamples=n_resamples)
    s = stats.sign_flip_test(seq - par, seed=seed, n_draws=n_draws)
    return {"reduction_s": b.mean, "reduction_ci_lo_s": b.lo, "reduction_ci_hi_s": b.hi,
            "sign_flip_p": s.p_value, "sign_flip_exact": s.exact}


def table2(df: pl.DataFrame, provenance: str, *, seed: int = DEFAULT_SEED,
           n_resamples: int = BOOTSTRAP_RESAMPLES, n_draws: int = SIGNFLIP_DRAWS) -> Table:
    """Per-scene success, common-success makespan and distance, and the paired reduction, of the
    plan source ``provenance`` (a ``planner`` label)."""
    g = df.filter(pl.col(SOURCE) == provenance)
    pairs = common_success_pairs(df, provenance)
    succ = g.group_by("scene", "schedule").agg(pl.col("success").sum().alias("k"), pl.len().alias("n"))
    rows = []
    for scene in [*scenes_of(g), ALL]:
        if scene == ALL:
            s, p = succ, pairs
        else:
            s, p = succ.filter(pl.col("scene") == scene), pairs.filter(pl.col("scene") == scene)
        ks = {sch: (int(s.filter(pl.col("schedule") == sch)["k"].sum()),
                    int(s.filter(pl.col("schedule") == sch)["n"].sum()))
              for sch in SCHEDULE_ORDER}
        tseq = p.get_column("makespan_s_seq").to_numpy()
        tpar = p.get_column("makespan_s_par").to_numpy()
        mseq = float(tseq.mean()) if tseq.size else math.nan
        mpar = float(tpar.mean()) if tpar.size else math.nan
        rows.append({
            "scene": scene, "seq_success": ks["sequential"][0], "seq_n": ks["sequential"][1],
            "par_success": ks["parallel"][0], "par_n": ks["parallel"][1], "pairs": p.height,
            "seq_makespan_s": mseq, "par_makespan_s": mpar,
            "ratio": mseq / mpar if tseq.size else math.nan,
            "saving": 1.0 - mpar / mseq if tseq.size else math.nan,
            # Float64 columns: polars types Series.mean() for every dtype, it returns a float here
            "seq_distance_m": float(cast(float, p["distance_m_seq"].mean())) if p.height else math.nan,
            "par_distance_m": float(cast(float, p["distance_m_par"].mean())) if p.height else math.nan,
            **_reduction(tseq, tpar, seed, n_resamples, n_draws),
        })
    frame = pl.DataFrame(rows)
    disp = pl.DataFrame([{
        "Scene": r["scene"], "Seq. success": frac(r["seq_success"], r["seq_n"]),
        "Par. success": frac(r["par_success"], r["par_n"]), "Pairs": str(r["pairs"]),
        "Seq. [s]": fnum(r["seq_makespan_s"]), "Par. [s]": fnum(r["par_makespan_s"]),
        "Ratio": fratio(r["ratio"]), "Saving": fpct(r["saving"]),
        "Seq. [m]": fnum(r["seq_distance_m"]), "Par. [m]": fnum(r["par_distance_m"]),
        "Reduction [s] (95% CI)": f"{fnum(r['reduction_s'])} "
                                  f"[{fnum(r['reduction_ci_lo_s'])}, {fnum(r['reduction_ci_hi_s'])}]",
        "Sign-flip p": fp(r["sign_flip_p"]),
    } for r in frame.iter_rows(named=True)])
    o = frame.row(frame.height - 1, named=True)
    note = (f"{provenance}: across {o['pairs']} common-success pairs mean makespan falls from "
            f"{fnum(o['seq_makespan_s'])} to {fnum(o['par_makespan_s'])} s ({fratio(o['ratio'])}; saving "
            f"{fpct(o['saving'])}); paired reduction {fnum(o['reduction_s'])} s, bootstrap "
            f"{int(CONFIDENCE * 100)}% interval [{fnum(o['reduction_ci_lo_s'])}, {fnum(o['reduction_ci_hi_s'])}] s "
            f"({n_resamples} resamples, seed {seed}), sign-flip p {fp(o['sign_flip_p'])} "
            f"({'exact' if o['sign_flip_exact'] else f'{n_draws} draws'}).")
    notes = [note]
    if "repairs" in g.columns and int(g["repairs"].sum()):
        notes.append(f"{int((g['repairs'] > 0).sum())} episodes were repaired (--replan): their makespans count "
                     "mission time only; planning a repair is off the mission clock (repairs[].latency_s).")
    return Table(f"table2_makespan_{provenance}",
                 f"Common-success timing and total robot distance ({provenance} plans). Ratio is Seq. "
                 "makespan divided by Par. makespan; distance sums all active robots.", frame, disp, notes)


# ---------------------------------------------------------------- Table 3

def table3(df: pl.DataFrame) -> Table:
    """Object rise (mm) in successful scripted episodes, per scene and overall."""
    g = df.filter((pl.col(SOURCE) == "scripted") & pl.col("success"))
    agg = [pl.len().alias("episodes"),
           (pl.col("lift.peak_rise_m").mean() * 1000.0).alias("peak_rise_mm"),
           (pl.col("lift.retained_rise_m").mean() * 1000.0).alias("retained_rise_mm")]
    per = g.group_by("scene").agg(agg).sort(rank_expr("scene", SCENE_ORDER), "scene")
    total = g.select(agg).with_columns(pl.lit(ALL).alias("scene")).select(per.columns)
    frame = pl.concat([per, total]).with_columns(pl.col("episodes").cast(pl.Int64))
    disp = pl.DataFrame([{"Scene": r["scene"], "Successful episodes": str(r["episodes"]),
                          "Peak rise [mm]": fnum(r["peak_rise_mm"]), "Retained rise [mm]": fnum(r["retained_rise_mm"])}
                         for r in frame.iter_rows(named=True)])
    return Table("table3_lift", "Object rise in successful scripted episodes, measured before post-lift "
                 "object synchronization.", frame, disp)


# ---------------------------------------------------------------- discordance

def discordance(df: pl.DataFrame) -> Table:
    """Per plan source and scene: matched seeds by which schedules succeeded."""
    wide = (df.select("scene", "seed", pl.col(SOURCE).alias("provenance"), "schedule", "success")
            .pivot(on="schedule", index=["scene", "seed", "provenance"], values="success"))
    for sch in SCHEDULE_ORDER:
        if sch not in wide.columns:
            wide = wide.with_columns(pl.lit(None, pl.Boolean).alias(sch))
    wide = wide.filter(pl.col("sequential").is_not_null() & pl.col("parallel").is_not_null())
    s, p = pl.col("sequential"), pl.col("parallel")
    agg = [pl.len().alias("matched_seeds"), (s & p).sum().alias("both"), (s & ~p).sum().alias("seq_only"),
           (~s & p).sum().alias("par_only"), (~s & ~p).sum().alias("neither")]
    per = wide.group_by("provenance", "scene").agg(agg)
    tot = wide.group_by("provenance").agg(agg).with_columns(pl.lit(ALL).alias("scene")).select(per.columns)
    frame = (pl.concat([per, tot])
             .with_columns(pl.col(c).cast(pl.Int64)
                           for c in ("matched_seeds", "both", "seq_only", "par_only", "neither"))
             .with_columns((pl.col("seq_only") + pl.col("par_only")).alias("discordant"))
             .sort(*source_sort("provenance"), rank_expr("scene", (*SCENE_ORDER, ALL)), "scene"))
    disp = frame.select(pl.col("provenance").alias("Provenance"), pl.col("scene").alias("Scene"),
                        *[pl.col(c).cast(pl.Utf8).alias(h) for c, h in
                          (("matched_seeds", "Matched seeds"), ("both", "Both"), ("seq_only", "Seq. only"),
                           ("par_only", "Par. only"), ("neither", "Neither"), ("discordant", "Discordant"))])
    return Table("discordance", "Schedule outcomes per matched seed.", frame, disp)


# ---------------------------------------------------------------- failure taxonomy

def failure_cases(df: pl.DataFrame) -> pl.DataFrame:
    """One row per failed (scene, schedule, seed) case, the plan sources' episodes collapsed.

    Columns: scene, schedule, seed, gate, also_failed (list), provenances_failed (list of the plan
    sources that failed it), n_episodes, concordant.
    """
    ranked = df.with_columns(rank_expr(SOURCE, PROVENANCE_ORDER).alias("_r")).sort("_r", SOURCE)
    failed = ~pl.col("success")
    cases = ranked.group_by("scene", "schedule", "seed", maintain_order=True).agg(
        pl.len().alias("n_episodes"),
        failed.sum().alias("n_failed"),
        pl.col("first_failed_gate").filter(failed).first().alias("gate"),
        pl.col("failed_checks").filter(failed).first().alias("checks"),
        pl.col("first_failed_gate").filter(failed).n_unique().alias("n_gates"),
        pl.col(SOURCE).filter(failed).alias("provenances_failed"),
    )
    return (cases.filter(pl.col("n_failed") > 0)
            .with_columns(((pl.col("n_failed") == pl.col("n_episodes")) & (pl.col("n_gates") == 1)).alias("concordant"),
                          pl.col("checks").list.set_difference(pl.concat_list(pl.col("gate"))).alias("also_failed"))
            .select("scene", "schedule", "seed", "gate", "also_failed", "provenances_failed", "n_episodes",
                    "concordant")
            .sort(rank_expr("scene", SCENE_ORDER), "scene", rank_expr("schedule", SCHEDULE_ORDER), "seed"))


def failure_taxonomy(df: pl.DataFrame) -> Table:
    """Failed cases by first failed gate and schedule (each scene–schedule–seed once), and the failed
    episodes per plan source (``scripted_episodes``, ``online_episodes`` always, then
    ``<label>_episodes`` for each custom planner loaded)."""
    cases = failure_cases(df)
    episodes = df.filter(~pl.col("success"))
    sources = [*PROVENANCE_ORDER, *(p for p in plan_sources_of(df) if p not in PROVENANCE_ORDER)]
    per_source = [(f"{p}_episodes", p) for p in sources]
    rows = []
    for gate in cases.get_column("gate").unique().to_list():
        c = cases.filter(pl.col("gate") == gate)
        also = c.select(pl.col("also_failed").explode().drop_nulls()).get_column("also_failed").value_counts(sort=True)
        rows.append({
            "gate": gate,
            "sequential": int((c["schedule"] == "sequential").sum()),
            "parallel": int((c["schedule"] == "parallel").sum()),
            "cases": c.height,
            "concordant_cases": int(c["concordant"].sum()),
            **{col: int(episodes.filter((pl.col("first_failed_gate") == gate) & (pl.col(SOURCE) == p)).height)
               for col, p in per_source},
            "also_failed": "; ".join(f"{r['also_failed']} ({r['count']})" for r in also.iter_rows(named=True)),
        })
    schema = {"gate": pl.Utf8, "sequential": pl.Int64, "parallel": pl.Int64, "cases": pl.Int64,
              "concordant_cases": pl.Int64, **{col: pl.Int64 for col, _ in per_source}, "also_failed": pl.Utf8}
    frame = pl.DataFrame(rows, schema=schema).sort(["cases", "gate"], descending=[True, False])
    tot = {"gate": "total", **{c: int(frame[c].sum()) for c in list(schema)[1:-1]}, "also_failed": ""}
    frame = pl.concat([frame, pl.DataFrame([tot], schema=schema)])
    heads = {"scripted": "Scripted ep.", "online": "Online ep."}
    disp = frame.select(pl.col("gate").alias("First failed gate"),
                        *[pl.col(c).cast(pl.Utf8).alias(h) for c, h in
                          (("sequential", "Seq."), ("parallel", "Par."), ("cases", "Cases"),
                           ("concordant_cases", "Concordant"),
                           *((col, heads.get(p, f"{p} ep.")) for col, p in per_source))],
                        pl.col("also_failed").alias("Also failed"))
    n_disc = int(cases.height - cases["concordant"].sum())
    notes = [f"{cases.height} distinct failed scene-schedule-seed cases; {n_disc} discordant across provenances "
             "(gate taken from the scripted episode when it failed)."]
    return Table("failure_taxonomy", "Failures by first failed gate, each distinct scene–schedule–seed "
                 "case counted once.", frame, disp, notes)


# ---------------------------------------------------------------- trajectory decomposition

PARTS = (("unloaded_visit_m", "Fetcher unloaded visit [m]"), ("pickup_approach_m", "Pickup approach [m]"),
         ("loaded_delivery_m", "Loaded delivery [m]"), ("guider_route_m", "Guider route [m]"))


def trajectory(df: pl.DataFrame) -> Table:
    """Mean route segments per plan source, scene and schedule over common-success pairs."""
    rows = []
    for prov in plan_sources_of(df):
        pairs = common_success_pairs(df, prov)
        for scene in [*scenes_of(df), ALL]:
            p = pairs if scene == ALL else pairs.filter(pl.col("scene") == scene)
            for sch, suf in (("sequential", "seq"), ("parallel", "par")):
                r = {"provenance": prov, "scene": scene, "schedule": sch, "pairs": p.height}
                for part, _ in PARTS:
                    v = cast("float | None", p.get_column(f"{part}_{suf}").mean()) if p.height else None
                    r[part] = math.nan if v is None else float(v)
                v = cast("float | None", p.get_column(f"distance_m_{suf}").mean()) if p.height else None
                r["total_m"] = math.nan if v is None else float(v)
                rows.append(r)
    frame = pl.DataFrame(rows, schema={"provenance": pl.Utf8, "scene": pl.Utf8, "schedule": pl.Utf8,
                                       "pairs": pl.Int64, **{p: pl.Float64 for p, _ in PARTS},
                                       "total_m": pl.Float64})
    disp = frame.select(pl.col("provenance").alias("Provenance"), pl.col("scene").alias("Scene"),
                        pl.col("schedule").alias("Schedule"), pl.col("pairs").cast(pl.Utf8).alias("Pairs"),
                        *[pl.col(p).map_elements(fnum, return_dtype=pl.Utf8).alias(h) for p, h in PARTS],
                        pl.col("total_m").map_elements(fnum, return_dtype=pl.Utf8).alias("Total [m]"))
    return Table("trajectory", "Trajectory decomposition over common-success pairs (mean metres per episode; "
                 "— = route not used by the schedule).", frame, disp)


# ---------------------------------------------------------------- the paper's outcome classes

# paper Sec. 6.3 / Fig. 3: 143 verified retentions, then each failure once, in this precedence
PAPER_CLASSES = (("verified retention", 143), ("grasp-reference bound", 19), ("tilt, final contact kept", 15),
                 ("final contact lost", 3))
OTHER_HOLD = "other hold check (no paper class)"
BEFORE_RETENTION = "before retention (no paper class)"


def outcome_class(success: bool, checks: list[str] | None) -> str:
    """The paper's class of one episode: a success is a verified retention; a failure is a
    grasp-reference failure if that check failed, else a final-contact loss if that failed, else a
    tilt failure; a failure of another hold check only (retained rise, contact fraction,
    separation) and failures before the hold (grasp, lift, timeouts, plan) fall outside them."""
    if success:
        return PAPER_CLASSES[0][0]
    checks = checks or []
    if Gate.HOLD_GRASP_REFERENCE in checks:
        return PAPER_CLASSES[1][0]
    if Gate.HOLD_FINAL_CONTACT in checks:
        return PAPER_CLASSES[3][0]
    if Gate.HOLD_TILT in checks:
        return PAPER_CLASSES[2][0]
    if any(c.startswith("hold.") for c in checks):
        return OTHER_HOLD
    return BEFORE_RETENTION


def paper_classes(df: pl.DataFrame) -> Table:
    """Scripted episodes in the paper's four outcome classes (Fig. 3), beside the paper's counts."""
    g = df.filter(pl.col(SOURCE) == "scripted")
    cls = [outcome_class(bool(s), c) for s, c in zip(g["success"].to_list(), g["failed_checks"].to_list())]
    g = g.with_columns(pl.Series("class", cls))
    rows = []
    for name, paper in (*PAPER_CLASSES, (OTHER_HOLD, 0), (BEFORE_RETENTION, 0)):
        c = g.filter(pl.col("class") == name)
        rows.append({"class": name, "sequential": int((c["schedule"] == "sequential").sum()),
                     "parallel": int((c["schedule"] == "parallel").sum()), "episodes": c.height,
                     "paper_episodes": paper})
    frame = pl.DataFrame(rows)
    disp = frame.select(pl.col("class").alias("Outcome class"),
                        *[pl.col(c).cast(pl.Utf8).alias(h) for c, h in
                          (("sequential", "Seq."), ("parallel", "Par."), ("episodes", "Episodes"),
                           ("paper_episodes", "Paper"))])
    notes = [f"{g.height} scripted episodes. A failure is classed by the checks it failed: the grasp-reference "
             "bound first, then loss of final bilateral contact, then tilt (the paper's counts: 19, 3 and 15 of "
             "180). Failures of the other hold checks only, and failures before the hold (grasp, lift, timeouts), have "
             "no paper class."]
    return Table("paper_classes", "Outcomes in the paper's four classes (scripted), beside the paper's counts.",
                 frame, disp, notes)


# ---------------------------------------------------------------- spread across seeds

SPREAD = (("makespan_s", "makespan [s]", 1.0), ("lift.max_tilt_deg", "tilt [deg]", 1.0),
          ("lift.retained_rise_m", "retained rise [mm]", 1000.0),
          ("lift.max_grasp_ref_distance_m", "grasp-ref. distance [mm]", 1000.0))


def seed_spread(df: pl.DataFrame) -> Table:
    """Per plan source, scene and schedule: mean and standard deviation across seeds of the
    makespan (successful episodes) and of the hold measurements (episodes that reached the hold)."""
    def order(key: tuple) -> tuple:
        prov, scene, sch = (str(k) for k in key)
        return (PROVENANCE_ORDER.index(prov) if prov in PROVENANCE_ORDER else 9, prov,
                SCENE_ORDER.index(scene) if scene in SCENE_ORDER else 9, scene,
                SCHEDULE_ORDER.index(sch) if sch in SCHEDULE_ORDER else 9, sch)

    rows = []
    for (prov, scene, sch), g in sorted(df.group_by(SOURCE, "scene", "schedule"), key=lambda t: order(t[0])):
        r = {"provenance": prov, "scene": scene, "schedule": sch, "episodes": g.height}
        for col, _, k in SPREAD:
            src = g.filter(pl.col("success")) if col == "makespan_s" else g
            v = src.get_column(col).drop_nulls().cast(pl.Float64) * k
            r[f"{col}_n"] = v.len()
            r[f"{col}_mean"] = float(cast(float, v.mean())) if v.len() else math.nan  # v is Float64
            r[f"{col}_sd"] = float(cast(float, v.std())) if v.len() > 1 else math.nan
        rows.append(r)
    frame = pl.DataFrame(rows)
    disp = [{"Provenance": r["provenance"], "Scene": r["scene"], "Schedule": r["schedule"],
             **{h: ("—" if r[f"{c}_n"] == 0 else f"{fnum(r[f'{c}_mean'])} ± {fnum(r[f'{c}_sd'], 3)} (n={r[f'{c}_n']})")
                for c, h, _ in SPREAD}} for r in frame.iter_rows(named=True)]
    notes = ["mean ± standard deviation across seeds (sample SD); makespan over successful episodes, the hold "
             "measurements over every episode that reached the hold."]
    return Table("seed_spread", "Spread across seeds per scene and schedule.", frame, pl.DataFrame(disp), notes)


PRIMARY_CONDITION = ("paper", "rotated")   # the paper's online condition


def _primary_first(source: str, cond: tuple) -> tuple:
    """Sort key of a plan source's online conditions: the paper's (for a custom planner, its
    rotated templates) first, then the others in sorted order."""
    primary = PRIMARY_CONDITION if source == "online" else (f"planner:{source}", "rotated")
    return (tuple(cond) != primary, tuple(str(x) for x in cond))


def source_conditions(df: pl.DataFrame) -> dict[str, list[tuple]]:
    """Per non-scripted plan source in the frame, its online conditions (``llm.protocol``,
    ``llm.templates``): the primary first (the paper's for the LLM), then the others sorted."""
    out = {}
    for source in plan_sources_of(df):
        if source == "scripted":
            continue
        conds = set(df.filter(pl.col(SOURCE) == source).select("llm.protocol", "llm.templates").rows())
        out[source] = sorted(conds, key=functools.partial(_primary_first, source))
    return out


def online_conditions(df: pl.DataFrame) -> list[tuple]:
    """The online conditions (``llm.protocol``, ``llm.templates``) of the built-in LLM's episodes
    (plan source ``online``): the paper's first when present, then the others in sorted order."""
    return source_conditions(df).get("online", [])


def primary_frame(df: pl.DataFrame) -> pl.DataFrame:
    """The frame with one online condition per plan source only, the first of its
    :func:`source_conditions`."""
    keep = pl.lit(True)
    for source, conds in source_conditions(df).items():
        if len(conds) > 1:
            p, t = conds[0]
            keep = keep & ((pl.col(SOURCE) != source) | (pl.col("llm.protocol").eq_missing(p)
                                                          & pl.col("llm.templates").eq_missing(t)))
    return df.filter(keep)


def all_tables(df: pl.DataFrame, *, seed: int = DEFAULT_SEED) -> list[Table]:
    """Every table of the analysis, in report order, each keyed by plan source (scripted, online,
    custom planners' labels: one Table 2 each). With several online conditions of one plan source
    (runs of one episode set under two protocols, say), Table 1's planning rows show each condition
    and every other row and table one of them (``primary_frame``: the paper's when present; Table
    1's notes name it)."""
    from guidefetch.analysis.load import auto_episodes, fixed_schedule_episodes

    auto = primary_frame(auto_episodes(df))      # --schedules auto: Table 1's choice rows, schedule_choice
    full = fixed_schedule_episodes(df)           # every other row and table: the fixed schedules
    df = primary_frame(full)
    t1 = table1(full, success_frame=df, auto=auto)
    if not full.height:
        return [t1, schedule_choice_table(auto)]
    for source, conds in source_conditions(full).items():
        if len(conds) > 1:
            p, t = conds[0]
            if source == "online":
                t1.notes.append(f"Several online conditions are loaded: the planning rows show each; the success rows "
                                f"and every other table use one condition, online ({p}, {t}).")
            else:
                t1.notes.append(f"Several conditions of plan source {source} are loaded: the planning rows show each; "
                                f"the success rows and every other table use one, "
                                f"{condition_label(source, p, t)}.")
    sources = plan_sources_of(df)
    if len([x for x in sources if x != "scripted"]) > 1:
        t1.notes.append(f"{len(sources)} plan sources are loaded: {', '.join(sources)}; every table lists each "
                        "(Table 2 once per plan source).")
    out = [t1]
    out += [table2(df, prov, seed=seed) for prov in sources]
    if df.filter(pl.col(SOURCE) == "scripted").height:
        out.append(table3(df))
    out += [discordance(df), failure_taxonomy(df), trajectory(df), seed_spread(df)]
    if df.filter(pl.col(SOURCE) == "scripted").height:
        out.append(paper_classes(df))
    if auto.height:
        out.append(schedule_choice_table(auto))
    return out
