"""Instruction wordings: four rotated templates and held-out paraphrases per schedule.

The four templates of one schedule are semantically equivalent (paper §5.2): same robots, same
subgoals, same order; only the wording changes. Template ``seed % 4`` is used for a seed and is
recorded as ``template_id`` ``t{seed % 4}``. The held-out paraphrases are never used by the runner;
the CLI selects one with ``--paraphrase K`` (recorded as ``p{K}``).

Template ids are strings (the run record's ``template_id``): ``t0``..``t3`` for the rotated
templates, ``p0``.. for held-out paraphrases, ``custom`` for free text given with ``--instruction``.

The schedule ``auto`` (the planner chooses, :mod:`guidefetch.schedule_choice`) has its own
wordings: they state the goal (the final station visited, the object delivered there, the mission
finished as soon as possible) and never name a schedule or say which robot does what.

Placeholders: ``{final}`` final station, ``{pickup}`` pickup station, ``{object}`` task object,
each filled with the readable form of the registered id (``sofa_seat`` → "sofa seat").
"""
from __future__ import annotations

N_TEMPLATES = 4
CUSTOM_TEMPLATE_ID = "custom"


def template_id(k: int) -> str:
    return f"t{k}"


def paraphrase_id(k: int) -> str:
    return f"p{k}"

TEMPLATES: dict[str, tuple[str, ...]] = {
    "parallel": (
        "A visitor is waiting at the {final}. Send the guider to the {final} right away and, at the "
        "same time, have the fetcher go to the {pickup}, pick up the {object} and bring it to the {final}.",
        "Please get the {object} from the {pickup} to the {final}. The guider heads to the {final} "
        "while the fetcher, starting at the same moment, walks to the {pickup}, grasps the {object} "
        "and carries it over to the {final}.",
        "Two jobs run side by side: the guider goes to the {final}; the fetcher fetches the {object} "
        "from the {pickup} and delivers it to the {final}.",
        "Someone at the {final} wants the {object} that sits at the {pickup}. Let the guider lead the "
        "way to the {final} while the fetcher collects the {object} at the {pickup} and carries it to "
        "the {final}.",
    ),
    "sequential": (
        "Use only the fetcher. It first goes to the {final}, then goes to the {pickup}, picks up the "
        "{object} and carries it to the {final}.",
        "The fetcher does everything in order: visit the {final} without the object, return to the "
        "{pickup}, grasp the {object}, and deliver it to the {final}. The guider stays parked.",
        "First check the {final} with the fetcher, then have the fetcher move to the {pickup}, take the "
        "{object} and bring it back to the {final}; one robot, one action at a time.",
        "A person at the {final} needs the {object} from the {pickup}. The fetcher alone walks to the "
        "{final} first, then to the {pickup}, picks up the {object} and carries it to the {final}.",
    ),
    "auto": (
        "A visitor is waiting at the {final}. A robot should reach the {final}, and the {object} at the "
        "{pickup} has to be delivered to the {final}. Finish the mission as soon as possible.",
        "Please get the {object} from the {pickup} to the {final}, and make sure a robot visits the "
        "{final}. Plan the team so that the whole mission ends as early as it can.",
        "The {final} must be visited and the {object} waiting at the {pickup} brought there; choose the "
        "plan that completes both in the shortest time.",
        "Someone at the {final} wants the {object} that sits at the {pickup}. Have the {final} visited "
        "and the {object} delivered to it, in the least total time.",
    ),
}

PARAPHRASES: dict[str, tuple[str, ...]] = {
    "parallel": (
        "While the guider makes its way to the {final}, the fetcher should already be heading to the "
        "{pickup} to grab the {object} and then bring it to the {final}.",
        "Split the work: guider to the {final}; fetcher picks the {object} up at the {pickup} and "
        "drops it off at the {final}. Both start now.",
        "I am sitting at the {final}. Have the guide robot come to me and, in parallel, let the fetch "
        "robot get the {object} from the {pickup} and deliver it here.",
    ),
    "sequential": (
        "Have the fetcher visit the {final} on its own first; after that it should return to the "
        "{pickup}, grab the {object} and deliver it to the {final}.",
        "One robot only, the fetcher: {final}, then {pickup}, then pick up the {object}, then carry it "
        "to the {final}.",
        "I am sitting at the {final}. Let the fetch robot come by first, then go to the {pickup}, pick "
        "up the {object} and bring it back to me; the guide robot does nothing.",
    ),
    "auto": (
        "Make sure a robot gets to the {final} and that the {object} from the {pickup} ends up at the "
        "{final}, with the mission over as quickly as possible.",
        "Goal: the {final} visited, the {object} moved from the {pickup} to the {final}. Fastest plan wins.",
        "I am sitting at the {final}. Get a robot to me and bring me the {object} from the {pickup}, "
        "whichever way is quickest.",
    ),
}
