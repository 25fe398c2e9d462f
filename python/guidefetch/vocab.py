"""The harness's shared vocabularies, built once from the Rust core (``guidefetch._core``).

Every mode code, route id, robot id and snapshot column that Python uses comes from here, and
here comes from ``_core``: nothing is typed out a second time. ``tests/test_vocab.py`` ties each
one to its Rust source.

- :class:`Mode`: executor mode codes (``_core.MODES``), an :class:`enum.IntEnum`.
- :data:`ROUTES`: route names, index = route id (``_core.ROUTES``); :data:`ROUTE` maps name → id.
- :data:`ROBOTS`: robot names, index = robot id (``_core.ROBOTS``).
- :data:`SNAPSHOT_FIELDS`: snapshot column names (``_core.SNAPSHOT_FIELDS``); :class:`Field` maps
  each to its column index (vector fields such as ``object_x..z`` by their first component too,
  e.g. ``Field.OBJECT``).
"""
from __future__ import annotations

import enum

from guidefetch import _core

Mode = enum.IntEnum("Mode", dict(_core.MODES))  # type: ignore[misc]
Mode.__doc__ = "Executor mode codes (``guidefetch._core.MODES``)."

ROUTES: tuple[str, ...] = tuple(_core.ROUTES)
ROUTE: dict[str, int] = {name: i for i, name in enumerate(ROUTES)}
NROUTE: int = len(ROUTES)
ROBOTS: tuple[str, ...] = tuple(_core.ROBOTS)
SNAPSHOT_FIELDS: tuple[str, ...] = tuple(_core.SNAPSHOT_FIELDS)
NFIELD: int = len(SNAPSHOT_FIELDS)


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

__all__ = ["Mode", "ROUTES", "ROUTE", "NROUTE", "ROBOTS", "SNAPSHOT_FIELDS", "NFIELD", "Field"]
