"""The harness's shared vocabularies, built once from the Rust core (``guidefetch._core``).

Every mode code, route id, robot id and snapshot column that Python uses comes from here, and
here comes from ``_core``: nothing is typed out a second time. ``tests/test_vocab.py`` ties each
one to its Rust source.

- :class:`Mode`: executor mode codes (``_core.MODES``), an :class:`enum.IntEnum`.
- :data:`ROUTES`: route names, index = route id (``_core.ROUTES``); :data:`ROUTE` maps name → id.
- :data:`ROBOTS`: robot names, index = robot id (``_core.ROBOTS``).
- :class:`Gate`: gate ids (``_core.GATES``, the Rust ``Gate`` enum), a :class:`enum.StrEnum`:
  ``Gate.HOLD_TILT == "hold.tilt"``; its order is the core's.
- :class:`Skill`: the schema's skills (``_core.SKILLS``), a :class:`enum.StrEnum`.
- :data:`SCENES`: the built-in (paper) scenes (``_core.scenes()``); :data:`SCHEDULES` and
  :data:`PROVENANCES`: the paper's two schedules and two plan sources, named here once;
  :data:`AUTO` (``"auto"``): the schedule an experiment may request instead of one of
  :data:`SCHEDULES`, left to the planner (:mod:`guidefetch.schedule_choice`), and
  :data:`SCHEDULE_REQUESTS`: what an experiment's ``schedules`` may name.
- :data:`SNAPSHOT_FIELDS`: snapshot column names (``_core.SNAPSHOT_FIELDS``); :class:`Field` maps
  each to its column index (vector fields such as ``object_x..z`` by their first component too,
  e.g. ``Field.OBJECT``).
"""
from __future__ import annotations

import enum

from guidefetch import _core

Mode = enum.IntEnum("Mode", dict(_core.MODES))  # type: ignore[misc]
Mode.__doc__ = "Executor mode codes (``guidefetch._core.MODES``)."

Gate = enum.StrEnum("Gate", {g.replace(".", "_").upper(): g for g in _core.GATES})  # type: ignore[misc]
Gate.__doc__ = "Gate ids (``guidefetch._core.GATES``): the record's ``first_failed_gate`` and ``failed_checks``."
Skill = enum.StrEnum("Skill", {s.upper(): s for s in _core.SKILLS})  # type: ignore[misc]
Skill.__doc__ = "The plan schema's skills (``guidefetch._core.SKILLS``), in the core's order."

ROUTES: tuple[str, ...] = tuple(_core.ROUTES)
ROUTE: dict[str, int] = {name: i for i, name in enumerate(ROUTES)}
NROUTE: int = len(ROUTES)
ROBOTS: tuple[str, ...] = tuple(_core.ROBOTS)
SKILLS: tuple[str, ...] = tuple(_core.SKILLS)
SNAPSHOT_FIELDS: tuple[str, ...] = tuple(_core.SNAPSHOT_FIELDS)
NFIELD: int = len(SNAPSHOT_FIELDS)
SCENES: tuple[str, ...] = tuple(_core.scenes())
SCHEDULES: tuple[str, ...] = ("sequential", "parallel")
AUTO: str = "auto"
SCHEDULE_REQUESTS: tuple[str, ...] = (*SCHEDULES, AUTO)
PROVENANCES: tuple[str, ...] = ("scripted", "online")


def _field_members() -> dict[str, int]:
    out: dict[str, int] = {}
    for i, name in enumerate(SNAPSHOT_FIELDS):
        out[name.upper()] = i
        for suffix in ("_x", "_qw"):   # the first component of a 3-vector or a quaternion
            if name.endswith(suffix):
                out.setdefault(name[: -len(suffix)].upper() + ("_Q" if suffix == "_qw" else ""), i)
    return out


Field = enum.IntEnum("Field", _field_members())  # type: ignore[misc]
Field.__doc__ = ("Snapshot column indices (``guidefetch._core.SNAPSHOT_FIELDS``); ``OBJECT`` is "
                 "``object_x``'s column, ``OBJECT_Q`` is ``object_qw``'s.")

__all__ = ["Mode", "Gate", "Skill", "SKILLS", "ROUTES", "ROUTE", "NROUTE", "ROBOTS", "SNAPSHOT_FIELDS", "NFIELD",
           "Field", "SCENES", "SCHEDULES", "AUTO", "SCHEDULE_REQUESTS",
           "PROVENANCES"]
