"""Figures of the analysis (matplotlib, Agg backend; each written as PNG and PDF).

From the records and the scenes' own geometry:

- ``layout_{scene}``: the registered layout (walls, furniture, pickup support, seat, stations
  labelled with their registry ids, starts) with each schedule's routes, one panel per schedule:
  the guider in blue, the fetcher's legs in purple, one line style per leg, arrows along them
  (the paper's Fig. 2).
- ``timelines_{source}``: per scene x schedule, each robot's branch states over mission time
  (navigate, move, stage, approach, close, lift, hold, carry; waiting in grey) from the records'
  mode transitions: the seed median of every phase, with the 10-90 % spread of its end.
- ``hold_traces``: object rise, tilt, grasp-reference distance and the share of episodes in
  bilateral contact over the lift and hold window (the records' ``hold_trace``), one column per
  scene: the median and the 10-90 % band across episodes, the gate thresholds dashed.
  ``hold_trace_{episode}`` draws single episodes (``guidefetch analyze --episode ID``).
- ``failures``: first failed gate, stacked by scene and schedule; "no failures in N episodes"
  when there are none.
- ``makespan_pairs_{source}``: per-seed sequential/parallel pairs (light), the medians (bold)
  and the median change in percent, per scene.
- ``outcome_{class}`` (``figures.outcome_stills``): a still at the end of the hold of one episode
  per outcome class, re-simulated from its record (the paper's Fig. 3).

``{source}`` is the plan source (``scripted``, ``online`` or a custom planner's label), the key of
every table (:mod:`.tables`).

Colours are colour-blind safe (Okabe-Ito) and the same in every figure: the guider blue, the
fetcher purple.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from guidefetch import _core, vocab  # noqa: E402
from guidefetch.analysis.config import SCHEDULE_ORDER  # noqa: E402
from guidefetch.analysis.load import plan_source_of  # noqa: E402
from guidefetch.analysis.tables import SOURCE, common_success_pairs, failure_cases, plan_sources_of, scenes_of  # noqa: E402
from guidefetch.errors import GuideFetchError, RegistryError  # noqa: E402

# Okabe-Ito (colour-blind safe)
GUIDER = "#0072B2"
FETCHER = "#CC79A7"
ROUTE_COLORS = {"guider": GUIDER, "fetcher": FETCHER}
FETCHER_LEG_STYLE = {"fetcher.start_final": (0, (5, 2)), "fetcher.final_pickup": (0, (1, 1.5)),
                     "fetcher.start_pickup": "-", "fetcher.pickup_final": (0, (6, 2, 1, 2))}
CATEGORICAL = ["#E69F00", "#56B4E9", "#009E73", "#F0E442", "#D55E00", "#000000", "#999999",
               "#8C510A", "#01665E", "#762A83"]
PHASE_COLORS = {"NAVIGATE": "#E69F00", "MOVE": "#E69F00", "CARRY": "#D55E00", "STAGE": "#F0E442",
                "APPROACH": "#56B4E9", "CLOSE": "#009E73", "LIFT": "#000000", "HOLD": "#999999",
                "IDLE": "#E8E8E8"}
PHASE_ORDER = ["NAVIGATE", "MOVE", "STAGE", "APPROACH", "CLOSE", "LIFT", "HOLD", "CARRY", "IDLE"]
SUPPORT_COLOR, SEAT_COLOR, WALL_COLOR, FURNITURE_COLOR = "#E69F00", "#009E73", "#4D4D4D", "#C8C8C8"


class FigureWarning(UserWarning):
    """A figure could not be drawn (no geometry, no renderer, no data of that kind)."""


def _save(fig, out_dir: Path, stem: str) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"]
    fig.savefig(paths[0], dpi=150, bbox_inches="tight")
    fig.savefig(paths[1], bbox_inches="tight")
    plt.close(fig)
    return paths


# --------------------------------------------------------------------------- makespans, failures
def makespan_pairs(df: pl.DataFrame, out_dir: Path) -> list[Path]:
    paths = []
    for prov in plan_sources_of(df):
        paths += _save(makespan_figure(df, prov), out_dir, f"makespan_pairs_{prov}")
    return paths


def makespan_figure(df: pl.DataFrame, prov: str):
    pairs = common_success_pairs(df, prov)
    scenes = scenes_of(df)
    fig, axes = plt.subplots(1, len(scenes), figsize=(3.2 * len(scenes), 3.4), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        p = pairs.filter(pl.col("scene") == scene)
        for a, b in zip(p["makespan_s_seq"], p["makespan_s_par"]):
            ax.plot([0, 1], [a, b], color="0.55", lw=0.7, alpha=0.35, marker="o", ms=2.5)
        if p.height:
            # Float64 columns: polars types median()/std() for every dtype, they return floats here
            ms, mp = float(cast(float, p["makespan_s_seq"].median())), float(cast(float, p["makespan_s_par"].median()))
            ax.plot([0, 1], [ms, mp], color="k", lw=2.4, marker="s", ms=5, label="median")
            # the seeds' spread, so that a panel whose seed lines coincide says so; the text sits in
            # the corner the median line leaves free
            sd = (float(cast("float | None", p["makespan_s_seq"].std()) or 0.0),
                  float(cast("float | None", p["makespan_s_par"].std()) or 0.0))
            right = mp <= ms
            ax.text(0.95 if right else 0.05, 0.95, f"median {100.0 * (mp - ms) / ms:+.1f} %\n"
                    f"seed SD {sd[0]:.2f} / {sd[1]:.2f} s", transform=ax.transAxes,
                    ha="right" if right else "left", va="top", fontsize=8,
                    bbox={"fc": "white", "ec": "0.8", "pad": 2})
        if not p.height:     # say so rather than draw an empty unit axis
            n_ok = df.filter((pl.col(SOURCE) == prov) & (pl.col("scene") == scene) & pl.col("success")).height
            ax.text(0.5, 0.5, f"no seed with both schedules successful\n({n_ok} successful episodes)",
                    transform=ax.transAxes, ha="center", va="center", fontsize=9)
            ax.set_yticks([])
        ax.set_xticks([0, 1], ["sequential", "parallel"])
        ax.set_xlim(-0.3, 1.3)
        ax.set_title(f"{scene} (n={p.height} pairs)")
        ax.set_ylabel("makespan [s]")
    fig.suptitle(f"Paired makespan, common successes ({prov})")
    fig.tight_layout()
    return fig


def gate_colors(gates: list[str]) -> dict[str, str]:
    """A distinct colour per gate id (stable: sorted order)."""
    return {g: CATEGORICAL[i % len(CATEGORICAL)] for i, g in enumerate(sorted(gates))}


def failure_bars(df: pl.DataFrame, out_dir: Path) -> list[Path]:
    return _save(failure_figure(df), out_dir, "failures")


def failure_figure(df: pl.DataFrame):
    cases = failure_cases(df)
    fig, ax = plt.subplots(figsize=(8.4, 3.4))
    groups = [(sc, sch) for sc in scenes_of(df) for sch in SCHEDULE_ORDER
              if df.filter((pl.col("scene") == sc) & (pl.col("schedule") == sch)).height]
    n_cases = df.select("scene", "schedule", "seed").unique().height
    if cases.height == 0:
        ax.text(0.5, 0.5, f"no failures in {df.height} episodes ({n_cases} scene-schedule-seed cases)",
                transform=ax.transAxes, ha="center", va="center", fontsize=11)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title("First failed gate")
        return fig
    gates = sorted(set(cases["gate"].to_list()))
    colors = gate_colors(gates)
    bottom = np.zeros(len(groups))
    for g in gates:
        counts = np.array([cases.filter((pl.col("gate") == g) & (pl.col("scene") == sc)
                                        & (pl.col("schedule") == sch)).height
                           for sc, sch in groups], float)
        ax.bar(range(len(groups)), counts, 0.7, bottom=bottom, color=colors[g], label=g, edgecolor="white", lw=0.5)
        bottom += counts
    ax.set_xticks(range(len(groups)), [f"{sc}\n{sch}" for sc, sch in groups], fontsize=8)
    ax.set_ylabel("failed cases")
    # the bar chart's default locator is an AutoLocator, a MaxNLocator (the stub types the base Locator)
    cast(MaxNLocator, ax.yaxis.get_major_locator()).set_params(integer=True)
    ax.set_title(f"First failed gate ({cases.height} of {n_cases} scene-schedule-seed cases failed)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- layouts with routes
def _geometry(scene: str) -> dict | None:
    try:
        geo = json.loads(_core.registry_json(scene)).get("geometry")
    except RegistryError as e:  # a scene this registry does not know (synthetic records, a scene file)
        warnings.warn(f"layout of {scene!r} skipped: {e}", FigureWarning, stacklevel=3)
        return None
    if not geo or not geo.get("routes"):
        warnings.warn(f"layout of {scene!r} skipped: the registry has no geometry.routes", FigureWarning, stacklevel=3)
        return None
    return geo


def _box(ax, b: dict, color: str, z: float = 1.0, alpha: float = 1.0):
    (cx, cy), (hx, hy) = b["center"][:2], b["half_size"][:2]
    ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fc=color, ec="none", zorder=z, alpha=alpha))


def _route_arrows(ax, pts: np.ndarray, color: str) -> None:
    """An arrow head at the middle of every segment longer than 1 m, and at the end."""
    for a, b in zip(pts[:-1], pts[1:]):
        if np.hypot(*(b - a)) > 1.0:
            m = a + 0.55 * (b - a)
            ax.annotate("", xy=m, xytext=a + 0.45 * (b - a), zorder=5,
                        arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.2, "mutation_scale": 11})
    ax.annotate("", xy=pts[-1], xytext=pts[-2], zorder=5,
                arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.2, "mutation_scale": 13})


# lateral offsets (m) so that a leg and its reverse stay apart
LEG_OFFSET_M = {"guider.start_final": 0.0, "fetcher.start_final": -0.09, "fetcher.final_pickup": 0.09,
                "fetcher.start_pickup": -0.09, "fetcher.pickup_final": 0.09}


def _offset(pts: np.ndarray, d: float) -> np.ndarray:
    """The polyline moved ``d`` to the left of its direction (vertex normals averaged)."""
    if d == 0.0 or len(pts) < 2:
        return pts
    seg = np.diff(pts, axis=0)
    n = np.stack([-seg[:, 1], seg[:, 0]], 1) / np.maximum(np.linalg.norm(seg, axis=1, keepdims=True), 1e-12)
    vn = np.vstack([n[:1], n[:-1] + n[1:], n[-1:]])
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)
    return pts + d * vn


def layout_figure(scene: str):
    """The layout of ``scene`` with one panel per schedule (module doc), or None without geometry.
    Every route line carries its route name as ``gid``."""
    geo = _geometry(scene)
    if geo is None:
        return None
    (x0, x1), (y0, y1) = geo["bounds"]["x"], geo["bounds"]["y"]
    wide = (x1 - x0) / max(y1 - y0, 1e-9) > 1.6
    fig, axes = plt.subplots(2 if wide else 1, 1 if wide else 2, figsize=(9.0, 7.6) if wide else (10.0, 5.4),
                             squeeze=False)
    axes = axes.ravel()
    handles: dict[str, Artist] = {}
    for ax, sch in zip(axes, SCHEDULE_ORDER):
        for ob in geo["obstacles"]:
            _box(ax, ob, WALL_COLOR if ob.get("kind") == "wall" else FURNITURE_COLOR, 1)
        _box(ax, geo["pickup"]["support"], SUPPORT_COLOR, 2)
        for b in geo["final"]["seat"]:
            _box(ax, b, SEAT_COLOR, 2)
        for key in ("pickup", "final"):
            st = geo[key]
            box = st["support"] if key == "pickup" else st["seat"][0]
            cx, cy = box["center"][:2]
            dy = -1 if cy > 0.5 * (y0 + y1) else 1      # label toward the room's middle, clear of the title
            ax.annotate(st["station"], (cx, cy), xytext=(0, 14 * dy), textcoords="offset points", ha="center",
                        va="bottom" if dy > 0 else "top", fontsize=8, zorder=6,
                        bbox={"fc": "white", "ec": "0.6", "pad": 1.5, "alpha": 0.9})
        robots = ("fetcher",) if sch == "sequential" else vocab.ROBOTS
        for r in robots:
            s = geo["starts"][r]
            h = ax.plot(s["x"], s["y"], "o" if r == "guider" else "s", color=ROUTE_COLORS[r], ms=8, mec="k",
                        zorder=7, gid=f"start.{r}")[0]
            handles[f"{r} start"] = h
        for name in geo["schedule_routes"][sch]:
            pts = _offset(np.array(geo["routes"][name]["waypoints"], float)[:, :2], LEG_OFFSET_M.get(name, 0.0))
            robot = name.split(".", 1)[0]
            color = ROUTE_COLORS[robot]
            style = "-" if robot == "guider" else FETCHER_LEG_STYLE.get(name, "-")
            h = ax.plot(pts[:, 0], pts[:, 1], color=color, ls=style, lw=2.0, zorder=4, gid=name,
                        label=f"{name} ({geo['routes'][name]['length_m']:.1f} m)")[0]
            handles.setdefault(name, Line2D([], [], color=color, ls=style, lw=2.0, label=name))
            _route_arrows(ax, pts, color)
        note = " (guider parked)" if sch == "sequential" else ""
        ax.set_title(f"{sch}{note}: {geo['totals_m'][sch]:.1f} m of routes", fontsize=10)
        ax.set_xlim(x0 - 0.3, x1 + 0.3)
        ax.set_ylim(y0 - 0.3, y1 + 0.3)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    handles["pickup support"] = Patch(color=SUPPORT_COLOR, label="pickup support")
    handles["seat"] = Patch(color=SEAT_COLOR, label="seat (final station)")
    handles["walls"] = Patch(color=WALL_COLOR, label="walls")
    handles["furniture"] = Patch(color=FURNITURE_COLOR, label="furniture")
    fig.suptitle(f"{scene}: registered layout and routes", fontsize=12)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=4, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    return fig


def layouts(df: pl.DataFrame, out_dir: Path) -> list[Path]:
    paths = []
    for scene in scenes_of(df):
        fig = layout_figure(scene)
        if fig is not None:
            paths += _save(fig, out_dir, f"layout_{scene}")
    return paths


# --------------------------------------------------------------------------- mission timelines
def phases(rec: dict) -> dict[str, list[tuple[str, float, float]]]:
    """Per robot, ``[(mode, start_s, end_s)]`` from the record's mode transitions (the last phase
    ends at the episode's end); PARKED and DONE are left out, IDLE kept (waiting)."""
    end = rec.get("sim_time_s") or 0.0
    out: dict[str, list[tuple[str, float, float]]] = {"guider": [], "fetcher": []}
    for robot in out:
        ts = [t for t in rec.get("mode_transitions") or [] if t["robot"] == robot]
        for a, b in zip(ts, ts[1:] + [None]):
            t1 = b["time_s"] if b is not None else end
            if a["mode"] not in ("PARKED", "DONE") and t1 > a["time_s"]:
                out[robot].append((a["mode"], float(a["time_s"]), float(t1)))
    return out


