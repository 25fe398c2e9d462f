"""Batch runner: episode list → plans → one batched launch → run records.

All episodes of a run (every scene and condition) are worlds of ONE batch. Plans are
instantiated before the batch starts (scripted through the same parser and validator as online
output; online through ``guidefetch.llm``). Plan-invalid episodes are recorded at once with
``first_failed_gate = "plan.invalid"`` and count in every denominator; they are not simulated.

The hot loop is ``snapshot = backend.tick(commands); commands = executor.step(snapshot)``;
a world's record is appended (fsynced) the moment its episode ends, so an interrupted run keeps
everything finished and ``--resume`` reruns only what is missing.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from guidefetch import _core
from guidefetch.errors import ConfigError, PlanValidationError, argument
from guidefetch.plans import PlanOutcome, validated_plan
from guidefetch.runner.store import Episode, RecordStore, code_version, try_lock_exclusive, write_json_atomic
from guidefetch.sim.backends import make_backend
from guidefetch.sim.control.controllers import ControllerConfig
from guidefetch.sim.model import constants
from guidefetch.sim.model.world import WorldSpec

if TYPE_CHECKING:
    from guidefetch.sim.backends.base import Backend

SCHEMA_VERSION = 1


def registry_ids(scene: str) -> dict[str, str]:
    reg = json.loads(_core.registry_json(scene))
    st = {s["kind"]: s["id"] for s in reg["stations"]}
    return {"pickup": st["pickup"], "final": st["final"], "object": reg["objects"][0]["id"]}


def scripted_plans(episodes: list[Episode], controller: ControllerConfig | None = None,
                   gates: dict | None = None) -> dict[tuple, PlanOutcome]:
    """The scripted reference plans. An ``auto`` episode gets the scripted plan of the schedule of
    smaller estimated makespan under ``controller`` and ``gates`` (the run's;
    :mod:`guidefetch.schedule_choice`), and its schedule is read back from that plan by the
    validator, as an online answer's is."""
    from guidefetch.schedule_choice import complete_choice, scripted_auto_plan
    from guidefetch.vocab import AUTO

    out = {}
    for e in episodes:
        if e.schedule == AUTO:
            raw = scripted_auto_plan(e.scene, controller, gates)[0]
        else:
            raw = _core.scripted_plan_json(e.scene, e.schedule)
        p = validated_plan(raw, e.scene, e.schedule)
        if not p.accepted:   # the scripted reference must pass the same validator
            raise PlanValidationError(f"scripted plan for {e.scene}/{e.schedule} rejected", p.errors)
        out[e.key] = complete_choice(p, e.scene, controller, gates)
    return out


def online_plans(episodes: list[Episode], llm_config, progress: bool = True) -> dict[tuple, PlanOutcome]:
    """Fresh online plans (no fallback, no replay), all instantiated before the batch starts.
    ``llm_config``: a ``ClientConfig`` (e.g. ``guidefetch.LLMConfig``) or a dict of its fields."""
    from guidefetch.llm.online import instantiate_online_plans

    if not episodes:
        return {}
    outcomes = instantiate_online_plans([(e.scene, e.seed, e.schedule) for e in episodes], llm_config or {},
                                        progress=progress)
    return {e.key: o for e, o in zip(episodes, outcomes)}


