"""Plan sources: one protocol for the scripted reference, LLMs and your own planners.

A planner is a callable ``planner(request: PlanRequest) -> str`` that returns the raw text of a
plan, as a model would. The :class:`PlanRequest` carries what the LLM gets: the scene, schedule and
seed, the prompt's chat messages, a :class:`RegistryView` of the scene's canonical ids and the plan
JSON schema. The text then goes through the same parser, normalizer and validator as every other
plan (``guidefetch._core.validate_plan``, via :func:`guidefetch.llm.online.validate_text`), so
an invalid plan is rejected with the same rule ids whoever wrote it, and the episode is recorded
as ``plan.invalid`` (never simulated, counted in every denominator).

Name a plan source by its *label*: ``Experiment(planner=my_fn, provenance="my-planner")``, or give
a :class:`Planner` (``label``, ``metadata``, ``max_attempts``, ``concurrency``), e.g.
``FunctionPlanner(my_fn, label="my-planner", metadata={"version": 2})``. The record format knows two
provenances, ``scripted`` (the fixed reference) and ``online`` (planned at run time from the
prompt): a custom planner's episodes are ``online`` episodes whose record names the planner —
``config.llm`` = ``{"api": "planner", "planner": label, "metadata": {...}, "max_attempts": n,
"templates": ..., "protocol": "planner:<label>"}`` and the ``llm`` section (``model`` = label,
``client`` = ``"planner"``, the prompt, and every attempt with its text, latency, outcome and
errors) — and whose episode ids name the label in the provenance's place
(``home-s00-my-planner-parallel``). ``Run.records`` has the label in its ``planner`` column. A run
holds at most one plan source besides ``scripted`` (records are keyed by scene, seed, provenance
and schedule): run two planners as two experiments and load them together
(``load_run([a, b])``); the analysis keys every table by the label.

Built-ins, the same protocol: :class:`ScriptedPlanner` (label ``scripted``, the reference plan)
and :class:`LLMPlanner` (label ``online``, an LLM by endpoint or the embedded model). Called
directly they answer one request; inside an experiment they keep their own batch paths (the
scripted plans checked by the validator; the LLM's attempts, re-asks, truncation budget and
concurrency of :mod:`guidefetch.llm.online`), so their records are the ones the CLI writes.

With ``max_attempts > 1`` a rejected answer is re-asked as an LLM's is: the next request's
``messages`` end with the rejected text and a user turn listing the validator's messages
(``request.feedback`` holds them too). A planner that raises, or returns something other than a
``str``, stops the experiment with :class:`~guidefetch.errors.PlannerError` (nothing is simulated
before every plan is made); to record a plan-invalid episode instead, return invalid text (``""``).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import re
import time
from collections.abc import Callable, Mapping, Sequence
from functools import cache
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from guidefetch.errors import ConfigError, PlannerError
from guidefetch.llm.config import ClientConfig
from guidefetch.repairs import RepairRequest  # re-exported: a planner answers plan and repair requests

if TYPE_CHECKING:
    from guidefetch.plans import PlanOutcome

__all__ = ["FunctionPlanner", "LLMPlanner", "PlanRequest", "Planner", "PlannerLike", "RegistryView", "RepairRequest",
           "RobotView",
           "ScriptedPlanner", "as_planner"]

SCRIPTED, ONLINE = "scripted", "online"
# per plan, the LLM clients' default deadline (llm.config.ClientConfig.deadline_s)
DEFAULT_DEADLINE_S: float = ClientConfig.deadline_s
RESERVED_LABELS = (SCRIPTED, ONLINE)
_LABEL_OK = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")


@dataclasses.dataclass(frozen=True)
class RobotView:
    """One registered robot: canonical ``id``, body ``body_class`` (e.g. ``go2``), the skills it can do."""

    id: str
    body_class: str
    capabilities: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class RegistryView:
    """The canonical ids of a scene's registry that a plan uses (``guidefetch registry`` shows all)."""

    scene: str
    robots: tuple[RobotView, ...]
    pickup: str
    """Pickup station id (where the object waits)."""
    final: str
    """Final station id (the shared goal, where the object is delivered)."""
    object: str
    """The task object's id."""
    skills: tuple[str, ...]
    """Permitted skills, in the paper's order: navigate, move, grasp, carry."""

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return tuple(r.id for r in self.robots)

    def robot_for(self, skill: str) -> str:
        """Id of the first robot that can perform ``skill``."""
        for r in self.robots:
            if skill in r.capabilities:
                return r.id
        raise ConfigError(f"scene {self.scene!r}: expected a robot with skill {skill!r}; "
                          f"found {[(r.id, r.capabilities) for r in self.robots]}")

    def registry(self) -> dict[str, Any]:
        """The full registry (aliases, geometry, routes), a fresh copy: ``_core.registry_json``."""
        from guidefetch import _core

        return json.loads(_core.registry_json(self.scene))