def timeline_stats(recs: list[dict]) -> dict[str, list[dict]]:
    """Per robot, the median phase sequence of ``recs``: the most common sequence of modes, and
    over the episodes that have it each phase's median start and end and the 10/90 % of its end."""
    out: dict[str, list[dict]] = {}
    for robot in vocab.ROBOTS:
        seqs = [tuple(m for m, _, _ in phases(r)[robot]) for r in recs]
        if not seqs or not any(seqs):
            out[robot] = []
            continue
        modal = max(set(seqs), key=lambda s: (seqs.count(s), len(s)))
        same = [phases(r)[robot] for r, s in zip(recs, seqs) if s == modal]
        rows = []
        for i, mode in enumerate(modal):
            t0 = np.array([p[i][1] for p in same])
            t1 = np.array([p[i][2] for p in same])
            rows.append({"mode": mode, "start_s": float(np.median(t0)), "end_s": float(np.median(t1)),
                         "end_p10_s": float(np.percentile(t1, 10)), "end_p90_s": float(np.percentile(t1, 90)),
                         "n": len(same)})
        out[robot] = rows
    return out


def timelines(records: list[dict], out_dir: Path) -> list[Path]:
    paths = []
    sim = [r for r in records if r.get("mode_transitions")]
    for prov in sorted({plan_source_of(r) for r in sim}):
        paths += _save(timeline_figure(sim, prov), out_dir, f"timelines_{prov}")
    return paths