def episode_record(e: Episode, plan: PlanOutcome, result: dict | None, perturbation: dict, config: dict,
                   backend: str, wall_s: float, version: str, alignment: dict | None = None,
                   repairs: list[dict] | None = None) -> dict:
    """One episode's run record (``result``: the executor's, None if it never ran), checked
    against the record schema by the core, as a typed record (``_core.check_record``)."""
    plan_sec, llm_sec = plan.record_sections()      # each text once, capped (plans.MAX_TEXT_BYTES)
    rec = {
        "schema_version": SCHEMA_VERSION, "episode_id": e.id, "scene": e.scene, "seed": e.seed,
        "provenance": e.provenance, "schedule": e.schedule, "backend": backend,
        "plan": plan_sec,
        "llm": llm_sec, "perturbation": perturbation, "config": config,
        "timings": {"wall_s": wall_s, "plan_s": plan.plan_s}, "code_version": version,
    }
    if plan.schedule_choice is not None:   # an auto episode: its record's schedule is the chosen one
        rec["schedule"] = plan.schedule_choice["chosen"]
        rec["schedule_choice"] = dict(plan.schedule_choice)
    if result is None:   # plan-invalid: never simulated, still a failure in every denominator
        rec |= {"actions": [],
                "terminal": {k: False
                             for k in ("b_visit", "b_pickup", "b_grasp", "b_lift", "b_retain", "b_delivery")},
                "success": False, "first_failed_gate": "plan.invalid", "failed_checks": ["plan.invalid"],
                "makespan_s": None, "sim_time_s": 0.0, "lift": None,
                "paths_m": {"guider": None, "fetcher": 0.0, "total": 0.0},
                "segments_m": {name: None for name in _core.ROUTES}}
    else:
        for k in ("actions", "terminal", "success", "first_failed_gate", "failed_checks", "makespan_s",
                  "sim_time_s", "lift", "paths_m", "segments_m", "failed_action", "hold_frames",
                  "mode_transitions"):
            rec[k] = result.get(k)
        if result.get("hold_trace") is not None:
            rec["hold_trace"] = result["hold_trace"]
        if alignment is not None:
            rec["alignment"] = alignment
    if repairs:                 # replanning: every repair of the episode (absent where none was asked)
        rec["repairs"] = repairs
    return _core.check_record(rec)


def alignment_record(be: Backend, w: int) -> dict | None:
    """World ``w``'s registered-pose alignment for its record (None when its fetcher never stopped
    at pickup): the base pose [x, y, z, qw, qx, qy, qz] the keyframes were solved from, and the IK
    position / rotation errors of the grasp keyframe and the largest over all keyframes."""
    al = be.alignment
    if not bool(al.solved[w]):
        return None
    from guidefetch.sim.control.ik import K_GRASP

    err = al.ik_err[w]
    return {"base_pose": [float(x) for x in al.base_pose[w]],
            "ik_grasp_err_m": float(err[K_GRASP, 0]), "ik_grasp_err_rad": float(err[K_GRASP, 1]),
            "ik_max_err_m": float(np.nanmax(err[:, 0])), "ik_max_err_rad": float(np.nanmax(err[:, 1]))}


@dataclasses.dataclass
class RunGroup:
    """One run directory of a batch: its episodes, its perturbation scale and its repairs per
    episode (``replan``, ``runner/repair.py``; 0: a failed gate ends the episode)."""

    episodes: list[Episode]
    out_dir: Path
    perturbation_scale: float = 1.0
    replan: int = 0
    repair_align: str = "observed"


def run_batch(episodes: list[Episode], out_dir: str | Path, *, backend: str = "cpu", resume: bool = False,
              llm_config=None, controller: ControllerConfig | None = None,
              gate_overrides: dict | None = None, progress: bool = True, backend_kw: dict | None = None,
              perturbation_scale: float = 1.0, stepping: str | None = None, planner=None,
              replan: int = 0, repair_align: str = "observed") -> dict:
    """Run ``episodes`` as one batch into ``out_dir``; return a summary dict.

    ``perturbation_scale`` multiplies the paper's perturbation bounds (``sim/model/perturb.py``); 1 is
    the paper's configuration. It is part of the run's configuration (a resume must match it).
    ``stepping``: ``"event"`` (physics only in the manipulation windows), ``"jump"`` (as
    ``"event"``, the kinematic ticks run by the core from event to event) or ``"full"`` (every
    tick by physics, the reference); ``None``: ``stepping.default_stepping``
    (``sim/backends/stepping.py``). ``llm_config``: a ``ClientConfig``
    (used as is) or a dict of its fields (resolved with the environment, as the CLI does).
    ``planner``: the plan source of the ``online`` episodes (``guidefetch.planners``; None: the
    LLM of ``llm_config``). ``replan``: repairs per episode (0: a failed gate ends it;
    ``runner/repair.py``); ``repair_align``: ``"observed"`` or ``"registered"``
    (``runner.repair.ObservationNoise.realign``)."""
    group = RunGroup(list(episodes), Path(out_dir), float(perturbation_scale), int(replan), repair_align)
    return run_groups([group], backend=backend, resume=resume, llm_config=llm_config, controller=controller,
                      gate_overrides=gate_overrides, progress=progress, backend_kw=backend_kw, stepping=stepping,
                      planner=planner)[0]


