"""Python exceptions for every core error kind, all under :class:`GuideFetchError`.

The Rust bindings raise these (``bindings/src/errors.rs``). Each carries ``violations``:
a list of ``{"rule": ..., "message": ...}`` dicts, the same records the CLI prints.
"""
from __future__ import annotations


class GuideFetchError(Exception):
    """Base class of every error raised by guidefetch."""

    def __init__(self, message: str, violations: list[dict] | None = None):
        super().__init__(message)
        self.violations: list[dict] = list(violations or [])

    @property
    def rules(self) -> list[str]:
        return [v["rule"] for v in self.violations]


class PlanParseError(GuideFetchError, ValueError):
    """Raw text is not exactly one well-formed plan object (rules ``parse.*``, ``schema.*``)."""


class PlanValidationError(GuideFetchError, ValueError):
    """The plan parsed but violates registry, capability or schedule rules."""


class RegistryError(GuideFetchError, KeyError):
    """Unknown scene or malformed registry data."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return Exception.__str__(self)


class SceneError(RegistryError):
    """A scene's files (registry and layout, docs/SCENES.md) are unreadable, malformed or describe
    a scene the harness cannot run. Every violation also names the field it is about:
    ``{"rule": "scene.*", "field": "layout.support.height_m", "message": "layout.support.height_m: ..."}``."""

    @property
    def fields(self) -> list[str]:
        return [v.get("field", "") for v in self.violations]


class ConfigError(GuideFetchError, ValueError):
    """Invalid configuration value."""


class ShapeError(GuideFetchError, ValueError):
    """Array shape or dtype mismatch at the batch boundary."""


class RecordError(GuideFetchError):
    """Run-record (de)serialization or schema-version problem."""


class BackendUnavailable(GuideFetchError, RuntimeError):
    """A simulation backend (e.g. warp without a GPU) cannot run here."""


class BackendError(GuideFetchError, RuntimeError):
    """A simulation backend hit a condition that makes its physics wrong (e.g. a buffer overflow)."""