def timeline_figure(records: list[dict], prov: str):
    """Timelines of the simulated records of the plan source ``prov`` (module doc)."""
    mine = [r for r in records if r.get("mode_transitions") and plan_source_of(r) == prov]
    scenes = [s for s in vocab.SCENES if any(r["scene"] == s for r in mine)]
    scenes += sorted({r["scene"] for r in mine} - set(scenes))
    fig, axes = plt.subplots(len(scenes), 2, figsize=(11.0, 1.9 * len(scenes) + 0.9), squeeze=False,
                             sharex="row")
    seen: set[str] = set()
    for i, scene in enumerate(scenes):
        for j, sch in enumerate(SCHEDULE_ORDER):
            ax = axes[i, j]
            recs = [r for r in mine if r["scene"] == scene and r["schedule"] == sch]
            ok = [r for r in recs if r.get("success")] or recs
            st = timeline_stats(ok)
            for row, robot in enumerate(("fetcher", "guider")):
                for ph in st[robot]:
                    ax.barh(row, ph["end_s"] - ph["start_s"], left=ph["start_s"], height=0.6,
                            color=PHASE_COLORS.get(ph["mode"], "#777777"), edgecolor=ROUTE_COLORS[robot], lw=0.8)
                    seen.add(ph["mode"])
                    if ph["end_p90_s"] - ph["end_p10_s"] > 0.2:
                        ax.plot([ph["end_p10_s"], ph["end_p90_s"]], [row + 0.38] * 2, color="k", lw=0.8)
            ax.set_yticks([0, 1], ["fetcher", "guider"])
            for lab, robot in zip(ax.get_yticklabels(), ("fetcher", "guider")):
                lab.set_color(ROUTE_COLORS[robot])
            ends = [p["end_s"] for robot in st for p in st[robot]]
            span = f", median end {max(ends):.0f} s" if ends else ""
            ax.set_title(f"{scene} / {sch} (n={len(ok)}{span})", fontsize=9)
            ax.set_ylim(-0.6, 1.7)
            ax.set_xlim(left=0.0)
            if i == len(scenes) - 1:
                ax.set_xlabel("mission time [s]")
    by_color: dict[str, list[str]] = {}
    for m in PHASE_ORDER:
        if m in seen:
            by_color.setdefault(PHASE_COLORS[m], []).append(m.lower())
    handles: list[Artist] = [Patch(color=c, label=" / ".join(ms)) for c, ms in by_color.items()]
    handles.append(Line2D([], [], color="k", lw=0.8, label="10-90 % of phase end"))
    fig.suptitle(f"Mission timelines, seed medians ({prov})", fontsize=12)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    return fig


