"""Online plan provenance: instantiate plans from a model, with every attempt on the record.

No fallback, no replay: every call makes new requests; nothing is cached or substituted. Per plan:

1. build the schedule-conditioned prompt (template ``seed % 4``) and the registry/schedule schema;
2. ask; classify the attempt:
   - ``accepted``  — ``_core.validate_plan`` accepts the text (same parser/validator as scripted plans);
   - ``rejected``  — parse or validation errors; stored with the messages, then re-asked with the
     answer and those messages appended to the conversation;
   - ``truncated`` — finish_reason ``length`` (cut off by the token limit). Never re-asked with the
     same budget: the next attempt repeats the same conversation with twice the budget (capped at
     ``max_tokens_limit``); instantiation stops when the budget is already at the cap, or when the
     cut came before the budget was used up (the context window is full, more budget cannot help);
   - ``error``     — the request failed after the client's bounded transport retries (connection,
     timeout, deadline, HTTP status, malformed body). Terminal: retrying is the client's job.
   A re-ask appends the rejected answer and a user turn listing its validation messages to the
   conversation, so attempt k sees every earlier answer and verdict.
3. stop at the first accepted attempt or after ``max_attempts`` attempts. Without an accepted attempt
   the outcome is plan-invalid: ``first_failed_gate`` ``plan.invalid``; the runner still counts the
   episode in every denominator and never simulates it.

``agreement_with_scripted`` is true iff a plan was accepted and its normalized plan equals the
normalized scripted reference of the same (scene, schedule) on canonical JSON; false otherwise
(an invalid online plan does not agree). Under the schedule ``auto`` each answer is validated
against both schedules (:func:`validate_for`, :mod:`guidefetch.schedule_choice`): the schedule it
is accepted under is the chosen one (the plan's ``schedule_choice``), its plan compiled for it and
compared with that schedule's scripted plan; a rejection lists, and re-asks with, the violations
of the schedule with fewer of them.
"""
from __future__ import annotations

import json
import threading
import time
from functools import cache

from guidefetch.calls import map_interruptible
from guidefetch.errors import LLMRequestError, PlanValidationError
from guidefetch.llm.base import Deadline
from guidefetch.llm.clients import make_client
from guidefetch.llm.config import ClientConfig
from guidefetch.llm.prompts import build_prompt, reask_message
from guidefetch.llm.schema import plan_json_schema
from guidefetch.llm.templates import PARAPHRASES
from guidefetch.plans import PlanOutcome, validate_auto, validate_text  # the plan verdicts (also this module's API)
from guidefetch.vocab import Gate

PROVENANCE = "online"
OUTCOMES = ("accepted", "rejected", "truncated", "error")
GATE_PLAN_INVALID = Gate.PLAN_INVALID


def canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def validate_for(text: str, scene: str, schedule: str) -> dict:
    """:func:`validate_text` under ``schedule``; under ``auto``, the verdict of
    :func:`guidefetch.plans.validate_auto` (its ``schedule`` key: the chosen schedule, or
    the nearer one when rejected under both)."""
    from guidefetch.vocab import AUTO

    if schedule == AUTO:
        return validate_auto(text, scene)
    return validate_text(text, scene, schedule) | {"schedule": schedule}


@cache
def scripted_reference(scene: str, schedule: str) -> str:
    """Canonical JSON of the normalized scripted reference plan (through the same validator)."""
    from guidefetch import _core

    verdict = validate_text(_core.scripted_plan_json(scene, schedule), scene, schedule)
    if not verdict["accepted"]:
        raise PlanValidationError(f"scripted reference plan of {scene}/{schedule} is rejected by the validator",
                                  verdict["errors"])
    return canonical_json(verdict["plan"])


def attempt_record(raw, latency_s, prompt_tokens, completion_tokens, finish_reason, outcome, errors) -> dict:
    assert outcome in OUTCOMES
    return {"raw_response": raw, "latency_s": float(latency_s), "prompt_tokens": prompt_tokens,
            "completion_tokens": completion_tokens, "finish_reason": finish_reason, "outcome": outcome,
            "errors": list(errors)}