def backend_settings(backend: str, backend_kw: dict | None) -> tuple[dict, dict | None]:
    """The backend's keywords with its settings resolved, and the settings its records carry
    (``config.solver``): the warp backend's :class:`WarpSettings` (its defaults where
    ``backend_kw`` names none); ``None`` for the CPU backend, which solves to the model's own
    options (``config.sim``)."""
    kw = dict(backend_kw or {})
    if backend != "warp":
        return kw, None
    from guidefetch.sim.backends.warp.settings import WarpSettings

    st = kw.get("settings") or WarpSettings()
    if not isinstance(st, WarpSettings):
        raise ConfigError(f"backend warp: settings expected a WarpSettings; found {type(st).__name__}")
    # single fields given beside it (WarpBackend's overrides) go into the settings the records carry
    fields = {f.name for f in dataclasses.fields(WarpSettings)}
    st = st.replace(**{k: kw.pop(k) for k in list(kw) if k in fields})
    kw["settings"] = st
    return kw, st.to_json()


def run_groups(groups: list[RunGroup], *, backend: str = "cpu", resume: bool = False,
               llm_config=None, controller: ControllerConfig | None = None,
               gate_overrides: dict | None = None, progress: bool = True,
               backend_kw: dict | None = None, stepping: str | None = None, planner=None) -> list[dict]:
    """Run several run directories (e.g. the perturbation scales of a sweep) as ONE batch: one
    backend, one executor, every world of every group stepped together; each record goes to its
    group's store the moment its episode ends. Returns one summary per group; the simulation
    statistics (``build_s``, ``loop_s``, ``ticks``, ``world_steps``, ``wall_s``) are the whole
    batch's and are repeated in every group's summary. Plans are made once per episode key: the
    groups of one batch share them (an online plan is requested once for all scales).
    ``llm_config`` and ``planner``: as :func:`run_batch`."""
    from guidefetch.sim.model.perturb import perturbation, scale_problem

    dirs = [Path(g.out_dir).resolve() for g in groups]
    if len(set(dirs)) != len(dirs):
        raise ConfigError(f"run_groups: two groups share one run directory: {[str(d) for d in dirs]}")
    for g in groups:
        problem = scale_problem(g.perturbation_scale)
        if problem:
            raise ConfigError(f"{g.out_dir}: {problem}")
        if RecordStore(Path(g.out_dir)).path.exists() and not resume:
            raise ConfigError(f"{RecordStore(Path(g.out_dir)).path} exists: pass {argument('resume=True')} to "
                              f"continue that run, or choose a new {argument('Experiment.run(out)')}")
    controller = controller or ControllerConfig()
    from guidefetch.sim.backends.stepping import check_stepping, default_stepping

    stepping = default_stepping(backend, controller.gait) if stepping is None else stepping
    check_stepping(stepping, controller.gait, backend)
    backend_kw, solver = backend_settings(backend, backend_kw)
    gates = json.loads(_core.gate_config_json()) | (gate_overrides or {})
    version = code_version()
    from guidefetch.llm.config import ClientConfig

    client = llm_config if isinstance(llm_config, ClientConfig) else ClientConfig.resolve(**(llm_config or {}))
    if planner is not None:
        from guidefetch.planners import LLMPlanner, plan_source

        if isinstance(planner, LLMPlanner):      # the built-in LLM keeps its own batch path
            client, planner = planner.config, None
    llm = client.plan_source() if planner is None else plan_source(planner, client.templates)
    label = None if planner is None else planner.label   # a custom planner's episode ids name it
    with contextlib.ExitStack() as stack:
        items: list[_Item] = []
        summaries: list[dict] = []  # one per group; timings are added below (floats)
        for g in groups:
            out = Path(g.out_dir)
            store = RecordStore(out)
            out.mkdir(parents=True, exist_ok=True)
            stack.enter_context(run_dir_lock(out))
            store.repair()
            done = store.done_keys()
            episodes = [e.with_planner(label) for e in g.episodes]
            todo = [e for e in episodes if e.key not in done]
            config = {"gates": gates, "controller": controller.to_json(), "sim": constants.sim_config(), "llm": llm,
                      "perturbation_scale": float(g.perturbation_scale), "stepping": stepping}
            if solver is not None:      # the warp backend's settings (the CPU backend solves the model's)
                config["solver"] = solver
            if g.replan:                # replanning on (absent: 0, the paper's protocol)
                from guidefetch.runner.repair import ObservationNoise, check_replan

                config |= {"replan": check_replan(g.replan),
                           "observation": ObservationNoise(realign=g.repair_align).to_json()}
            from guidefetch.scenes.scene import scene_origins

            scenes = scene_origins(e.scene for e in episodes)
            if scenes:      # scenes from files: which content ran (absent for the built-in scenes)
                config["scenes"] = scenes
            if store.path.exists():
                check_resume_manifest(out, backend, config)
            write_json_atomic(out / "manifest.json", {
                "code_version": version, "backend": backend, "config": config, "schema_version": SCHEMA_VERSION,
                "episodes": [e.to_json() for e in episodes], "argv": sys.argv,
            })
            summaries.append({"episodes": len(episodes), "skipped_done": len(episodes) - len(todo), "ran": 0})
            items += [_Item(e, store, config, perturbation(e.scene, e.seed, g.perturbation_scale), len(summaries) - 1)
                      for e in todo]
        if not items:
            return summaries
        t_plan = time.perf_counter()
        eps = list({it.e.key: it.e for it in items}.values())
        plans = scripted_plans([e for e in eps if e.provenance == "scripted"], controller, gates)
        from guidefetch.schedule_choice import complete_choice
        online = [e for e in eps if e.provenance == "online"]
        recorded: set[tuple] = set()
        items_of: dict[tuple, list[_Item]] = {}       # an episode key's worlds, one per group
        for it in items:
            items_of.setdefault(it.e.key, []).append(it)

        def record_if_invalid(e: Episode, plan: PlanOutcome) -> None:
            """A plan-invalid episode is finished: its records land as soon as its plan is made."""
            complete_choice(plan, e.scene, controller, gates)   # auto: the reference choice, for its record
            if not plan.accepted and e.key not in recorded:
                for it in items_of[e.key]:
                    it.store.append(episode_record(it.e, plan, None, it.pert, it.config, backend, 0.0, version))
                recorded.add(e.key)

        if planner is None:
            plans |= online_plans(online, client, progress)
        else:
            from guidefetch.planners import plan_episodes

            plans |= plan_episodes(online, planner, client.templates, progress, deadline_s=client.deadline_s,
                                   on_done=record_if_invalid)
        for e in online:     # auto: every online plan carries the scripted reference's choice
            complete_choice(plans[e.key], e.scene, controller, gates)
        plan_s = time.perf_counter() - t_plan
        t0 = time.perf_counter()
        sim = [it for it in items if plans[it.e.key].accepted]
        for e in eps:
            record_if_invalid(e, plans[e.key])
        stats = {}
        if sim:
            stats = _simulate(sim, plans, gates, controller, backend, version, progress, backend_kw or {}, stepping,
                              planner=planner, client=client)
        wall = time.perf_counter() - t0
        for i, s in enumerate(summaries):
            mine = [it for it in items if it.group == i]
            s |= {"plan_wall_s": plan_s, "plan_invalid": sum(not plans[it.e.key].accepted for it in mine),
                  "ran": len(mine), "wall_s": wall} | stats
        return summaries