# --------------------------------------------------------------------------- hold traces
TRACE_PANELS = (("rise_m", "object rise [mm]", 1e3), ("tilt_deg", "tilt [deg]", 1.0),
                ("grasp_ref_distance_m", "grasp-reference distance [mm]", 1e3),
                ("bilateral_contact", "in bilateral contact", 1.0))


def _trace_arrays(rec: dict) -> dict[str, np.ndarray] | None:
    tr = rec.get("hold_trace")
    if not tr or not tr.get("t_s"):
        return None
    t = np.asarray(tr["t_s"], float)
    out = {"t": t - t[0]}
    for k, _, _ in TRACE_PANELS:
        out[k] = np.asarray(tr[k], float)
    return out


def _thresholds(rec: dict) -> dict[str, list[tuple[float, str]]]:
    g = (rec.get("config") or {}).get("gates") or {}
    th: dict[str, list[tuple[float, str]]] = {"rise_m": [], "tilt_deg": [], "grasp_ref_distance_m": [],
                                              "bilateral_contact": []}
    if "lift_min_m" in g:
        th["rise_m"].append((g["lift_min_m"] * 1e3, "lift min"))
    if "retained_rise_min_m" in g:
        th["rise_m"].append((g["retained_rise_min_m"] * 1e3, "retained min"))
    if "tilt_max_deg" in g:
        th["tilt_deg"].append((g["tilt_max_deg"], "tilt max"))
    if "grasp_ref_distance_max_m" in g:
        th["grasp_ref_distance_m"].append((g["grasp_ref_distance_max_m"] * 1e3, "bound"))
    if "hold_contact_fraction_min" in g:
        th["bilateral_contact"].append((g["hold_contact_fraction_min"], "fraction min"))
    return th


