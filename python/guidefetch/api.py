"""The Python API for research: describe an experiment, run it, get its records and tables as polars.

>>> import guidefetch as gf
>>> exp = gf.Experiment(scenes="home", seeds=2, gates=gf.GateConfig(tilt_max_deg=10.0))
>>> run = exp.run("runs/tilt10")                # resumable: run(..., resume=True) continues it
>>> run.records.select("episode_id", "success", "first_failed_gate", "lift.max_tilt_deg")
>>> run.tables()["table2_makespan_scripted"]
>>> gf.load_run("runs/tilt10").summary()

:class:`Experiment` is the episode set (scenes × seeds × provenance × schedules) and its
configuration (backend, :class:`~guidefetch.configs.GateConfig`,
:class:`~guidefetch.sim.control.controllers.ControllerConfig`, :class:`~guidefetch.configs.LLMConfig`, a
planner, stepping, perturbation scale); everything is validated when it is made. :meth:`Experiment.run`
runs every episode as one batch through the same runner as ``guidefetch reproduce`` (the CLI is a
thin wrapper over this module): each record is appended and fsynced the moment its episode ends, so
an interrupted run keeps every finished episode and ``run(out, resume=True)`` runs only the rest.

:class:`Run` is a run directory: ``records`` (one typed row per episode), ``raw_records()``,
``tables()`` (the paper's analysis tables), ``summary()``, ``analyze()`` (the files ``guidefetch
analyze`` writes). :func:`load_run` opens an existing one (or several together).
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import polars as pl

from guidefetch import _core
from guidefetch.configs import GateConfig, LLMConfig
from guidefetch.errors import ConfigError, RecordError, argument
from guidefetch.planners import (
    ONLINE,
    RESERVED_LABELS,
    SCRIPTED,
    LLMPlanner,
    Planner,
    PlannerLike,
    ScriptedPlanner,
    as_planner,
    check_label,
)
from guidefetch.runner.store import Episode, RecordStore, episode_list
from guidefetch.sim.backends.warp.settings import WarpSettings
from guidefetch.sim.control.controllers import ControllerConfig
from guidefetch.vocab import SCENES, SCHEDULE_REQUESTS, SCHEDULES

if TYPE_CHECKING:
    from guidefetch.analysis.load import LoadResult
    from guidefetch.analysis.report import AnalysisResult
    from guidefetch.analysis.tables import Table

__all__ = ["DEFAULT_RUNS_DIR", "Experiment", "Run", "load_run"]

#: where ``Experiment.run()`` without ``out`` puts a new run: ``runs/<date>-<time>-<config hash>``
#: under the current directory
DEFAULT_RUNS_DIR = Path("runs")
BACKENDS = ("cpu", "warp")


# ------------------------------------------------------------------------------------- arguments

def _scene_name(scene: Any, known: Sequence[str]) -> str:
    """The registered name of one ``scenes`` item: a scene name (a paper scene, or one registered by
    :meth:`guidefetch.Scene.from_files` in this process) or a :class:`guidefetch.Scene`."""
    from guidefetch.scenes.scene import Scene

    if isinstance(scene, Scene):
        return scene.name
    if isinstance(scene, str):
        if scene not in known:
            raise ConfigError(f"{argument('scenes')}: expected registered scene names ({', '.join(known)}; or a "
                              f"Scene from Scene.from_files), found {scene!r}")
        return scene
    raise ConfigError(f"{argument('scenes')}: expected scene names ({', '.join(known)}) or Scene objects, found "
                      f"{type(scene).__name__}")


def _names(value: Any, what: str) -> list[Any]:
    if isinstance(value, str):
        items: list[Any] = [v.strip() for v in value.split(",") if v.strip()]
    elif isinstance(value, Iterable):
        items = list(value)
    else:
        items = [value]
    if not items:
        raise ConfigError(f"{argument(what)}: expected at least one, found {value!r}")
    return list(dict.fromkeys(items))


def _seeds(value: Any) -> list[int]:
    from guidefetch.runner.store import check_seeds, parse_seeds

    what = argument("seeds")
    if isinstance(value, bool):
        raise ConfigError(f"{what}: expected a count, a range '3-7', a list '1,4,9' or a list of ints; found {value!r}")
    if isinstance(value, (int, str)):
        return parse_seeds(value, what)
    if isinstance(value, Iterable):
        seeds = list(value)
        if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
            raise ConfigError(f"{what}: expected a non-empty list of non-negative integers, found {value!r:.80}")
        return check_seeds(seeds, value, what)
    raise ConfigError(f"{what}: expected a count, a range '3-7', a list '1,4,9' or a list of ints; found {value!r}")


def _plan_sources(provenance: Any, planner: Any) -> tuple[list[str], Planner | None]:
    """The provenance labels in order, and the plan source of the ``online`` episodes (None: the
    LLM of the experiment's ``llm``)."""
    if provenance is None:
        if planner is None:
            labels = [SCRIPTED]
        else:
            labels = [as_planner(planner).label]   # a plain function without a label: ConfigError
    else:
        labels = _names(provenance, "provenance")
        for x in labels:
            check_label(x, argument("provenance"))
    others = [x for x in labels if x != SCRIPTED]
    if len(others) > 1:
        raise ConfigError(f"{argument('provenance')} {labels}: a run holds the scripted plans and at most one other "
                          f"plan source (records are keyed by scene, seed, provenance and schedule, and "
                          f"{' and '.join(map(repr, others))} "
                          "would both be 'online' episodes); run each as its own Experiment and compare their records")
    if not others:
        if planner is not None and not isinstance(planner, ScriptedPlanner):
            name = getattr(planner, "label", None) or getattr(planner, "__name__", type(planner).__name__)
            raise ConfigError(f"planner {name!r} is given but provenance {labels} names only 'scripted': "
                              "add the planner's label to provenance")
        return labels, None
    label = others[0]
    if planner is None:
        if label != ONLINE:
            raise ConfigError(f"{argument('provenance')} {label!r}: no planner with that label; expected 'scripted', "
                              f"'online' (the LLM of llm=...) or the label of a planner=... (a function "
                              "(PlanRequest) -> str or a Planner)")
        return labels, None
    if isinstance(planner, LLMPlanner):
        if label != ONLINE:
            raise ConfigError(f"planner LLMPlanner is labelled 'online', but provenance names {label!r}")
        return labels, planner
    if isinstance(planner, ScriptedPlanner):
        raise ConfigError(f"provenance {label!r}: ScriptedPlanner is the 'scripted' provenance; to run the scripted "
                          f"plans as a custom plan source wrap it: FunctionPlanner(ScriptedPlanner(), label={label!r})")
    if label in RESERVED_LABELS:
        raise ConfigError(f"provenance {label!r} is a built-in plan source; name your planner otherwise "
                          "(e.g. provenance='my-planner')")
    return labels, as_planner(planner, label=label)   # a Planner's own label must be this one


def _check_run_dir(path: Path, resume: bool) -> None:
    """``Experiment.run(out)``: a folder (new, or one that holds a run only with ``resume=True``);
    a file where the folder or one of its parents should be is refused, naming the argument."""
    from guidefetch.runner.store import check_folder

    what = argument("Experiment.run(out)")
    check_folder(path, what)
    if not resume and (path / "records.jsonl").exists():
        raise ConfigError(f"{what}: {path} already holds a run ({path / 'records.jsonl'}): pass "
                          f"{argument('resume=True')} to continue it, or choose a new {argument('out')}")


# ------------------------------------------------------------------------------------ experiment

class Experiment:
    """An episode set and its configuration, validated when it is made; :meth:`run` runs it.

    Parameters
    ----------
    scenes:
        Scene names: ``"home"``, ``"home,hospital"`` or ``["home", "hospital"]`` (default: all three).
    seeds:
        A count (``30`` → seeds 0..29), a range string ``"3-7"``, a list string ``"1,4,9"`` or a
        list of non-negative ints.
    schedules:
        ``"sequential"``, ``"parallel"`` or both (default both), and/or ``"auto"``: the planner
        chooses the schedule from a prompt that states the goal only; the scripted plans choose
        by the estimated makespan (:mod:`guidefetch.schedule_choice`). An ``auto`` episode's id ends
        in ``-auto``, its record's ``schedule`` is the chosen one and ``schedule_choice`` says how.
    provenance:
        Labels of the plan sources: ``"scripted"`` (the reference plans), ``"online"`` (the LLM of
        ``llm``) and/or the label of ``planner``; e.g. ``["scripted", "my-planner"]``. At most one
        besides ``scripted``. Default: ``"scripted"``, or the planner's label when one is given.
    planner:
        A plan source for the non-scripted episodes (:mod:`guidefetch.planners`): a function
        ``(PlanRequest) -> str`` (named by ``provenance``), a :class:`~guidefetch.planners.Planner`
        (with its own ``label``), or :class:`~guidefetch.planners.LLMPlanner`.
    backend:
        ``"cpu"`` (C MuJoCo) or ``"warp"`` (mujoco-warp on a CUDA GPU).
    gates:
        A :class:`GateConfig` or a dict of overrides (default: the paper's thresholds).
    controller:
        A :class:`ControllerConfig` (default: the paper's; ``gait`` chooses scripted or policy legs).
    llm:
        An :class:`LLMConfig` for ``"online"`` plans; default :meth:`LLMConfig.from_env` (the
        ``GUIDEFETCH_LLM_*`` environment, else the embedded model), as the CLI. Its ``templates``
        (instruction wordings) also word a custom planner's prompt.
    stepping:
        ``"event"`` (physics only in the manipulation windows), ``"jump"`` (as ``"event"``, with the
        kinematic ticks run by the core from one event to the next; CPU backend) or ``"full"``
        (every tick by physics, the reference; policy gaits need it). Default (``None``): ``"jump"``
        on the CPU backend, ``"event"`` on warp, ``"full"`` with a policy gait; records say which ran.
    perturbation_scale:
        Multiplies the paper's perturbation bounds (1 = the paper, 0 = unperturbed).
    replan:
        Repairs allowed per episode (0, the default, is the paper's protocol: a failed gate ends
        the episode). With ``K > 0`` a failed gate suspends its branch and the episode's plan source
        answers a repair request (docs/ARCHITECTURE.md, "Repairs").
    repair_align:
        What a repair's grasp aims at once re-staged: ``"observed"`` (default: a second look at the
        object) or ``"registered"`` (the registered pose, as the first grasp: a plain retry).
    threads:
        CPU backend threads (default: all cores).
    warp:
        The warp backend's solver, collider and buffer settings, a
        :class:`~guidefetch.sim.backends.warp.settings.WarpSettings` (default: its defaults, which
        its module explains); records carry them as ``config.solver``.
    """

    def __init__(self, scenes: str | Sequence[Any] = SCENES,
                 seeds: int | str | Iterable[int] = 30,
                 schedules: str | Sequence[str] = SCHEDULES,
                 provenance: str | Sequence[str] | None = None, *,
                 planner: PlannerLike | None = None,
                 backend: str = "cpu",
                 gates: GateConfig | Mapping[str, float] | None = None,
                 controller: ControllerConfig | None = None,
                 llm: LLMConfig | None = None,
                 stepping: str | None = None,
                 perturbation_scale: float = 1.0,
                 replan: int = 0,
                 repair_align: str = "observed",
                 threads: int | None = None,
                 warp: WarpSettings | None = None):
        from guidefetch.sim.backends.stepping import check_stepping, default_stepping
        from guidefetch.sim.model.perturb import scale_problem

        self._args = dict(scenes=scenes, seeds=seeds, schedules=schedules, provenance=provenance, planner=planner,
                          backend=backend, gates=gates, controller=controller, llm=llm, stepping=stepping,
                          perturbation_scale=perturbation_scale, replan=replan, repair_align=repair_align,
                          threads=threads, warp=warp)
        from guidefetch.scenes.scene import known_scenes

        known = list(known_scenes())
        self.scenes: tuple[str, ...] = tuple(_scene_name(s, known) for s in _names(scenes, "scenes"))
        from guidefetch.sim.control.reach import require_scene_reach

        require_scene_reach(self.scenes)     # file scenes: the checks that need the robot model (SceneError)
        self.seeds: tuple[int, ...] = tuple(_seeds(seeds))
        self.schedules: tuple[str, ...] = tuple(_names(schedules, "schedules"))
        bad = [s for s in self.schedules if s not in SCHEDULE_REQUESTS]
        if bad:
            raise ConfigError(f"{argument('schedules')}: expected some of {', '.join(SCHEDULE_REQUESTS)}, "
                              f"found {bad}")
        self.labels, self.planner = _plan_sources(provenance, planner)
        if backend not in BACKENDS:
            raise ConfigError(f"backend: expected one of {', '.join(BACKENDS)}, found {backend!r}")
        self.backend = backend
        if gates is None:
            gates = GateConfig()
        elif isinstance(gates, Mapping):
            gates = GateConfig.from_json(gates)
        elif not isinstance(gates, GateConfig):
            raise ConfigError(f"gates: expected a GateConfig or a dict of overrides, found {type(gates).__name__}")
        self.gates: GateConfig = gates
        if controller is None:
            controller = ControllerConfig()
        elif not isinstance(controller, ControllerConfig):
            raise ConfigError(f"controller: expected a ControllerConfig, found {type(controller).__name__}")
        self.controller: ControllerConfig = dataclasses.replace(controller)   # a validated copy
        if isinstance(self.planner, LLMPlanner):
            if llm is not None and llm != self.planner.config:
                raise ConfigError("llm and planner=LLMPlanner(...) name two LLM configurations; give one")
            llm = self.planner.config
        from guidefetch.llm.config import ClientConfig

        if llm is None:
            llm = LLMConfig.from_env()
        elif not isinstance(llm, ClientConfig):
            raise ConfigError(f"llm: expected an LLMConfig, found {type(llm).__name__}")
        self.llm: ClientConfig = llm
        if stepping is None:
            stepping = default_stepping(self.backend, self.controller.gait)
        self.stepping = check_stepping(stepping, self.controller.gait, self.backend)
        problem = scale_problem(perturbation_scale)
        if problem:
            raise ConfigError(argument("perturbation_scale") + problem.removeprefix("perturbation_scale"))
        self.perturbation_scale = float(perturbation_scale)
        from guidefetch.runner.repair import check_replan

        self.replan = check_replan(replan)
        from guidefetch.runner.repair import ObservationNoise

        self.repair_align = ObservationNoise(realign=repair_align).realign      # ConfigError naming it
        if threads is not None:
            if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
                raise ConfigError(f"{argument('threads')}: expected an integer >= 1 (or None: all cores), "
                                  f"found {threads!r}")
            if backend != "cpu":
                raise ConfigError(f"{argument('threads')}: only the cpu backend takes a thread count; "
                                  f"found backend {backend!r}")
        self.threads = threads
        if warp is not None:
            if not isinstance(warp, WarpSettings):
                raise ConfigError(f"{argument('warp')}: expected a WarpSettings, found {type(warp).__name__}")
            if backend != "warp":
                raise ConfigError(f"{argument('warp')}: only the warp backend takes warp settings; "
                                  f"found backend {backend!r}")
        self.warp = warp
        self.plan_source()     # a Planner's label, metadata and attempts are checked now, not at run time
        provs = [SCRIPTED if x == SCRIPTED else ONLINE for x in self.labels]
        custom = None if self.planner is None or isinstance(self.planner, LLMPlanner) else self.planner.label
        self.episodes: list[Episode] = episode_list(list(self.scenes), list(self.seeds), provs, list(self.schedules),
                                                    planner=custom)   # a custom planner's ids name its label

    # -- description -----------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.episodes)

    def replace(self, **changes: Any) -> Experiment:
        """A new experiment with some arguments changed, e.g. ``exp.replace(gates=GateConfig(hold_s=2.0))``."""
        unknown = sorted(set(changes) - set(self._args))
        if unknown:
            raise ConfigError(f"Experiment.replace: unknown argument(s) {unknown}; "
                              f"expected some of {sorted(self._args)}")
        return Experiment(**(self._args | changes))

    def plan_source(self) -> dict[str, Any]:
        """The run's ``config.llm`` (what the records name as their non-scripted plan source)."""
        from guidefetch.planners import plan_source

        if self.planner is None or isinstance(self.planner, LLMPlanner):
            return self.llm.plan_source()
        return plan_source(self.planner, self.llm.templates)

    def to_json(self) -> dict[str, Any]:
        """The experiment as a plain dict (the configuration its records carry, and the episode set)."""
        return {"scenes": list(self.scenes), "seeds": list(self.seeds), "schedules": list(self.schedules),
                "provenance": list(self.labels), "backend": self.backend, "gates": self.gates.to_json(),
                "controller": self.controller.to_json(), "llm": self.plan_source(), "stepping": self.stepping,
                "perturbation_scale": self.perturbation_scale, "episodes": len(self.episodes)} | (
                    {"replan": self.replan, "repair_align": self.repair_align} if self.replan else {})

    def __repr__(self) -> str:
        seeds = (f"{self.seeds[0]}..{self.seeds[-1]}"
                 if list(self.seeds) == list(range(self.seeds[0], self.seeds[-1] + 1)) and len(self.seeds) > 2
                 else ",".join(map(str, self.seeds)))
        parts = [f"scenes={','.join(self.scenes)}", f"seeds={seeds}", f"schedules={','.join(self.schedules)}",
                 f"provenance={','.join(self.labels)}", f"{len(self.episodes)} episodes", f"backend={self.backend!r}",
                 f"stepping={self.stepping!r}"]
        if self.gates.overrides():
            parts.append(f"gates={self.gates!r}")
        if self.controller != ControllerConfig():
            parts.append(f"controller={self.controller!r}")
        if self.planner is not None:
            parts.append(f"planner={self.planner!r}")
        elif ONLINE in self.labels:
            parts.append(f"llm={self.llm!r}")
        if self.perturbation_scale != 1.0:
            parts.append(f"perturbation_scale={self.perturbation_scale:g}")
        if self.replan:
            parts.append(f"replan={self.replan}")
        if self.repair_align != "observed":
            parts.append(f"repair_align={self.repair_align!r}")
        return f"Experiment({', '.join(parts)})"

    def default_out(self) -> Path:
        """A new run directory ``runs/<date>-<time>-<config hash>`` (``DEFAULT_RUNS_DIR``) that does not exist yet."""
        digest = hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:6]
        stem = f"{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}-{digest}"
        path, k = DEFAULT_RUNS_DIR / stem, 1
        while path.exists():
            k += 1
            path = DEFAULT_RUNS_DIR / f"{stem}-{k}"
        return path

    # -- running ---------------------------------------------------------------------------------
    def run(self, out: str | Path | None = None, *, resume: bool = False, progress: bool = True) -> Run:
        """Run every episode as one batch into ``out`` and return the :class:`Run`.

        ``out``: the run directory; default a new ``runs/<date>-<time>-<config hash>`` under the
        current directory (printed to stderr when ``progress``). A directory that already holds
        records is refused unless ``resume=True``, which runs only the missing episodes and refuses a
        run written with another backend or configuration. ``progress``: progress bars (plans,
        simulation). Records are written as episodes end: after an interruption (``KeyboardInterrupt``)
        every finished episode is on disk and ``run(out, resume=True)`` continues."""
        from guidefetch.runner.batch import run_batch

        path = Path(out) if out is not None else self.default_out()
        _check_run_dir(path, resume)
        if out is None and progress:
            print(f"guidefetch: run directory {path}", file=sys.stderr)
        kw = {"nthread": self.threads} if self.backend == "cpu" else {"settings": self.warp}
        try:
            batch = run_batch(self.episodes, path, backend=self.backend, resume=resume, llm_config=self.llm,
                              controller=self.controller, gate_overrides=self.gates.to_json(), progress=progress,
                              backend_kw=kw, perturbation_scale=self.perturbation_scale, stepping=self.stepping,
                              planner=self.planner, replan=self.replan, repair_align=self.repair_align)
        except KeyboardInterrupt:
            n = len(RecordStore(path).read()) if (path / "records.jsonl").is_file() else 0
            print(f"interrupted: {n} finished episode(s) are kept in {path}; "
                  f"Experiment.run({str(path)!r}, resume=True) runs the rest", file=sys.stderr)
            raise
        return Run([path], batch=batch)


