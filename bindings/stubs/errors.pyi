# --- exceptions (bindings/src/errors.rs): created when the extension loads, re-exported by
# guidefetch.errors (their __module__), which is where to import them from.

class GuideFetchError(Exception):
    """Base class of every error raised by guidefetch."""

    violations: list[dict]
    """[{"rule": str, "message": str}], the records the CLI prints."""

    def __init__(self, message: str, violations: list[dict] | None = None) -> None: ...
    @property
    def rules(self) -> list[str]:
        """Rule ids of ``violations``, in order."""

class PlanParseError(GuideFetchError, ValueError):
    """Raw text is not exactly one well-formed plan object (rules ``parse.*``, ``schema.*``)."""

class PlanValidationError(GuideFetchError, ValueError):
    """The plan parsed but violates registry, capability or schedule rules."""

class RegistryError(GuideFetchError, KeyError):
    """Unknown scene or malformed registry data (str() is the plain message, not its repr)."""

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