@dataclasses.dataclass
class _Item:
    """One world of a batch: its episode, the store its record goes to, its run config."""

    e: Episode
    store: RecordStore
    config: dict
    pert: dict
    group: int


@contextlib.contextmanager
def run_dir_lock(run_dir: Path):
    """Exclusive lock on ``RUN/.lock`` for the duration of a batch: a second process (e.g. a
    second ``--resume`` of the same run) fails at once instead of interleaving records."""
    path = Path(run_dir) / ".lock"
    f = try_lock_exclusive(path, f"pid {os.getpid()}")
    if f is None:
        holder = path.read_text().strip() or "unknown"
        raise ConfigError(f"{path.parent}: another guidefetch process is writing this run ({holder}); "
                          f"wait for it to finish, or choose a new {argument('Experiment.run(out)')}")
    try:
        yield
    finally:
        f.close()


def _config_diffs(old, new, prefix: str = "") -> list[str]:
    """Dotted paths where two JSON values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            out += _config_diffs(old.get(k), new.get(k), f"{prefix}{k}.")
        return out
    if old == new:
        return []

    def short(v) -> str:
        r = repr(v)
        return r if len(r) <= 60 else r[:57] + "..."
    return [f"{prefix[:-1]}: {short(old)} -> {short(new)}"]


# Configuration keys a manifest written before them lacks, and the value their absence implies
# (_DERIVED: not recorded then, or derived from fields that are compared anyway).
_DERIVED = object()
LEGACY_CONFIG: dict[tuple[str, ...], object] = {
    ("llm",): _DERIVED,                 # before the plan source was recorded
    ("perturbation_scale",): 1.0,       # before the scale existed: it ran at 1
    ("stepping",): "full",              # before stepping modes existed: it stepped in full
    ("llm", "protocol"): _DERIVED,      # before the protocol was named (attempts and schema say it)
    ("llm", "templates"): "rotated",    # before held-out templates could be chosen
    ("observation", "realign"): "observed",     # before a repair's re-alignment could be ablated
}


# Keys older runs recorded that no longer exist: the warp backend's settings, once constants in
# ``sim`` (read from GUIDEFETCH_WARP_* variables), are an argument of that backend now, recorded as
# ``solver`` by warp runs; they never affected a CPU run.
RETIRED_CONFIG: tuple[tuple[str, ...], ...] = tuple(
    ("sim", k) for k in ("warp_solver_iterations", "warp_jacobian", "warp_nconmax_per_world",
                         "warp_njmax_per_world", "warp_box_box", "warp_park_dz_m"))


def without_retired_keys(old_cfg):
    """A copy of an older configuration less the keys that no longer exist (``RETIRED_CONFIG``)."""
    old = json.loads(json.dumps(old_cfg))
    for path in RETIRED_CONFIG:
        o = old
        for k in path[:-1]:
            o = o.get(k) if isinstance(o, dict) else None
        if isinstance(o, dict):
            o.pop(path[-1], None)
    return old


def without_legacy_keys(old_cfg, new_cfg: dict) -> dict:
    """``new_cfg`` less the keys an older manifest ``old_cfg`` lacks where their value is the one
    that absence implies (``LEGACY_CONFIG``), so a legacy run resumes under today's defaults."""
    new = json.loads(json.dumps(new_cfg))
    for path, implied in LEGACY_CONFIG.items():
        o, n = old_cfg, new
        for k in path[:-1]:
            o = o.get(k) if isinstance(o, dict) else None
            n = n.get(k) if isinstance(n, dict) else None
        key = path[-1]
        if isinstance(o, dict) and isinstance(n, dict) and key not in o and key in n \
                and (implied is _DERIVED or n[key] == implied):
            del n[key]
    return new


