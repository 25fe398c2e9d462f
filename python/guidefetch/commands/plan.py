"""``guidefetch plan``: print one plan — the scripted reference, or a fresh online LLM plan.

``guidefetch plan --scripted --scene S --schedule X [--json]`` prints the scripted reference plan
(``guidefetch._core.scripted_plan_json``), byte-for-byte the plan format of docs/ARCHITECTURE.md.

``guidefetch plan --scene S --schedule X [--seed N] [--instruction TEXT | --paraphrase K]
[--endpoint URL --model NAME --api openai|ollama] --json`` makes a new request (no fallback, no
replay) and prints the raw response, the normalized plan, the validation result and the complete
"llm" record. With no endpoint configured (flag or ``GUIDEFETCH_LLM_ENDPOINT``) it runs the
embedded SmolLM2 model through llama-cpp-python.

``--schedule auto``: the planner chooses the schedule (``guidefetch.schedule_choice``); the
scripted reference prints the plan of the schedule of smaller estimated makespan (default
controller and gates), and an online plan's output holds ``schedule_choice`` (its ``chosen``
schedule, the ``reference`` choice and the estimates).

Exit codes: 0 when a record was produced — also when the plan is invalid or every request failed
(``accepted`` false, ``first_failed_gate`` "plan.invalid", the attempts say why); with
``--require-valid`` an invalid plan exits 1 (the record is still printed). 1 when no record could
be produced (unknown scene, embedded model not installed, bad configuration). 2 wrong command line.
"""
from __future__ import annotations

import json
import sys

from guidefetch.vocab import SCHEDULE_REQUESTS


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "plan",
        help="print the scripted reference plan or instantiate a fresh online LLM plan",
        description=__doc__.split("\n\n")[0],
        epilog="environment: GUIDEFETCH_LLM_ENDPOINT, GUIDEFETCH_LLM_MODEL, GUIDEFETCH_LLM_API",
    )
    p.add_argument("--scene", required=True, help="scene id (home, supermarket, hospital)")
    p.add_argument("--schedule", required=True, choices=SCHEDULE_REQUESTS,
                   help="sequential, parallel, or auto (the planner chooses)")
    p.add_argument("--scripted", action="store_true", help="print the scripted reference plan and exit")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.add_argument("--seed", type=int, default=0, help="episode seed; picks instruction template seed %% 4")
    wording = p.add_mutually_exclusive_group()
    wording.add_argument("--instruction", metavar="TEXT", help="free-text instruction instead of a template")
    wording.add_argument("--paraphrase", type=int, metavar="K", help="use held-out paraphrase K of the schedule")
    p.add_argument("--endpoint", help="server URL (OpenAI: base URL such as http://127.0.0.1:8000/v1; "
                   "Ollama: http://127.0.0.1:11434); default: embedded model")
    p.add_argument("--model", help="model name on the server (e.g. frob/qwen3.5-instruct:4b)")
    p.add_argument("--api", choices=("openai", "ollama"), help="wire format of --endpoint (default openai)")
    p.add_argument("--max-attempts", type=int, help="requests per plan including re-asks (default 3)")
    p.add_argument("--max-tokens", type=int, help="completion token budget of the first request")
    p.add_argument("--timeout-s", type=float, help="per-request timeout in seconds")
    p.add_argument("--deadline-s", type=float, help="overall deadline per plan in seconds")
    p.add_argument("--no-schema", action="store_true", help="do not send the JSON schema (unconstrained output)")
    p.add_argument("--require-valid", action="store_true", help="exit 1 when no valid plan arrived")
    p.set_defaults(func=run)


def _run_scripted(args) -> int:
    from guidefetch import _core

    if args.schedule == "auto":
        from guidefetch.schedule_choice import scripted_auto_plan

        text = scripted_auto_plan(args.scene)[0]
    else:
        text = _core.scripted_plan_json(args.scene, args.schedule)
    if args.json:
        print(text)
    else:
        print(json.dumps(json.loads(text), indent=2))
    return 0


def _human_summary(out: dict) -> str:
    llm = out["llm"]
    lines = [
        f"scene {out['scene']} seed {out['seed']} schedule {out['schedule']}: "
        f"{'ACCEPTED' if out['accepted'] else 'plan.invalid'}",
        f"model {llm['model']} via {llm['client']} at {llm['endpoint']} (template {llm['template_id']}, "
        f"prompt sha256 {llm['prompt_sha256'][:12]})",
    ]
    for i, a in enumerate(llm["attempts"], 1):
        lines.append(f"  attempt {i}: {a['outcome']} finish={a['finish_reason']} "
                     f"latency={a['latency_s']:.2f}s tokens={a['prompt_tokens']}+{a['completion_tokens']}")
        for e in a["errors"]:
            lines.append(f"    [{e['rule']}] {e['message']}")
    if out["normalized"] is not None:
        lines.append("normalized plan:")
        lines.append(json.dumps(out["normalized"], indent=2))
    lines.append(f"agreement with scripted: {out['agreement_with_scripted']}")
    choice = out.get("schedule_choice")
    if choice is not None:
        est = ", ".join(f"{k} {v:.1f} s" for k, v in sorted(choice["estimated_makespan_s"].items()))
        lines.append(f"schedule chosen: {choice['chosen']} (reference {choice['reference']}; estimated {est})")
    return "\n".join(lines)


def run(args) -> int:
    if args.scripted:
        return _run_scripted(args)

    from guidefetch.llm.config import ClientConfig
    from guidefetch.llm.online import instantiate_plan

    config = ClientConfig.resolve(
        endpoint=args.endpoint, model=args.model, api=args.api,
        max_attempts=args.max_attempts, max_tokens=args.max_tokens,
        request_timeout_s=args.timeout_s, deadline_s=args.deadline_s,
        use_schema=not args.no_schema,
    )
    outcome = instantiate_plan(
        args.scene, args.seed, args.schedule, config,
        instruction=args.instruction, paraphrase=args.paraphrase,
    )
    from guidefetch.schedule_choice import complete_choice

    complete_choice(outcome, args.scene)      # auto: the reference choice (default controller and gates)
    out = outcome.to_cli_json()
    if args.json:
        print(json.dumps(out))
    else:
        print(_human_summary(out))
    if args.require_valid and not outcome.accepted:
        print(f"error: no valid plan after {len(outcome.attempts)} attempt(s)", file=sys.stderr)
        return 1
    return 0
