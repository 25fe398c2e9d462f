"""Python exceptions for every core error kind, all under :class:`GuideFetchError`.

The classes are created by the Rust extension when it loads (``bindings/src/errors.rs``) and
re-exported here, so the exceptions the bindings raise and the ones Python code raises or catches
are the same objects, and a raise in Rust needs no Python lookup.

Each carries ``violations``: a list of ``{"rule": ..., "message": ...}`` dicts, the same records
the CLI prints; ``rules`` lists their rule ids. Python code raises them as
``ConfigError(message)`` or ``GuideFetchError(message, violations=[...])`` and may subclass them.

Bases: ``PlanParseError``, ``PlanValidationError``, ``ConfigError`` and ``ShapeError`` are also
``ValueError``; ``RegistryError`` is also a ``KeyError`` (its ``str()`` is the plain message);
``BackendUnavailable`` and ``BackendError`` are also ``RuntimeError``.
"""
from __future__ import annotations

from guidefetch._core import (
    BackendError,
    BackendUnavailable,
    ConfigError,
    GuideFetchError,
    PlanParseError,
    PlanValidationError,
    RecordError,
    RegistryError,
    ShapeError,
)

__all__ = [
    "BackendError", "BackendUnavailable", "ConfigError", "GuideFetchError", "PlanParseError",
    "PlanValidationError", "RecordError", "RegistryError", "ShapeError",
]