# ------------------------------------------------------------------------------------------- run

_GATE_KEYS = tuple(json.loads(_core.gate_config_json()))
#: columns ``Run.records`` adds to the analysis frame (:mod:`guidefetch.analysis.load`, which has the
#: plan source, ``planner``)
EXTRA_COLUMNS: dict[str, pl.DataType] = {
    "planner_metadata": pl.Utf8(), "failed_action": pl.Utf8(), "hold_frames": pl.Int64(),
    "config.perturbation_scale": pl.Float64(), "config.stepping": pl.Utf8(), "config.controller.gait": pl.Utf8(),
    **{f"config.gates.{k}": pl.Float64() for k in _GATE_KEYS},
}
LEADING = ("episode_id", "scene", "seed", "planner", "provenance", "schedule", "success", "first_failed_gate",
           "makespan_s")


def _extras(rec: Mapping[str, Any]) -> dict[str, Any]:
    cfg = rec.get("config") or {}
    llm = cfg.get("llm") or {}
    gates = cfg.get("gates") or {}
    meta = llm.get("metadata") if isinstance(llm, Mapping) and llm.get("api") == "planner" else None
    row: dict[str, Any] = {
        "planner_metadata": None if meta is None else json.dumps(meta, sort_keys=True),
        "failed_action": rec.get("failed_action"), "hold_frames": rec.get("hold_frames"),
        "config.perturbation_scale": float(cfg.get("perturbation_scale", 1.0)),
        "config.stepping": cfg.get("stepping", "full"),   # absent: before stepping modes, it stepped in full
        "config.controller.gait": (cfg.get("controller") or {}).get("gait"),
    }
    for k in _GATE_KEYS:
        v = gates.get(k)
        row[f"config.gates.{k}"] = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
    for k, v in (rec.get("perturbation") or {}).items():
        if isinstance(v, float):
            row[f"perturbation.{k}"] = v
    return row