def _hold_start(rec: dict) -> float | None:
    """Seconds from the first LIFT frame to the start of HOLD (None if it never held)."""
    ts = [t for t in rec.get("mode_transitions") or [] if t["robot"] == "fetcher"]
    lift = next((t["time_s"] for t in ts if t["mode"] == "LIFT"), None)
    hold = next((t["time_s"] for t in ts if t["mode"] == "HOLD"), None)
    return None if lift is None or hold is None else hold - lift


def hold_traces(records: list[dict], out_dir: Path, episodes: list[str] | None = None) -> list[Path]:
    """The band figure over all traced records, and one figure per id in ``episodes``."""
    traced = [r for r in records if _trace_arrays(r) is not None]
    if not traced:
        warnings.warn("hold traces skipped: no record carries a hold_trace (written before traces existed?)",
                      FigureWarning, stacklevel=2)
        return []
    paths = _save(hold_trace_figure(traced), out_dir, "hold_traces")
    by_id = {r["episode_id"]: r for r in records}
    for eid in episodes or []:
        r = by_id.get(eid)
        a = _trace_arrays(r) if r is not None else None
        if r is None or a is None:
            warnings.warn(f"hold trace of {eid!r} skipped: {'no such episode' if r is None else 'no hold_trace'}",
                          FigureWarning, stacklevel=2)
            continue
        fig, axes1 = plt.subplots(len(TRACE_PANELS), 1, figsize=(5.2, 7.6), sharex=True)
        for ax, (key, label, scale) in zip(axes1, TRACE_PANELS):
            ax.plot(a["t"], a[key] * scale, color=FETCHER, lw=1.4)
            for v, _name in _thresholds(r)[key]:
                ax.axhline(v, color="k", ls="--", lw=0.8)
            ax.set_ylabel(label, fontsize=8)
        axes1[-1].set_xlabel("time since lift start [s]")
        verdict = "success" if r.get("success") else f"failed: {r.get('first_failed_gate')}"
        fig.suptitle(f"{eid} ({verdict})", fontsize=10)
        fig.tight_layout()
        paths += _save(fig, out_dir, f"hold_trace_{eid}")
    return paths


