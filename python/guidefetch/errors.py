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

The LLM layer's two errors and the planner error are Python subclasses of the same base: :class:`LLMRequestError` (a
chat request failed after its bounded retries), :class:`LLMUnavailable` (no model can answer) and
:class:`PlannerError` (a custom planner failed); :class:`SceneError`, a :class:`RegistryError`, is a
scene file's.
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


class LLMRequestError(GuideFetchError):
    """A chat request failed after its bounded retries; ``violations`` holds every error seen
    (rule ids ``llm.*``), ``latency_s`` the time spent."""

    def __init__(self, message: str, violations: list[dict], latency_s: float):
        super().__init__(message, violations)
        self.latency_s = latency_s

    @property
    def rule(self) -> str:
        return self.violations[-1]["rule"] if self.violations else "llm.error"


class LLMUnavailable(GuideFetchError, RuntimeError):
    """No model can answer: the embedded model is not installed and no endpoint is configured."""


class SceneError(RegistryError):
    """A scene's files (registry and layout, docs/SCENES.md) are unreadable, malformed or describe
    a scene the harness cannot run. Every violation also names the field it is about:
    ``{"rule": "scene.*", "field": "layout.support.height_m", "message": "layout.support.height_m: ..."}``."""

    @property
    def fields(self) -> list[str]:
        return [v.get("field", "") for v in self.violations]


class PlannerError(GuideFetchError, RuntimeError):
    """A plan source (a planner given to :class:`guidefetch.Experiment`) raised or returned
    something other than the raw plan text; the message names the planner and the episode."""


__all__ = [
    "BackendError", "BackendUnavailable", "ConfigError", "GuideFetchError", "LLMRequestError", "LLMUnavailable",
    "PlanParseError", "PlanValidationError", "PlannerError", "RecordError", "RegistryError", "SceneError",
    "ShapeError",
]
