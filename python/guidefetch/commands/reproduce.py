"""``guidefetch reproduce``: the paper's episode set (or any subset) as one batched launch.

A thin wrapper over the Python API: the flags make a :class:`guidefetch.Experiment`, whose ``run``
writes the records (``docs/API.md``)."""
from __future__ import annotations

import json

#: how the API's arguments are named by this command's messages (``guidefetch.errors.named_as``)
FLAGS = {"scenes": "--scenes", "seeds": "--seeds", "schedules": "--schedules", "provenance": "--provenance",
         "backend": "--backend", "stepping": "--stepping", "perturbation_scale": "--perturbation-scale",
         "threads": "--threads", "warp": "--warp", "out": "--out", "Experiment.run(out)": "--out",
         "resume=True": "--resume", "replan": "--replan",
         "repair_align": "--repair-align"}


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run scenes x seeds x provenance x schedule as one batch, write run records")
    p.add_argument("--backend", default="cpu", choices=["cpu", "warp"])
    p.add_argument("--scenes", default=None,
                   help="comma-separated scene names (default: home,supermarket,hospital, or the --scene-file scenes)")
    p.add_argument("--scene-file", action="append", nargs="+", default=[], metavar="FILE",
                   help="load a scene from files first: REGISTRY [LAYOUT] (docs/SCENES.md; the layout defaults "
                        "to the registry's \"layout\" entry); repeatable")
    p.add_argument("--seeds", default="30", help="count (30), range (3-7) or list (1,4,9)")
    p.add_argument("--provenance", default="scripted", help="scripted, online or scripted,online")
    p.add_argument("--schedules", default="sequential,parallel",
                   help="sequential, parallel and/or auto (the planner chooses; the scripted plans by the "
                        "estimated makespan: guidefetch.schedule_choice)")
    p.add_argument("--out", required=True, help="run directory (runs/NAME)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    p.add_argument("--threads", type=int, default=None, help="CPU backend threads (default: all cores)")
    p.add_argument("--warp", default=None, metavar="KEY=VALUE,...",
                   help="warp backend settings (guidefetch.sim.backends.warp.settings: iterations, tolerance, "
                        "ls_iterations, ls_tolerance, jacobian, nconmax, njmax, box_box, park_dz_m); records "
                        "carry them as config.solver")
    p.add_argument("--gait", default="scripted",
                   help="leg gait: 'scripted', 'policy' (the committed trained policies) or 'policy:<dir>'")
    p.add_argument("--gates", default=None, help="JSON object overriding gate thresholds")
    p.add_argument("--perturbation-scale", type=float, default=1.0,
                   help="multiplies the paper's perturbation bounds (start offset, object pose, mass and "
                        "friction ranges) about their nominal values; 1 = the paper, 0 = unperturbed")
    p.add_argument("--replan", type=int, default=0, metavar="K",
                   help="repairs per episode: with K > 0 a failed gate suspends its branch and the plan source "
                        "answers a repair request (the scripted reference policy for scripted plans); 0 (default): "
                        "a failed gate ends the episode, as in the paper")
    p.add_argument("--repair-align", default="observed", choices=["observed", "registered"],
                   help="with --replan: what a repair's grasp aims at once re-staged: 'observed' (a second, "
                        "noisy look at the object) or 'registered' (the registered pose, as the first grasp)")
    p.add_argument("--stepping", default=None, choices=["jump", "event", "full"],
                   help="'event': physics only in the manipulation windows, every other phase computed "
                        "kinematically; 'jump': as 'event', with the kinematic ticks run by the core from one "
                        "event to the next (CPU backend); 'full': every tick by physics (the reference). "
                        "Default: 'jump' on the CPU backend, 'event' on warp, 'full' with policy gaits")
    p.add_argument("--endpoint", default=None, help="LLM endpoint for online plans (default: embedded model)")
    p.add_argument("--model", default=None, help="LLM model name")
    p.add_argument("--api", default=None, choices=["openai", "ollama"])
    p.add_argument("--llm-max-attempts", type=int, default=None,
                   help="attempts per online plan (rejected answers are re-asked with the messages; default 3)")
    p.add_argument("--llm-concurrency", type=int, default=None,
                   help="online plans requested at once (default 4 for an --endpoint, 1 for the embedded model)")
    p.add_argument("--protocol", default=None, choices=["paper", "constrained"],
                   help="online planning condition: 'paper' = prompt-only, the first request counts (the "
                        "paper's Sec. 4); 'constrained' = JSON schema and re-asks with the validator's messages "
                        "(the default settings); records carry it in config.llm.protocol")
    p.add_argument("--templates", default=None, choices=["rotated", "heldout"],
                   help="instruction wordings of online plans: the four rotated templates (default) or the "
                        "held-out paraphrases (template ids p0..p2)")
    p.add_argument("--no-schema", action="store_true",
                   help="online plans without the JSON-schema constrained output (prompt-only, as the paper "
                        "describes); default: the schema is sent (a grammar for the embedded model)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    """Argument parsing → :class:`guidefetch.api.Experiment` → ``run``; prints the summary."""
    from guidefetch.errors import named_as

    with named_as(FLAGS):      # errors name this command's flags (--seeds, --out), not the API's arguments
        return _run(args)


def _run(args) -> int:
    from guidefetch.api import Experiment
    from guidefetch.configs import GateConfig, LLMConfig
    from guidefetch.sim.backends.warp.settings import parse_settings
    from guidefetch.sim.control.controllers import ControllerConfig

    gates = GateConfig.from_json(args.gates) if args.gates else None
    llm = {k: v for k, v in (("endpoint", args.endpoint), ("model", args.model), ("api", args.api),
                             ("max_attempts", args.llm_max_attempts), ("concurrency", args.llm_concurrency),
                             ("templates", args.templates))
           if v is not None}
    if args.no_schema:
        llm["use_schema"] = False
    if args.protocol:
        from guidefetch.llm.config import ClientConfig

        llm |= ClientConfig.protocol_overrides(args.protocol, args.llm_max_attempts,
                                               False if args.no_schema else None)
    exp = Experiment(scenes=scenes_to_run(args), seeds=args.seeds, schedules=args.schedules, provenance=args.provenance,
                     backend=args.backend, gates=gates, controller=ControllerConfig(gait=args.gait),
                     llm=LLMConfig.from_env(**llm), stepping=args.stepping,
                     perturbation_scale=args.perturbation_scale, replan=args.replan,
                     repair_align=args.repair_align,
                     threads=args.threads if args.backend == "cpu" else None,
                     warp=parse_settings(args.warp) if args.warp is not None else None)
    result = exp.run(args.out, resume=args.resume, progress=not args.no_progress)
    summary = dict(result.batch or {})
    recs = result.raw_records()
    summary["success"] = sum(bool(r["success"]) for r in recs)
    summary["records"] = len(recs)
    online = [r for r in recs if r["provenance"] == "online"]
    if online:   # normalized-plan agreement with the scripted reference (paper Table 1)
        matched = sum(bool(r["plan"]["agreement_with_scripted"]) for r in online)
        summary["online_plans"] = len(online)
        summary["online_plan_invalid"] = sum(r["first_failed_gate"] == "plan.invalid" for r in online)
        summary["agreement_with_scripted"] = f"{matched}/{len(online)}"
    print(json.dumps(summary, indent=None if args.json else 2))
    return 0


def scenes_to_run(args) -> str:
    """Load every ``--scene-file`` scene (``Scene.from_files``) and check the arm's reach in it
    (``require_scene_reach``, :class:`SceneError` before anything runs), then the ``--scenes`` to
    run: as given, else the file scenes, else the three paper scenes."""
    from guidefetch.errors import ConfigError
    from guidefetch.scenes.scene import Scene
    from guidefetch.sim.control.reach import require_scene_reach

    loaded = []
    for files in args.scene_file:
        if len(files) > 2:
            raise ConfigError(f"--scene-file: expected REGISTRY [LAYOUT], found {len(files)} files: {files}")
        scene = Scene.from_files(*files)
        require_scene_reach([scene])
        loaded.append(scene.name)
    return args.scenes or ",".join(dict.fromkeys(loaded)) or "home,supermarket,hospital"