class Run:
    """A run directory (or several loaded together): its records, tables and summary.

    Made by :meth:`Experiment.run` or :func:`load_run`. ``path`` is the (first) run directory,
    ``paths`` all of them, ``batch`` the runner's statistics when this object ran it (episodes run
    and skipped, plan and simulation wall times; None when loaded)."""

    def __init__(self, paths: Sequence[str | Path], batch: dict[str, Any] | None = None):
        if not paths:
            raise RecordError("Run: expected at least one run directory")
        self.paths: tuple[Path, ...] = tuple(Path(p) for p in paths)
        self.batch = batch
        self._loaded: LoadResult | None = None
        self._records: pl.DataFrame | None = None
        self._tables: dict[int, list[Table]] = {}

    @property
    def path(self) -> Path:
        """The run directory (the first, when several were loaded together)."""
        p = self.paths[0]
        return p.parent if p.is_file() else p

    @property
    def manifest(self) -> dict[str, Any] | None:
        """The run's ``manifest.json`` (code version, backend, configuration, episode list), or None."""
        f = self.path / "manifest.json"
        return json.loads(f.read_text()) if f.is_file() else None

    def reload(self) -> Run:
        """Forget what was read (e.g. after a resume appended records); the next access reads again."""
        self._loaded, self._records, self._tables = None, None, {}
        return self

    def _load(self) -> LoadResult:
        if self._loaded is None:
            from guidefetch.analysis.load import load_runs

            self._loaded = load_runs(list(self.paths))
        return self._loaded

    def __len__(self) -> int:
        return self._load().frame.height

    def __repr__(self) -> str:
        where = str(self.path) if len(self.paths) == 1 else f"{len(self.paths)} runs"
        try:
            n = f"{len(self)} records"
        except RecordError:
            n = "no records"
        return f"Run({where!r}, {n})"

    # -- records ---------------------------------------------------------------------------------
    @property
    def records(self) -> pl.DataFrame:
        """One row per episode, typed columns (polars).

        First the episode and its outcome (``episode_id, scene, seed, planner, provenance, schedule,
        success, first_failed_gate, makespan_s``), then every column of the analysis frame with
        dotted names that follow the record's nesting (``terminal.b_grasp``, ``lift.peak_rise_m``,
        ``lift.max_tilt_deg``, ``paths_m.total``, ``segments_m.fetcher.start_pickup``,
        ``plan.validation.error_rules``, ``llm.model`` ...; :mod:`guidefetch.analysis.load`), then
        ``failed_action``, ``hold_frames``, the configuration (``config.gates.<threshold>``,
        ``config.perturbation_scale``, ``config.stepping``, ``config.controller.gait``), the seed's
        perturbation (``perturbation.friction``, ``perturbation.object_mass_kg`` ...), the planner's
        metadata as JSON, and where each row came from (``run``, ``source``, ``line``).
        ``planner`` is the plan source's label: ``scripted``, ``online`` (an LLM) or a custom planner's."""
        if self._records is None:
            frame = self._load().frame
            rows = []
            for src, line, rec in self._load().raw:
                rows.append({"source": src, "line": line, **_extras(rec)})
            pert = sorted({k for r in rows for k in r if k.startswith("perturbation.")})
            schema = {"source": pl.Utf8(), "line": pl.Int64(), **EXTRA_COLUMNS, **{k: pl.Float64() for k in pert}}
            extra = pl.DataFrame([{k: r.get(k) for k in schema} for r in rows], schema=schema, strict=True)
            df = frame.join(extra, on=["source", "line"], how="left")
            loc = ["run", "source", "line"]
            lead = [c for c in LEADING if c in df.columns]
            rest = [c for c in df.columns if c not in lead and c not in loc]
            self._records = df.select(*lead, *rest, *loc)
        return self._records

    def raw_records(self) -> list[dict[str, Any]]:
        """Every record as stored (dicts, in file order), with its plan, LLM attempts, actions, hold
        trace, mode transitions and full configuration."""
        return self._load().raw_records()

    # -- analysis --------------------------------------------------------------------------------
    def analysis_tables(self, seed: int | None = None) -> list[Table]:
        """The analysis tables as :class:`~guidefetch.analysis.tables.Table` objects (numbers,
        display text, caption, notes), in report order; ``seed``: of the bootstrap and sign-flip
        draws (default the analysis's fixed seed, as ``guidefetch analyze``)."""
        from guidefetch.analysis.config import DEFAULT_SEED
        from guidefetch.analysis.tables import all_tables

        s = DEFAULT_SEED if seed is None else seed
        if s not in self._tables:
            self._tables[s] = all_tables(self._load().frame, seed=s)
        return self._tables[s]

    def tables(self, seed: int | None = None) -> dict[str, pl.DataFrame]:
        """The paper's analysis tables as polars frames, by name (``table1_success``,
        ``table2_makespan_<plan source>``, ``table3_lift``, ``discordance``, ``failure_taxonomy``,
        ``trajectory``, ``seed_spread``, ``paper_classes``): the numbers ``guidefetch analyze``
        writes as CSV, keyed by plan source (their ``provenance`` column: ``scripted``, ``online``
        or a custom planner's label), and a last column ``notes`` with the table's notes (one per
        line, the same in every row; ``Table.with_notes``); ``.drop("notes")`` is the CSV's frame."""
        return {t.name: t.with_notes() for t in self.analysis_tables(seed)}

    def summary(self, by: Sequence[str] = ("planner", "scene", "schedule")) -> pl.DataFrame:
        """Success per group (default: planner, scene, schedule; episodes run with ``--schedules auto``
        are grouped apart, by chosen schedule, as ``auto: parallel`` etc.): ``episodes``, ``success``,
        ``success_rate`` with its Wilson 95 % interval (``ci_lo``, ``ci_hi``), ``plan_invalid`` and
        the mean ``makespan_s`` of the successful episodes. ``by`` may name any column of
        :attr:`records`, e.g. ``("config.gates.tilt_max_deg", "schedule")``."""
        from guidefetch.analysis.config import PROVENANCE_ORDER, SCENE_ORDER, SCHEDULE_ORDER
        from guidefetch.analysis.stats import wilson_interval
        from guidefetch.analysis.tables import rank_expr

        df = self.records
        by = list(by)
        auto = pl.col("schedule_choice.requested").is_not_null()
        if "schedule" in by and df.filter(auto).height:
            # episodes run with --schedules auto: their own groups, by chosen schedule ("auto: parallel")
            df = df.with_columns(pl.when(auto).then(pl.lit("auto: ") + pl.col("schedule"))
                                 .otherwise(pl.col("schedule")).alias("schedule"))
        missing = [c for c in by if c not in df.columns]
        if missing:
            raise ConfigError(f"summary(by=...): no column(s) {missing} in the records; expected names from "
                              f"Run.records.columns, e.g. {list(LEADING[:6])}")
        g = df.group_by(by).agg(
            pl.len().cast(pl.Int64).alias("episodes"), pl.col("success").sum().cast(pl.Int64).alias("success"),
            (pl.col("first_failed_gate") == "plan.invalid").sum().cast(pl.Int64).alias("plan_invalid"),
            pl.col("makespan_s").filter(pl.col("success")).mean().alias("makespan_s"))
        ci = [wilson_interval(k, n) for k, n in zip(g["success"].to_list(), g["episodes"].to_list())]
        g = g.with_columns((pl.col("success") / pl.col("episodes")).alias("success_rate"),
                           pl.Series("ci_lo", [c[0] for c in ci], pl.Float64),
                           pl.Series("ci_hi", [c[1] for c in ci], pl.Float64))
        order = {"scene": SCENE_ORDER, "schedule": SCHEDULE_ORDER, "provenance": PROVENANCE_ORDER,
                 "planner": PROVENANCE_ORDER}
        keys = [(rank_expr(c, order[c]) if c in order and df.schema[c] == pl.Utf8 else pl.col(c)) for c in by]
        return (g.sort([*keys, *by]) if by else g).select(*by, "episodes", "success", "success_rate", "ci_lo", "ci_hi",
                                                          "plan_invalid", "makespan_s")

    def summary_text(self) -> str:
        """A few lines: where the run is, and success per plan source and schedule."""
        s = self.summary(("planner", "schedule"))
        n, k = int(s["episodes"].sum()), int(s["success"].sum())
        where = str(self.path) if len(self.paths) == 1 else ", ".join(map(str, self.paths))
        lines = [f"{where}: {n} episodes, {k} succeeded ({100.0 * k / n:.1f}%)"]
        for r in s.iter_rows(named=True):
            mk = "—" if r["makespan_s"] is None or math.isnan(r["makespan_s"]) else f"{r['makespan_s']:.2f} s"
            inv = f", {r['plan_invalid']} plan-invalid" if r["plan_invalid"] else ""
            lines.append(f"  {r['planner']:<12} {r['schedule']:<10} {r['success']}/{r['episodes']} "
                         f"({100 * r['success_rate']:.1f}%; 95% CI [{100 * r['ci_lo']:.1f}, {100 * r['ci_hi']:.1f}])"
                         f"  mean makespan {mk}{inv}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary_text()

    def analyze(self, out: str | Path | None = None, *, seed: int | None = None, figures: bool = True,
                episodes: Sequence[str] = (), stills: bool = True) -> AnalysisResult:
        """Write the tables (Markdown, LaTeX, CSV) and figures, as ``guidefetch analyze``: to ``out``,
        default ``<run>/tables``. ``episodes``: also each of these episodes' lift/hold trace;
        ``stills``: the outcome stills (re-simulates one episode per outcome class)."""
        from guidefetch.analysis.config import DEFAULT_SEED
        from guidefetch.analysis.report import analyze
        from guidefetch.runner.store import check_folder

        if out is not None:
            check_folder(Path(out), argument("Run.analyze(out)"))
        return analyze(list(self.paths), out_dir=None if out is None else Path(out),
                       seed=DEFAULT_SEED if seed is None else seed, with_figures=figures,
                       episodes=list(episodes), stills=stills, loaded=self._load())


def load_run(path: str | Path | Sequence[str | Path]) -> Run:
    """The :class:`Run` of an existing run directory (or its ``records.jsonl``); a list of them loads
    them together (one frame; an episode key twice is an error). Raises ``RecordError`` when there
    are no records there."""
    paths = [path] if isinstance(path, (str, Path)) else list(path)
    run = Run(paths)
    run._load()   # fail now, naming the path, rather than on first use
    return run
