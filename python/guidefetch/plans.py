"""One plan from its source to the run record: :class:`PlanOutcome`.

Every plan source (the scripted reference, the LLM, a custom planner of the Python API) ends in a
``PlanOutcome``: the text as answered, the parser's and validator's verdict, the compiled plan the
executor runs (``""`` when there is none) and, for online and custom plans, the record's ``llm``
section. The runner writes :meth:`PlanOutcome.plan_record` into the record unchanged. A plan for
the schedule ``auto`` (:mod:`guidefetch.schedule_choice`) also holds the schedule read from it
(``schedule_choice``), which the episode is compiled and simulated with.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

from guidefetch import _core
from guidefetch.errors import PlanParseError, PlanValidationError
from guidefetch.vocab import AUTO, SCHEDULES, Gate

__all__ = ["MAX_TEXT_BYTES", "PlanOutcome", "attempt_texts", "capped_text", "validate_auto", "validate_text",
           "validated_plan"]

#: Longest plan or answer text a run record keeps (bytes): the parser reads no more
#: (``parse.too_long``, ``core/src/plan.rs`` says why 64 KiB).
MAX_TEXT_BYTES: int = _core.MAX_PLAN_TEXT_BYTES


def capped_text(text: str | None) -> tuple[str | None, int | None]:
    """``(text, None)`` when ``text`` fits ``MAX_TEXT_BYTES``, else ``(its first MAX_TEXT_BYTES
    bytes, cut at a character boundary, its full length in bytes)``."""
    if text is None:
        return None, None
    data = text.encode("utf-8", "surrogatepass")
    if len(data) <= MAX_TEXT_BYTES:
        return text, None
    return data[:MAX_TEXT_BYTES].decode("utf-8", "ignore"), len(data)


def attempt_texts(record: dict) -> list[str | None]:
    """The text of each of a record's ``llm.attempts``, where an attempt whose answer is the plan's
    text keeps it only in ``plan.raw`` (``raw_in_plan``): the one reader of attempt texts."""
    plan_raw = (record.get("plan") or {}).get("raw")
    return [plan_raw if a.get("raw_in_plan") else a.get("raw_response")
            for a in ((record.get("llm") or {}).get("attempts") or [])]


@dataclass
class PlanOutcome:
    """A plan ready for the executor, or the reason there is none."""

    accepted: bool
    raw: str | None                   # the plan text as answered (the last answer when none was accepted)
    normalized: dict | None           # the normalized plan when accepted, else None
    errors: list                      # the validator's (or the transport's) violations; [] when accepted
    levels: list | None               # dependency levels of the compiled plan; None when not accepted
    compiled: str = ""                # _core.compile_plan output, the executor's input; "" when not accepted
    llm: dict | None = None           # the record's "llm" section (online and custom plans)
    agreement_with_scripted: bool | None = None
    plan_s: float = 0.0               # planning time, apart from mission time
    notes: list = field(default_factory=list)   # the normalizer's notes (aliases resolved, ...)
    # the episode it was made for, where one asked (``guidefetch plan`` prints them)
    scene: str | None = None
    seed: int | None = None
    schedule: str | None = None
    provenance: str | None = None
    # an ``auto`` request's choice: {"requested": "auto", "chosen"}, completed by the runner with the
    # scripted reference's "reference" and "estimated_makespan_s" (schedule_choice.complete_choice)
    schedule_choice: dict | None = None

    def schedule_for(self, requested: str) -> str:
        """The schedule this plan runs under: the chosen one for an ``auto`` request, else ``requested``."""
        return str(self.schedule_choice["chosen"]) if self.schedule_choice is not None else requested

    @property
    def validation(self) -> dict:
        """The record's ``plan.validation``."""
        return {"accepted": self.accepted, "errors": self.errors}

    @property
    def attempts(self) -> list[dict]:
        """The LLM or planner attempts on the record (``llm.attempts``; none for scripted plans)."""
        return list((self.llm or {}).get("attempts", []))

    @property
    def first_failed_gate(self) -> str | None:
        return None if self.accepted else str(Gate.PLAN_INVALID)

    @property
    def episode_id(self) -> str:
        return f"{self.scene}-s{self.seed:02d}-{self.provenance}-{self.schedule}"

    def plan_record(self) -> dict:
        """The run record's ``plan`` object: the text capped at ``MAX_TEXT_BYTES`` (then
        ``raw_bytes`` holds its full length)."""
        raw, full = capped_text(self.raw)
        out = {"raw": raw, "normalized": self.normalized, "validation": self.validation,
               "levels": self.levels, "agreement_with_scripted": self.agreement_with_scripted}
        return out | ({"raw_bytes": full} if full is not None else {})

    def record_sections(self) -> tuple[dict, dict | None]:
        """The run record's ``plan`` and ``llm`` objects, each text stored once: every answer is
        capped as ``plan.raw`` is (``raw_response_bytes`` then holds its full length), and an
        answer that is the plan's text is kept only in ``plan.raw`` (the attempt says
        ``raw_in_plan``; :func:`attempt_texts` reads it back)."""
        plan = self.plan_record()
        if self.llm is None:
            return plan, None
        llm = dict(self.llm)
        attempts = []
        for a in self.llm.get("attempts", []):
            a = dict(a)
            text, full = capped_text(a.get("raw_response"))
            if text is not None and text == plan["raw"]:
                a["raw_response"], a["raw_in_plan"] = None, True
            else:
                a["raw_response"] = text
            if full is not None:
                a["raw_response_bytes"] = full
            attempts.append(a)
        llm["attempts"] = attempts
        return plan, llm

    def to_cli_json(self) -> dict:
        """What ``guidefetch plan`` prints for one plan."""
        return {"ok": True, "episode_id": self.episode_id, "scene": self.scene, "seed": self.seed,
                "schedule": self.schedule, "provenance": self.provenance, "accepted": self.accepted,
                "first_failed_gate": self.first_failed_gate, "raw": self.raw, "normalized": self.normalized,
                "validation": self.validation, "levels": self.levels, "notes": self.notes,
                "agreement_with_scripted": self.agreement_with_scripted, "plan_s": self.plan_s, "llm": self.llm} \
            | ({"schedule_choice": self.schedule_choice} if self.schedule_choice is not None else {})