def hold_trace_figure(records: list[dict]):
    """The band figure over the records that carry a hold trace (module doc)."""
    traced = [r for r in records if _trace_arrays(r) is not None]
    scenes = [s for s in vocab.SCENES if any(r["scene"] == s for r in traced)]
    scenes += sorted({r["scene"] for r in traced} - set(scenes))
    fig, axes = plt.subplots(len(TRACE_PANELS), len(scenes), figsize=(3.6 * len(scenes), 8.4), squeeze=False,
                             sharex=True)
    for j, scene in enumerate(scenes):
        recs = [r for r in traced if r["scene"] == scene]
        arrs = [a for a in (_trace_arrays(r) for r in recs) if a is not None]
        n = max(len(a["t"]) for a in arrs)
        grid = next(a["t"] for a in arrs if len(a["t"]) == n)

        def padded(key, scale, arrs=arrs, n=n):   # episodes that ended early (a failed lift) are NaN after their end
            Y = np.full((len(arrs), n), np.nan)
            for k, a in enumerate(arrs):
                Y[k, :len(a[key])] = a[key] * scale
            return Y
        hs = [h for h in (_hold_start(r) for r in recs) if h is not None]
        for i, (key, label, scale) in enumerate(TRACE_PANELS):
            ax = axes[i, j]
            Y = padded(key, scale)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN columns past every end
                if key == "bilateral_contact":
                    ax.plot(grid, np.nanmean(Y, 0), color=FETCHER, lw=1.6)
                    ax.set_ylim(-0.05, 1.05)
                else:
                    ax.fill_between(grid, np.nanpercentile(Y, 10, 0), np.nanpercentile(Y, 90, 0), color=FETCHER,
                                    alpha=0.25, lw=0)
                    ax.plot(grid, np.nanmedian(Y, 0), color=FETCHER, lw=1.6)
            for v, name in _thresholds(recs[0])[key]:
                ax.axhline(v, color="k", ls="--", lw=0.8)
                ax.text(grid[-1] if len(grid) else 0, v, f" {name}", fontsize=7, va="bottom", ha="right")
                lo, hi = ax.get_ylim()
                ax.set_ylim(lo, max(hi, v + 0.1 * (hi - lo)))     # room for the label above the line
            if hs:
                ax.axvline(float(np.median(hs)), color="0.5", lw=0.8, ls=":")
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            if i == 0:
                ax.set_title(f"{scene} (n={len(recs)})", fontsize=10)
            if i == len(TRACE_PANELS) - 1:
                ax.set_xlabel("time since lift start [s]")
    handles = [Line2D([], [], color=FETCHER, lw=1.6, label="median (contact: share of episodes)"),
               Patch(color=FETCHER, alpha=0.25, label="10-90 % across episodes"),
               Line2D([], [], color="k", ls="--", lw=0.8, label="gate threshold"),
               Line2D([], [], color="0.5", ls=":", lw=0.8, label="hold starts (median)")]
    fig.suptitle("Lift and hold: what the gates read", fontsize=12)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    return fig