@cache
def registry_view(scene: str) -> RegistryView:
    """The :class:`RegistryView` of a registered scene (the same ids the prompt lists)."""
    from guidefetch.llm.prompts import scene_view

    v = scene_view(scene)
    return RegistryView(scene=v.scene, robots=tuple(RobotView(i, c, tuple(caps)) for i, c, caps in v.robots),
                        pickup=v.pickup, final=v.final, object=v.object, skills=tuple(v.skills))


@dataclasses.dataclass(frozen=True)
class PlanRequest:
    """One request for a plan: everything the LLM gets, and the experiment condition it is for."""

    scene: str
    schedule: str
    """``sequential`` or ``parallel``: fixed by the experiment, the plan must follow it; or ``auto``:
    the planner chooses (the prompt states the goal and both admissible structures, the schema
    admits both), and the schedule is read from the plan (:mod:`guidefetch.schedule_choice`)."""
    seed: int
    messages: tuple[Mapping[str, str], ...]
    """Chat messages (``{"role", "content"}``), exactly what an LLM is sent: the system message and
    the schedule-conditioned user prompt, then on a re-ask each rejected answer and its feedback."""
    registry: RegistryView
    schema: Mapping[str, Any]
    """The plan JSON schema of this scene and schedule (``guidefetch.llm.schema.plan_json_schema``;
    for ``auto`` the union of both schedules')."""
    template_id: str
    """Instruction wording: ``t0``..``t3`` (rotated templates, ``seed % 4``) or ``p0``.. (held out)."""
    instruction: str
    """The instruction text inside the user prompt."""
    attempt: int = 1
    """1 for the first request; k for the k-th (re-asks, when the planner's ``max_attempts`` > 1)."""
    feedback: tuple[Mapping[str, str], ...] = ()
    """The validator's errors (``{"rule", "message"}``) of the previous, rejected answer."""
    planner: str = ONLINE
    """The label of the planner asked: the plan source its episode ids name."""

    @property
    def episode_id(self) -> str:
        """The id of the episode this plan is for: an ``online`` episode, named by the planner's
        label (``home-s00-mine-parallel``; ``online`` for the built-in LLM)."""
        return f"{self.scene}-s{self.seed:02d}-{self.planner}-{self.schedule}"

    @property
    def prompt(self) -> str:
        """The messages as one role-tagged text (as the run record stores the first request's)."""
        return "\n\n".join(f"[{m['role']}]\n{m['content']}" for m in self.messages)


class Planner:
    """Base class of plan sources: subclass it and implement :meth:`__call__`, or wrap a function in
    :class:`FunctionPlanner`. Attributes: ``label`` (names the plan source in the records; letters,
    digits, ``_.-``), ``metadata`` (JSON-serializable, stored in every record's ``config.llm``),
    ``max_attempts`` (requests per plan, re-asks included) and ``concurrency`` (plans requested at
    once, from worker threads; records do not depend on it)."""

    label: str = "planner"
    metadata: Mapping[str, Any] = MappingProxyType({})
    max_attempts: int = 1
    concurrency: int = 1

    def __call__(self, request: PlanRequest) -> str:
        """The raw plan text for ``request`` (any text: it is parsed and validated like an LLM's)."""
        raise NotImplementedError(f"{type(self).__name__} must implement __call__(request) -> str")

    def __repr__(self) -> str:
        meta = f", metadata={dict(self.metadata)!r}" if self.metadata else ""
        return f"{type(self).__name__}(label={self.label!r}{meta})"


PlannerLike = Planner | Callable[[PlanRequest], str]
"""What ``Experiment(planner=...)`` accepts: a :class:`Planner`, or a function of a request."""