def instantiate_plan(scene: str, seed: int, schedule: str, config: ClientConfig, *, client=None,
                     instruction: str | None = None, paraphrase: int | None = None) -> PlanOutcome:
    """Ask for one plan until accepted, out of attempts, out of budget, or the transport fails."""
    started = time.monotonic()
    prompt = build_prompt(scene, schedule, seed, instruction=instruction, paraphrase=paraphrase)
    schema = plan_json_schema(scene, schedule) if config.use_schema else None
    client = client if client is not None else make_client(config)
    deadline = Deadline(config.deadline_s)
    messages = list(prompt.messages)
    max_tokens = config.max_tokens
    attempts: list[dict] = []
    verdict = None
    last_raw = None
    last_errors: list[dict] = []
    modes: list[str | None] = []      # the structured-output mode of each answered attempt
    nearest = None                    # auto: the schedule of the last answer (chosen, or nearer when rejected)

    for _ in range(config.max_attempts):
        try:
            res = client.chat(messages, schema, max_tokens, deadline)
        except LLMRequestError as e:
            attempts.append(attempt_record(None, e.latency_s, None, None, None, "error", e.violations))
            last_errors = e.violations
            break
        last_raw = res.text
        modes.append(res.structured_output)
        if res.finish_reason == "length":
            # below the completion budget means the context window filled up: more budget won't help
            by_context = res.completion_tokens is not None and res.completion_tokens < max_tokens
            limit = "the model's context window" if by_context else f"the budget of {max_tokens} completion tokens"
            cut = {"rule": "llm.truncated",
                   "message": f"output cut off by {limit} (finish_reason 'length' after "
                              f"{res.completion_tokens} completion tokens, {res.prompt_tokens} prompt tokens)"}
            attempts.append(attempt_record(res.text, res.latency_s, res.prompt_tokens, res.completion_tokens,
                                     res.finish_reason, "truncated", res.errors + [cut]))
            last_errors = [cut]
            if by_context or max_tokens >= config.max_tokens_limit:
                break  # the same budget would cut it off again
            max_tokens = min(2 * max_tokens, config.max_tokens_limit)
            continue
        v = validate_for(res.text, scene, schedule)
        nearest = v["schedule"]
        outcome = "accepted" if v["accepted"] else "rejected"
        attempts.append(attempt_record(res.text, res.latency_s, res.prompt_tokens, res.completion_tokens,
                                 res.finish_reason, outcome, res.errors + v["errors"]))
        if v["accepted"]:
            verdict = v
            break
        last_errors = v["errors"]
        # re-ask: the whole conversation so far, the rejected answer, its validation messages (with
        # deterministic decoding, dropping earlier exchanges would just reproduce the same answer)
        messages += [{"role": "assistant", "content": res.text},
                     {"role": "user", "content": reask_message(v["errors"])}]

    accepted = verdict is not None
    normalized = verdict["plan"] if verdict is not None else None
    compiled = ""
    agreement = False
    run_schedule = verdict["schedule"] if verdict is not None else schedule
    if accepted:
        from guidefetch import _core

        agreement = canonical_json(normalized) == scripted_reference(scene, run_schedule)
        compiled = _core.compile_plan(canonical_json(normalized), run_schedule)
    llm = {"model": client.model_id, "endpoint": client.endpoint, "client": client.name,
           "prompt": prompt.text, "prompt_sha256": prompt.sha256, "template_id": prompt.template_id,
           "attempts": attempts, "fallback": False, "replay": False}
    if modes:                         # how the answers were constrained (none answered: absent)
        llm["structured_output"] = modes[-1]
    return PlanOutcome(
        accepted=accepted, raw=last_raw, normalized=normalized, errors=[] if accepted else list(last_errors),
        levels=verdict.get("levels") if verdict is not None else None, compiled=compiled,
        agreement_with_scripted=agreement, llm=llm, plan_s=time.monotonic() - started,
        notes=list(verdict.get("notes", [])) if verdict is not None else [],
        scene=scene, seed=seed, schedule=schedule, provenance=PROVENANCE,
        schedule_choice=auto_choice(schedule, nearest),
    )


def auto_choice(schedule: str, chosen: str | None) -> dict | None:
    """The plan's ``schedule_choice`` for an ``auto`` request (None for a fixed schedule): the
    schedule read from the last answer; with no answer at all (a transport error, a cut-off answer),
    the first of ``SCHEDULES``."""
    from guidefetch.schedule_choice import choice_of
    from guidefetch.vocab import AUTO, SCHEDULES

    if schedule != AUTO:
        return None
    return choice_of(chosen if chosen is not None else SCHEDULES[0])


def instantiate_online_plans(episodes, client_config: ClientConfig | dict, max_workers: int | None = None,
                             progress: bool = True) -> list[PlanOutcome]:
    """One fresh online plan per ``(scene, seed, schedule)``, in input order.

    ``client_config`` is a :class:`ClientConfig` or a dict of its fields (resolved like the CLI:
    missing endpoint/model/api come from the environment; no endpoint means the embedded model).

    Plans are requested ``max_workers`` at a time (default ``ClientConfig.workers``: the
    config's ``concurrency``, else 4 for an endpoint and 1 for the embedded model, one shared
    instance that serves one request at a time; each plan's deadline starts when its turn comes).
    Results come back in input order, so the records do not depend on the concurrency. The
    progress bar shows plans done and in flight.
    """
    if isinstance(client_config, dict):
        client_config = ClientConfig.resolve(**client_config)
    episodes = [tuple(e) for e in episodes]
    if not episodes:
        return []
    client = make_client(client_config)
    want = client_config.workers if max_workers is None else max_workers
    workers = max(1, min(want, len(episodes)))
    if client.name == "embedded" and workers > 1:
        from guidefetch.errors import ConfigError

        raise ConfigError(f"llm concurrency {want}: the embedded model serves one request at a time; "
                          "expected 1 (or an --endpoint)")
    from tqdm import tqdm  # a dependency (pyproject.toml)

    bar = tqdm(total=len(episodes), desc=f"online plans ({client.name}, {workers} at a time)", unit="plan",
               disable=not progress or None)
    in_flight = [0]
    lock = threading.Lock()

    def one(scene, seed, schedule):
        with lock:
            in_flight[0] += 1
        # held-out wordings: paraphrase seed % 3 of the schedule (recorded as template_id p{K})
        para = seed % len(PARAPHRASES[schedule]) if client_config.templates == "heldout" else None
        try:
            return instantiate_plan(scene, seed, schedule, client_config, client=client, paraphrase=para)
        finally:
            with lock:
                in_flight[0] -= 1

    def done(i: int, outcome: PlanOutcome) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix(in_flight=in_flight[0])

    try:   # Ctrl-C stops at once: requests in flight are abandoned (guidefetch.calls)
        return map_interruptible(one, episodes, workers, done, name="guidefetch-llm")
    finally:
        if bar is not None:
            bar.close()