def validate_text(text: str, scene: str, schedule: str) -> dict:
    """``_core.validate_plan`` verdict; a parse error raised by the core becomes a rejection."""
    try:
        verdict = json.loads(_core.validate_plan(text, scene, schedule))
    except (PlanParseError, PlanValidationError) as e:
        errors = e.violations or [{"rule": type(e).__name__, "message": str(e)}]
        return {"accepted": False, "plan": None, "errors": errors, "notes": [], "levels": None}
    verdict.setdefault("errors", [])
    return verdict


def validate_auto(text: str, scene: str) -> dict:
    """The validator's verdict on ``text`` under both schedules, as one verdict (the keys of
    ``validate_text``) plus ``schedule``: the schedule it is accepted under,
    or, rejected under both, the one with fewer violations (a tie: the first of ``SCHEDULES``),
    whose errors the verdict holds. Accepted under both is impossible for the paper's templates and
    is refused."""
    verdicts = {s: validate_text(text, scene, s) for s in SCHEDULES}
    accepted = [s for s in SCHEDULES if verdicts[s]["accepted"]]
    if len(accepted) > 1:
        raise PlanValidationError(f"scene {scene!r}: a plan accepted under every schedule ({accepted}); "
                                  "the schedule of an auto episode cannot be read from it")
    sched = accepted[0] if accepted else min(SCHEDULES, key=lambda s: (len(verdicts[s]["errors"]),
                                                                      SCHEDULES.index(s)))
    return verdicts[sched] | {"schedule": sched}


def validated_plan(raw: str, scene: str, schedule: str) -> PlanOutcome:
    """Parse → normalize → validate → compile, the same path for every plan source. ``schedule``
    ``auto``: validated under both schedules, the one it is accepted under is chosen
    (:func:`validate_auto`; ``schedule_choice`` holds it)."""
    t0 = time.perf_counter()
    if schedule == AUTO:
        from guidefetch.schedule_choice import choice_of

        va = validate_auto(raw, scene)
        chosen = va["schedule"]
        out = PlanOutcome(va["accepted"], raw, va.get("plan") if va["accepted"] else None, va.get("errors", []),
                          va.get("levels") if va["accepted"] else None,
                          _core.compile_plan(json.dumps(va["plan"]), chosen) if va["accepted"] else "",
                          notes=list(va.get("notes", [])), schedule_choice=choice_of(chosen))
        out.plan_s = time.perf_counter() - t0
        return out
    v = json.loads(_core.validate_plan(raw, scene, schedule))
    compiled = ""
    if v["accepted"]:
        compiled = _core.compile_plan(json.dumps(v["plan"]), schedule)
    return PlanOutcome(v["accepted"], raw, v.get("plan") if v["accepted"] else None, v.get("errors", []),
                       v.get("levels"), compiled,
                       notes=list(v.get("notes", [])), plan_s=time.perf_counter() - t0)
