"""Figures of the analysis (matplotlib, Agg backend; each written as PNG and PDF).

- ``makespan_pairs_{provenance}``: paired makespan per scene (one line per common-success pair).
- ``failures``: failed cases by first failed gate and schedule (the failure taxonomy).
- ``routes_{scene}``: registered route waypoints from ``_core.registry_json(scene)["geometry"]["routes"]``;
  skipped with a warning while the registry has no geometry.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import polars as pl  # noqa: E402

from guidefetch.analysis.config import SCHEDULE_ORDER  # noqa: E402
from guidefetch.analysis.tables import common_success_pairs, failure_cases, provenances_of, scenes_of  # noqa: E402

ROUTE_COLORS = {"guider": "tab:blue", "fetcher": "tab:purple"}


class FigureWarning(UserWarning):
    """A figure could not be drawn (e.g. no route geometry in the registry yet)."""


def _save(fig, out_dir: Path, stem: str) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"]
    fig.savefig(paths[0], dpi=150, bbox_inches="tight")
    fig.savefig(paths[1], bbox_inches="tight")
    plt.close(fig)
    return paths


def makespan_pairs(df: pl.DataFrame, out_dir: Path) -> list[Path]:
    paths = []
    for prov in provenances_of(df):
        pairs = common_success_pairs(df, prov)
        scenes = scenes_of(df)
        fig, axes = plt.subplots(1, len(scenes), figsize=(3.2 * len(scenes), 3.2), squeeze=False)
        for ax, scene in zip(axes[0], scenes):
            p = pairs.filter(pl.col("scene") == scene)
            for a, b in zip(p["makespan_s_seq"], p["makespan_s_par"]):
                ax.plot([0, 1], [a, b], color="0.6", lw=0.8, marker="o", ms=3)
            if p.height:
                ax.plot([0, 1], [p["makespan_s_seq"].mean(), p["makespan_s_par"].mean()], color="k", lw=2,
                        marker="s", label="mean")
            ax.set_xticks([0, 1], ["sequential", "parallel"])
            ax.set_xlim(-0.3, 1.3)
            ax.set_title(f"{scene} (n={p.height})")
            ax.set_ylabel("makespan [s]")
        fig.suptitle(f"Paired makespan, common successes ({prov})")
        fig.tight_layout()
        paths += _save(fig, out_dir, f"makespan_pairs_{prov}")
    return paths


def failure_bars(df: pl.DataFrame, out_dir: Path) -> list[Path]:
    cases = failure_cases(df)
    gates = (cases.group_by("gate").len().sort(["len", "gate"], descending=[True, False])["gate"].to_list())
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    width = 0.38
    for j, sch in enumerate(SCHEDULE_ORDER):
        counts = [cases.filter((pl.col("gate") == g) & (pl.col("schedule") == sch)).height for g in gates]
        ax.bar([i + (j - 0.5) * width for i in range(len(gates))], counts, width, label=sch)
    ax.set_xticks(range(len(gates)), gates, rotation=20, ha="right")
    ax.set_ylabel("failed cases")
    ax.set_title("First failed gate (each scene–schedule–seed once)")
    ax.legend()
    fig.tight_layout()
    return _save(fig, out_dir, "failures")


def _points(wps) -> list[tuple[float, float]]:
    out = []
    for w in wps:
        if isinstance(w, dict):
            out.append((float(w["x"]), float(w["y"])))
        else:
            out.append((float(w[0]), float(w[1])))
    return out


def _routes(scene: str) -> dict[str, list[tuple[float, float]]] | None:
    try:
        from guidefetch import _core

        reg = json.loads(_core.registry_json(scene))
    except (ImportError, AttributeError) as e:
        warnings.warn(f"route map of {scene!r} skipped: registry unavailable ({e})", FigureWarning, stacklevel=3)
        return None
    except Exception as e:  # a scene the registry does not know (e.g. synthetic)
        warnings.warn(f"route map of {scene!r} skipped: {e}", FigureWarning, stacklevel=3)
        return None
    routes = (reg.get("geometry") or {}).get("routes")
    if not routes:
        warnings.warn(f"route map of {scene!r} skipped: registry has no geometry.routes yet",
                      FigureWarning, stacklevel=3)
        return None
    try:
        if isinstance(routes, dict):
            return {k: _points(v["waypoints"] if isinstance(v, dict) else v) for k, v in routes.items()}
        return {r.get("id") or r.get("name"): _points(r["waypoints"]) for r in routes}
    except (KeyError, TypeError, ValueError, IndexError) as e:
        warnings.warn(f"route map of {scene!r} skipped: unrecognized geometry.routes layout ({e!r})",
                      FigureWarning, stacklevel=3)
        return None


def route_maps(df: pl.DataFrame, out_dir: Path) -> list[Path]:
    paths = []
    for scene in scenes_of(df):
        routes = _routes(scene)
        if routes is None:
            continue
        fig, ax = plt.subplots(figsize=(4.8, 4.8))
        for name, pts in routes.items():
            xs, ys = zip(*pts)
            color = ROUTE_COLORS.get(str(name).split(".")[0], "0.3")
            ax.plot(xs, ys, "-", color=color, lw=1.5, label=name)
            ax.annotate("", xy=pts[-1], xytext=pts[-2] if len(pts) > 1 else pts[-1],
                        arrowprops={"arrowstyle": "->", "color": color})
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{scene}: registered routes")
        ax.legend(fontsize=7)
        paths += _save(fig, out_dir, f"routes_{scene}")
    return paths


def all_figures(df: pl.DataFrame, out_dir: Path) -> list[Path]:
    return makespan_pairs(df, out_dir) + failure_bars(df, out_dir) + route_maps(df, out_dir)