def check_resume_manifest(out: Path, backend: str, config: dict) -> None:
    """A run's records must share one backend and one configuration: refuse to resume a run
    written with others (every gate threshold, controller and sim constant, and the LLM plan
    source: api, endpoint, model, attempts, token budget and decoding, is compared). The
    stepping modes whose records are equal (jump and event: ``stepping.same_records_stepping``)
    count as one, so a run written before jump became the default resumes; each record still says
    which mode ran it."""
    path = out / "manifest.json"
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return                      # unreadable manifest: the records themselves carry their config
    if not isinstance(old, dict) or "backend" not in old or "config" not in old:
        return                      # not a run manifest of this schema: nothing to compare against
    from guidefetch.sim.backends.stepping import same_records_stepping

    new_cfg = same_records_stepping(without_legacy_keys(old.get("config"), config))
    old_cfg = same_records_stepping(without_retired_keys(old.get("config")))
    diffs = _config_diffs({"backend": old.get("backend"), "config": old_cfg},
                          json.loads(json.dumps({"backend": backend, "config": new_cfg})))
    if diffs:

        shown = "; ".join(diffs[:5]) + (f"; ... {len(diffs) - 5} more" if len(diffs) > 5 else "")
        raise ConfigError(f"{argument('resume=True')}: {path} was written with a different backend/configuration "
                          f"({shown}); records of one run must share one configuration: run this configuration "
                          f"in a new run directory ({argument('Experiment.run(out)')})")