def check_label(label: Any, what: str = "planner label") -> str:
    if not isinstance(label, str) or not _LABEL_OK.match(label):
        raise ConfigError(f"{what}: expected 1-64 letters, digits, '_', '.', '-' (starting with a letter or "
                          f"digit), found {label!r}")
    return label


def _check_metadata(metadata: Any, label: str) -> dict[str, Any]:
    if metadata is None:
        return {}
    if not isinstance(metadata, Mapping):
        raise ConfigError(f"planner {label!r} metadata: expected a dict, found {type(metadata).__name__}")
    try:
        return json.loads(json.dumps(dict(metadata), allow_nan=False, sort_keys=True))
    except (TypeError, ValueError) as e:
        raise ConfigError(f"planner {label!r} metadata: expected JSON-serializable values (it is stored in "
                          f"every record), found {dict(metadata)!r:.120} ({e})") from None


def _check_count(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{what}: expected an integer >= 1, found {value!r}")
    return value


class FunctionPlanner(Planner):
    """A function ``(PlanRequest) -> str`` as a named :class:`Planner`."""

    def __init__(self, fn: Callable[[PlanRequest], str], label: str, metadata: Mapping[str, Any] | None = None,
                 max_attempts: int = 1, concurrency: int = 1):
        if not callable(fn):
            raise ConfigError(f"planner: expected a callable (PlanRequest) -> str, found {type(fn).__name__}")
        self.fn = fn
        self.label = check_label(label)
        self.metadata = MappingProxyType(_check_metadata(metadata, self.label))
        self.max_attempts = _check_count(max_attempts, f"planner {self.label!r} max_attempts")
        self.concurrency = _check_count(concurrency, f"planner {self.label!r} concurrency")

    def __call__(self, request: PlanRequest) -> str:
        return self.fn(request)


class ScriptedPlanner(Planner):
    """The scripted reference plan of the scene and schedule (``_core.scripted_plan_json``). For
    ``auto``, the scripted plan of the schedule of smaller estimated makespan under the default
    controller and gates (:func:`guidefetch.schedule_choice.scripted_auto_plan`; inside an
    experiment, the run's own controller and gates decide)."""

    label = SCRIPTED

    def __call__(self, request: PlanRequest) -> str:
        from guidefetch import _core
        from guidefetch.repairs import RepairRequest, scripted_repair
        from guidefetch.vocab import AUTO

        if isinstance(request, RepairRequest):      # a repair (--replan): the reference repair policy
            return scripted_repair(request)
        if request.schedule == AUTO:
            from guidefetch.schedule_choice import scripted_auto_plan

            return scripted_auto_plan(request.scene)[0]
        return _core.scripted_plan_json(request.scene, request.schedule)


class LLMPlanner(Planner):
    """An LLM: an OpenAI-compatible or Ollama server, or the embedded model (no endpoint).

    Called directly, one chat request of ``request.messages`` (with ``request.schema`` when the
    config sends the schema) and its text. In an experiment its episodes are planned by
    :func:`guidefetch.llm.online.instantiate_online_plans` (attempts, re-asks, truncation,
    concurrency), so the records are the command line's. ``config`` defaults to
    :meth:`LLMConfig.from_env() <guidefetch.configs.LLMConfig.from_env>`."""

    label = ONLINE

    def __init__(self, config: Any = None):
        from guidefetch.llm.config import ClientConfig, LLMConfig

        if config is None:
            config = LLMConfig.from_env()
        elif not isinstance(config, ClientConfig):
            raise ConfigError(f"LLMPlanner: expected an LLMConfig, found {type(config).__name__}")
        self.config = config
        self.max_attempts = config.max_attempts
        self.concurrency = config.workers
        self._client: Any = None

    @property
    def metadata(self) -> Mapping[str, Any]:   # type: ignore[override]
        return MappingProxyType(self.config.plan_source())

    def __call__(self, request: PlanRequest) -> str:
        from guidefetch.llm.clients import Deadline, make_client

        if self._client is None:
            self._client = make_client(self.config)
        schema = dict(request.schema) if self.config.use_schema else None
        res = self._client.chat([dict(m) for m in request.messages], schema, self.config.max_tokens,
                                Deadline(self.config.deadline_s))
        return res.text

    def __repr__(self) -> str:
        return f"LLMPlanner({self.config!r})"


def as_planner(obj: Any, label: str | None = None, metadata: Mapping[str, Any] | None = None) -> Planner:
    """A :class:`Planner` from what ``Experiment(planner=...)`` accepts. A plain function needs a
    ``label`` (the experiment's ``provenance``); a :class:`Planner` keeps its own, which ``label``
    must then match."""
    if isinstance(obj, Planner):
        if label is not None and label != obj.label:
            raise ConfigError(f"planner {obj!r} is labelled {obj.label!r}, but provenance names {label!r}: "
                              "use one label")
        if metadata is not None:
            raise ConfigError(f"planner {obj!r}: metadata belongs to the Planner object (its .metadata)")
        return obj
    if not callable(obj):
        raise ConfigError(f"planner: expected a callable (PlanRequest) -> str or a Planner, found "
                          f"{type(obj).__name__} {obj!r:.60}")
    own = getattr(obj, "label", None)
    if label is None and own is None:
        name = getattr(obj, "__name__", type(obj).__name__)
        raise ConfigError(f"planner {name}: name its plan source, e.g. Experiment(planner={name}, "
                          f"provenance='my-planner'), or pass FunctionPlanner({name}, label='my-planner')")
    if label is not None and own is not None and own != label:
        raise ConfigError(f"planner is labelled {own!r}, but provenance names {label!r}: use one label")
    name = label if label is not None else str(own)
    return FunctionPlanner(obj, label=name, metadata=metadata if metadata is not None
                           else getattr(obj, "metadata", None),
                           max_attempts=getattr(obj, "max_attempts", 1), concurrency=getattr(obj, "concurrency", 1))


# ------------------------------------------------------------------------------------ the batch path

def plan_source(planner: Planner, templates: str = "rotated") -> dict[str, Any]:
    """The run's ``config.llm`` for a custom planner: part of the run's configuration (a resume
    with another planner label, metadata, attempts or wording is refused)."""
    label = check_label(planner.label)
    return {"api": "planner", "planner": label, "metadata": _check_metadata(planner.metadata, label),
            "max_attempts": _check_count(planner.max_attempts, f"planner {label!r} max_attempts"),
            "templates": templates, "protocol": f"planner:{label}"}


def _ask(planner: Planner, req: PlanRequest, seconds: float) -> tuple[str | None, float]:
    """The planner's text and its latency; ``None`` when it did not answer within ``seconds``."""
    from guidefetch.calls import call_with_deadline

    try:
        answered, text, latency = call_with_deadline(lambda: planner(req), seconds,
                                                     name=f"guidefetch-planner-{req.episode_id}")
    except Exception as e:   # noqa: BLE001 - any failure of user code, reported with its episode
        raise PlannerError(f"planner {planner.label!r} raised {type(e).__name__} for episode {req.episode_id} "
                           f"(attempt {req.attempt}): {e}; nothing was simulated (return invalid text, e.g. '', "
                           "to record a plan-invalid episode instead)") from e
    if not answered:
        return None, latency
    if not isinstance(text, str):
        raise PlannerError(f"planner {planner.label!r} returned {type(text).__name__} for episode {req.episode_id}; "
                           f"expected the raw plan text (str), e.g. json.dumps(plan)")
    return text, latency


def plan_episode(planner: Planner, scene: str, seed: int, schedule: str, templates: str = "rotated",
                 deadline_s: float = DEFAULT_DEADLINE_S) -> PlanOutcome:
    """One plan of a custom planner, through the same parser, normalizer and validator as an LLM's
    answer; returns its :class:`~guidefetch.plans.PlanOutcome` (with the record's
    ``llm`` section). ``deadline_s`` bounds the whole plan, every attempt included (the LLM
    clients' ``deadline_s``): a call still running at the deadline is abandoned and the episode is
    plan-invalid, its attempt an ``error`` with the rule ``plan.deadline``."""
    from guidefetch import _core
    from guidefetch.llm.online import attempt_record, auto_choice, canonical_json, scripted_reference, validate_for
    from guidefetch.llm.prompts import build_prompt, reask_message
    from guidefetch.llm.schema import plan_json_schema
    from guidefetch.llm.templates import PARAPHRASES
    from guidefetch.plans import PlanOutcome

    started = time.monotonic()
    para = seed % len(PARAPHRASES[schedule]) if templates == "heldout" else None
    prompt = build_prompt(scene, schedule, seed, paraphrase=para)
    schema = plan_json_schema(scene, schedule)
    view = registry_view(scene)
    messages = [dict(m) for m in prompt.messages]
    attempts: list[dict] = []
    verdict: dict | None = None
    last_raw: str | None = None
    feedback: list[dict] = []
    nearest: str | None = None      # auto: the schedule read from the last answer
    for k in range(1, planner.max_attempts + 1):
        req = PlanRequest(scene=scene, schedule=schedule, seed=seed, messages=tuple(dict(m) for m in messages),
                          registry=view, schema=copy.deepcopy(schema), template_id=prompt.template_id,
                          instruction=prompt.instruction, attempt=k, feedback=tuple(dict(e) for e in feedback),
                          planner=planner.label)
        text, latency = _ask(planner, req, deadline_s - (time.monotonic() - started))
        if text is None:
            late = {"rule": "plan.deadline",
                    "message": f"planner {planner.label!r} did not answer attempt {k} within the deadline of "
                               f"{deadline_s:g} s per plan (llm deadline_s); the call was abandoned"}
            attempts.append(attempt_record(None, latency, None, None, None, "error", [late]))
            feedback = [late]
            break
        last_raw = text
        v = validate_for(text, scene, schedule)
        nearest = v["schedule"]
        attempts.append(attempt_record(text, latency, None, None, None, "accepted" if v["accepted"] else "rejected",
                                 v["errors"]))
        if v["accepted"]:
            verdict = v
            break
        feedback = list(v["errors"])
        messages += [{"role": "assistant", "content": text}, {"role": "user", "content": reask_message(v["errors"])}]
    llm = {"model": planner.label, "endpoint": f"planner://{planner.label}", "client": "planner",
           "prompt": prompt.text, "prompt_sha256": prompt.sha256, "template_id": prompt.template_id,
           "attempts": attempts, "fallback": False, "replay": False}
    choice = auto_choice(schedule, nearest)
    if verdict is None:
        return PlanOutcome(False, last_raw, None, feedback, None, "", llm=llm, agreement_with_scripted=False,
                           plan_s=time.monotonic() - started, schedule_choice=choice)
    normalized = verdict["plan"]
    run_schedule = verdict["schedule"]
    compiled = _core.compile_plan(canonical_json(normalized), run_schedule)
    return PlanOutcome(True, last_raw, normalized, [], verdict.get("levels"), compiled, llm=llm,
                       agreement_with_scripted=canonical_json(normalized) == scripted_reference(scene, run_schedule),
                       plan_s=time.monotonic() - started, schedule_choice=choice)


def plan_episodes(episodes: Sequence[Any], planner: Planner, templates: str = "rotated",
                  progress: bool = True, deadline_s: float = DEFAULT_DEADLINE_S,
                  on_done: Callable[[Any, PlanOutcome], None] | None = None) -> dict[tuple, PlanOutcome]:
    """Plans of ``planner`` for ``episodes`` (``runner.store.Episode``), keyed by episode key, made
    ``planner.concurrency`` at a time; the outcomes do not depend on the concurrency. Each plan has
    ``deadline_s`` (:func:`plan_episode`); ``on_done(episode, outcome)`` runs as each plan is made.
    Ctrl-C stops at once at any concurrency: calls in flight are abandoned (``guidefetch.calls``)."""
    from tqdm import tqdm

    from guidefetch.calls import map_interruptible

    out: dict[tuple, PlanOutcome] = {}
    if not episodes:
        return out
    workers = max(1, min(planner.concurrency, len(episodes)))
    with tqdm(total=len(episodes), desc=f"plans ({planner.label})", unit="plan", disable=not progress,
              dynamic_ncols=True, mininterval=1.0) as bar:
        def done(i: int, outcome: PlanOutcome) -> None:
            bar.update(1)
            if on_done is not None:
                on_done(episodes[i], outcome)

        made = map_interruptible(plan_episode, [(planner, e.scene, e.seed, e.schedule, templates, deadline_s)
                                                for e in episodes], workers, done, name="guidefetch-planner")
    for e, outcome in zip(episodes, made):
        out[e.key] = outcome
    return out