# --------------------------------------------------------------------------- outcome stills
def outcome_class(rec: dict) -> str | None:
    """The record's outcome class among episodes that lifted: ``verified_retention`` (success),
    else its first failed gate; None for episodes that never lifted. (A still needs the hold:
    classes that ended in the lift are skipped with a note by ``outcome_stills``.)"""
    if not rec.get("lift"):
        return None
    return "verified_retention" if rec.get("success") else str(rec.get("first_failed_gate"))


def outcome_stills(records: list[dict], out_dir: Path, size: tuple[int, int] = (640, 480)) -> list[Path]:
    """One still per outcome class present (first episode id of each), at the end of its hold,
    rendered offscreen; skipped with a FigureWarning where no offscreen renderer can be made (no
    OpenGL: a property of the machine), and per record where the record cannot be re-run (a
    project error or a missing field: synthetic records, another schema). Any other error fails."""
    classes: dict[str, dict] = {}
    for r in sorted(records, key=lambda r: r["episode_id"]):
        c = outcome_class(r)
        if c is not None and c not in classes and r["plan"].get("normalized") is not None:
            classes[c] = r
    if not classes:
        return []
    from guidefetch.diagnostics.pictures import hold_end_still, offscreen_renderer_problem

    problem = offscreen_renderer_problem()
    if problem:
        warnings.warn(f"outcome stills skipped: no offscreen renderer ({problem})", FigureWarning, stacklevel=2)
        return []
    paths = []
    for c, r in classes.items():
        try:
            img, info = hold_end_still(r, width=size[0], height=size[1])
        except (GuideFetchError, KeyError, ValueError) as e:  # a record this code cannot re-run
            warnings.warn(f"outcome still {c} ({r['episode_id']}) skipped: {type(e).__name__}: {e}",
                          FigureWarning, stacklevel=2)
            continue
        fig, ax = plt.subplots(figsize=(size[0] / 100, size[1] / 100 + 0.5))
        ax.imshow(img)
        ax.set_axis_off()
        lift = r.get("lift") or {}
        ax.set_title(f"{c.replace('verified_retention', 'verified retention')}: {r['episode_id']}\n"
                     f"t = {info['time_s']:.2f} s, "
                     f"rise {1e3 * (lift.get('retained_rise_m') or float('nan')):.1f} mm, "
                     f"tilt {lift.get('max_tilt_deg') or float('nan'):.1f} deg", fontsize=8)
        paths += _save(fig, out_dir, f"outcome_{c.replace('.', '_')}")
    return paths


# --------------------------------------------------------------------------- all
def all_figures(df: pl.DataFrame, out_dir: Path, records: list[dict] | None = None,
                episodes: list[str] | None = None, stills: bool = True) -> list[Path]:
    """Every figure the records (and scene geometry) suffice for; with ``records`` (the raw run
    records) also the timelines, hold traces and, with ``stills``, the outcome stills. The
    per-schedule figures show the episodes of a fixed schedule; those run with ``--schedules auto``
    are in the tables (and in the hold-trace figures, which take every traced record)."""
    from guidefetch.analysis.load import fixed_schedule_episodes

    df = fixed_schedule_episodes(df)
    fixed = [r for r in records or [] if r.get("schedule_choice") is None]
    paths = (makespan_pairs(df, out_dir) + failure_bars(df, out_dir) + layouts(df, out_dir)) if df.height else []
    if records:
        paths += (timelines(fixed, out_dir) if fixed else []) + hold_traces(records, out_dir, episodes)
        if stills and fixed:
            paths += outcome_stills(fixed, out_dir)
    return paths