def build_batch(eps, plans, perts, controller, gates, backend_name, backend_kw) -> tuple[Backend, _core.Executor]:
    """The backend (stabilized) and the Rust executor of one batch of accepted episodes.

    ``perts``: one perturbation record per episode, in ``eps`` order. ``gates``: the full gate
    configuration, or ``None`` / a partial override."""
    if gates is None or set(gates) != set(json.loads(_core.gate_config_json())):
        gates = json.loads(_core.gate_config_json()) | (gates or {})
    schedules = [plans[e.key].schedule_for(e.schedule) for e in eps]   # an auto episode runs its chosen one
    worlds = [WorldSpec(e.scene, sch, p) for e, sch, p in zip(eps, schedules, perts)]
    be = make_backend(backend_name, worlds, controller=controller or ControllerConfig(), **backend_kw)
    be.set_executor_config(gates)
    ids = [registry_ids(e.scene) for e in eps]
    ex = _core.Executor([plans[e.key].compiled for e in eps], schedules,
                        [i["pickup"] for i in ids], [i["final"] for i in ids], [i["object"] for i in ids],
                        json.dumps(gates), np.ascontiguousarray(be.route_end_xy()), be.dt_s)
    be.stabilize()
    return be, ex


def _simulate(items, plans, gates, controller, backend_name, version, progress, backend_kw, stepping,
              planner=None, client=None):
    from tqdm import tqdm

    t_build = time.perf_counter()
    eps = [it.e for it in items]
    be, ex = build_batch(eps, plans, [it.pert for it in items], controller, gates, backend_name, backend_kw)
    build_s = time.perf_counter() - t_build
    t_loop = time.perf_counter()
    from guidefetch.sim.backends.stepping import Stepper

    replan = [int(it.config.get("replan", 0)) for it in items]
    repairs = None
    if any(replan):
        ex.replan = replan
        repairs = _repairs(ex, be, items, plans, gates, planner, client)
    commands = ex.commands()
    stepper = Stepper(be, ex, stepping, resolve=None if repairs is None else repairs.resolve)
    physics0 = getattr(be, "physics_s", 0.0)          # the loop's physics, stabilization left out
    written = np.zeros(len(eps), dtype=bool)
    bar = tqdm(total=len(eps), unit="ep", desc=f"{backend_name} x{len(eps)}", disable=not progress,
               dynamic_ncols=True, mininterval=1.0)
    ticks = physics_ticks = 0
    t_ep0 = time.perf_counter()
    while True:
        snap, commands, phys = stepper.tick(commands)
        if repairs is not None:
            if repairs.resolve():       # before the next tick: planning is off the mission clock
                commands = ex.commands()
            repairs.realign_due(commands, snap)
        physics_ticks += bool(phys.any())
        ticks += 1
        finished = ~commands["active"] & ~written
        if finished.any():
            _write(ex, be, items, plans, backend_name, version, np.nonzero(finished)[0], t_ep0, repairs)
            written |= finished
            bar.update(int(finished.sum()))
        if ex.done():
            break
        if ticks % 50 == 0:
            bar.set_postfix(sim_s=f"{be.time_s:.0f}", active=int(commands["active"].sum()))
    bar.close()
    loop_s = time.perf_counter() - t_loop
    groups = {"window_groups": stepper.schedule.groups} if stepper.schedule is not None else {}
    if stepper.jump:
        groups["kinematic_ticks"] = stepper.kinematic_ticks
    if hasattr(be, "physics_s"):
        groups["physics_s"] = float(be.physics_s - physics0)
    return {"build_s": build_s, "loop_s": loop_s, "ticks": ticks, "physics_ticks": physics_ticks, "nsub": be.nsub,
            "world_steps": int(be.steps_total),
            "sim_time_s": float(be.time_s)} | groups


