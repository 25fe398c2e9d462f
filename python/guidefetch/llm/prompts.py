"""Schedule-conditioned prompts (paper §4.1): what the planner model is told, byte for byte.

A prompt lists the available robots with their capability sets, the four permitted skills, the
registered targets of the scene (from ``_core.registry_json``), the selected schedule with its
required structure in words, and the required JSON format. The schedule is an experimental
condition chosen before prompting; the model does not pick it, except under the schedule ``auto``
(:mod:`guidefetch.schedule_choice`): that prompt states the goal (finish as soon as possible),
lists the registered route lengths, and describes both admissible structures as "Structure A" and
"Structure B" without naming a schedule; the model picks one. The instruction wording comes from
:mod:`guidefetch.llm.templates` (``seed % 4``), a held-out paraphrase, or free text.

``Prompt.text`` is what the run record stores as ``prompt`` and hashes into ``prompt_sha256``.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from functools import cache

from guidefetch import vocab
from guidefetch.errors import ConfigError, RegistryError
from guidefetch.llm.templates import CUSTOM_TEMPLATE_ID, N_TEMPLATES, PARAPHRASES, TEMPLATES, paraphrase_id, template_id
from guidefetch.vocab import AUTO, SCHEDULE_REQUESTS, SCHEDULES

# the mission vocabulary, in the core's (paper §3) order
SKILLS = vocab.SKILLS

SYSTEM_MESSAGE = (
    "You are the mission planner of a two-robot guide-and-fetch team. You turn one instruction into "
    "exactly four action records. You answer with one JSON object and nothing else."
)

STRUCTURE_IN_WORDS = {
    "parallel": (
        "exactly four actions in three steps. Step 1 holds two actions that start together: the guider "
        "navigates to the final station and the fetcher moves to the pickup station. Step 2: the fetcher "
        "grasps the object. Step 3: the fetcher carries the object to the final station."
    ),
    "sequential": (
        "exactly four actions, all by the fetcher, one per step. Step 1: the fetcher moves to the final "
        "station. Step 2: the fetcher moves to the pickup station. Step 3: the fetcher grasps the object. "
        "Step 4: the fetcher carries the object to the final station. The guider gets no action."
    ),
}

# the auto prompt's two admissible structures, in SCHEDULES order, named only by letter
AUTO_STRUCTURES = tuple(zip(("A", "B"), SCHEDULES))
AUTO_CHOICE_WORDS = ("Choose the structure that you expect to complete the whole mission (the final station "
                     "visited and the object delivered there) in the shortest time, and give its four actions.")
# how the auto prompt names each registered route (the robots start apart, at their own start poses)
ROUTE_WORDS = {
    "guider.start_final": "guider: its start to the final station",
    "fetcher.start_final": "fetcher: its start to the final station",
    "fetcher.final_pickup": "fetcher: final station to pickup station",
    "fetcher.start_pickup": "fetcher: its start to the pickup station",
    "fetcher.pickup_final": "fetcher: pickup station to final station",
}

REASK_HEADER = "Your previous answer was rejected by the plan validator:"
REASK_FOOTER = "Reply with one corrected JSON object in the required format and nothing else."


@dataclass(frozen=True)
class SceneView:
    """The parts of a scene registry a prompt and a schema need (canonical ids only)."""

    scene: str
    robots: tuple[tuple[str, str, tuple[str, ...]], ...]  # (id, class, capabilities)
    pickup: str
    final: str
    object: str
    skills: tuple[str, ...]

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return tuple(r[0] for r in self.robots)

    @property
    def targets(self) -> tuple[str, ...]:
        return (self.pickup, self.final, self.object)


def _one_of_kind(items: list[dict], kind: str, where: str) -> str:
    found = [s["id"] for s in items if s.get("kind") == kind]
    if len(found) != 1:
        raise RegistryError(f"{where}: expected exactly one {kind!r} entry, found {found}")
    return found[0]


@cache
def scene_view(scene: str) -> SceneView:
    from guidefetch import _core

    reg = json.loads(_core.registry_json(scene))
    where = f"registry of scene {scene!r}"
    try:
        robots = tuple((r["id"], r.get("class", ""), tuple(r["capabilities"])) for r in reg["robots"])
        stations = reg["stations"]
        objects = reg["objects"]
    except (KeyError, TypeError) as e:
        raise RegistryError(f"{where}: expected robots/stations/objects, missing {e}") from None
    if len(objects) != 1:
        raise RegistryError(f"{where}: expected exactly one task object, found {[o.get('id') for o in objects]}")
    skills = tuple(s["id"] if isinstance(s, dict) else s for s in reg.get("skills", SKILLS))
    if set(skills) != set(SKILLS):
        raise RegistryError(f"{where}: expected skills {list(SKILLS)}, found {list(skills)}")
    return SceneView(
        scene=scene, robots=robots,
        pickup=_one_of_kind(stations, "pickup", where),
        final=_one_of_kind(stations, "final", where),
        object=objects[0]["id"],
        skills=tuple(s for s in SKILLS),  # paper order, not registry order
    )


def _readable(ident: str) -> str:
    return ident.replace("_", " ")


def instruction_for(view: SceneView, schedule: str, seed: int = 0, instruction: str | None = None,
                    paraphrase: int | None = None) -> tuple[str, str]:
    """(instruction text, template_id): ``t{seed % 4}``, ``p{K}`` or ``custom``."""
    check_schedule(schedule)
    if instruction is not None:
        if not instruction.strip():
            raise ConfigError("instruction: expected non-empty text, found an empty string")
        return instruction.strip(), CUSTOM_TEMPLATE_ID
    fill = dict(final=_readable(view.final), pickup=_readable(view.pickup), object=_readable(view.object))
    if paraphrase is not None:
        table = PARAPHRASES[schedule]
        if not 0 <= paraphrase < len(table):
            raise ConfigError(f"paraphrase: expected 0..{len(table) - 1} for schedule {schedule!r}, "
                              f"found {paraphrase}")
        return table[paraphrase].format(**fill), paraphrase_id(paraphrase)
    k = seed % N_TEMPLATES
    return TEMPLATES[schedule][k].format(**fill), template_id(k)


def check_schedule(schedule: str) -> None:
    if schedule not in SCHEDULE_REQUESTS:
        raise ConfigError(f"schedule: expected one of {', '.join(SCHEDULE_REQUESTS)}, found {schedule!r}")


def _schedule_lines(view: SceneView, schedule: str) -> list[str]:
    """The prompt's schedule section: the selected schedule and its structure, or for ``auto`` the
    route lengths and both admissible structures, neutrally lettered."""
    if schedule != AUTO:
        return [f"Selected schedule: {schedule} (fixed by the experiment; do not change it).",
                f"Required structure: {STRUCTURE_IN_WORDS[schedule]}"]
    from guidefetch.schedule_choice import route_lengths_m

    lengths = route_lengths_m(view.scene)
    return ["Registered routes (path length):",
            *[f"- {ROUTE_WORDS[r]}: {lengths[r]:.2f} m" for r in ROUTE_WORDS],
            "",
            "Admissible structures (exactly one of them):",
            *[f"- Structure {letter}: {STRUCTURE_IN_WORDS[s]}" for letter, s in AUTO_STRUCTURES],
            AUTO_CHOICE_WORDS]


def render_user_message(view: SceneView, schedule: str, instruction: str) -> str:
    robot_lines = "\n".join(f"- {rid} ({cls}): can {', '.join(caps)}" if cls else f"- {rid}: can {', '.join(caps)}"
                            for rid, cls, caps in view.robots)
    steps = ("1..3" if schedule == "parallel" else "1..4" if schedule == "sequential"
             else "1..3 or 1..4, as the structure says")
    return "\n".join([
        f"Instruction: {instruction}",
        "",
        "Available robots (id, body, skills it can perform):",
        robot_lines,
        "",
        f"Permitted skills: {', '.join(view.skills)}.",
        "",
        "Registered targets (use these ids exactly):",
        f"- {view.pickup}: pickup station, where the {view.object} waits",
        f"- {view.final}: final station, the shared goal",
        f"- {view.object}: the task object",
        "",
        *_schedule_lines(view, schedule),
        "",
        "Required JSON format: one JSON object, no prose, no code fences:",
        '{"actions": [{"step": <integer>, "robot": "<robot id>", "skill": "<skill>", '
        '"target": "<target id>", "params": {}}, ...]}',
        f'"step" is the integer dependency level {steps}. Only carry has parameters: '
        '"params": {"destination": "<final station id>"}; every other action has "params": {}.',
    ])


@dataclass(frozen=True)
class Prompt:
    scene: str
    schedule: str
    template_id: str  # t0..t3, p0.., custom
    instruction: str
    messages: tuple[dict, ...]  # chat messages of the first request

    @property
    def text(self) -> str:
        """The stored prompt: every message of the first request, role-tagged."""
        return "\n\n".join(f"[{m['role']}]\n{m['content']}" for m in self.messages)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()


def build_prompt(scene: str, schedule: str, seed: int = 0, instruction: str | None = None,
                 paraphrase: int | None = None) -> Prompt:
    view = scene_view(scene)
    text, tid = instruction_for(view, schedule, seed, instruction, paraphrase)
    messages = (
        {"role": "system", "content": SYSTEM_MESSAGE},
        {"role": "user", "content": render_user_message(view, schedule, text)},
    )
    return Prompt(scene=scene, schedule=schedule, template_id=tid, instruction=text, messages=messages)


def reask_message(errors: list[dict]) -> str:
    """The user turn appended after a rejected answer: every validation message, then the ask."""
    lines = [REASK_HEADER]
    lines += [f"- [{e.get('rule', 'error')}] {e.get('message', '')}" for e in errors]
    lines.append(REASK_FOOTER)
    return "\n".join(lines)