def _write(ex, be, items, plans, backend, version, worlds, t0, repairs=None) -> None:
    ws = [int(w) for w in worlds]
    for w, result in zip(ws, ex.results(ws)):      # only the worlds that have just ended
        it = items[w]
        it.store.append(episode_record(it.e, plans[it.e.key], result, it.pert, it.config,
                                       backend, time.perf_counter() - t0, version, alignment_record(be, w),
                                       repairs=None if repairs is None else repairs.log[w]))


def _repairs(ex, be, items, plans, gates, planner, client):
    """The batch's repair step (``runner/repair.py``): each world's plan source answers its repairs
    (the scripted reference policy, the built-in LLM of ``client``, or ``planner``)."""
    from guidefetch.repairs import scripted_repair
    from guidefetch.runner.repair import ObservationNoise, Repairs

    chat = None

    def source(w, request):
        """The answer's text; for the built-in LLM also what the model said about it (the record's
        ``repairs[].llm``: tokens, finish reason, structured-output mode, latency, retried errors)."""
        nonlocal chat
        e = items[w].e
        if e.provenance == "scripted":
            return scripted_repair(request)
        if planner is not None:
            return planner(request)
        from guidefetch.llm.clients import Deadline, make_client

        if chat is None:
            chat = make_client(client)
        res = chat.chat([dict(m) for m in request.messages], dict(request.schema) if client.use_schema else None,
                        client.max_tokens, Deadline(client.deadline_s))
        return res.text, {"model": chat.model_id, "endpoint": getattr(chat, "endpoint", None), "client": chat.name,
                          "structured_output": res.structured_output, "prompt_tokens": res.prompt_tokens,
                          "completion_tokens": res.completion_tokens, "finish_reason": res.finish_reason,
                          "latency_s": res.latency_s, "errors": res.errors}

    labels = ["scripted" if it.e.provenance == "scripted" else it.e.source for it in items]
    return Repairs(ex, be, [it.e for it in items], [plans[it.e.key].compiled for it in items], source,
                   ObservationNoise(), gates, labels,
                   [str((it.config.get("observation") or {}).get("realign", "observed")) for it in items])
