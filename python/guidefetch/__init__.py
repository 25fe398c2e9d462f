"""GuideFetch: reference harness for heterogeneous guide-and-fetch missions.

plan → validate → compile → execute (gates, state machines) → record → analyze.
The Rust core lives in ``guidefetch._core``; ``guidefetch.sim`` steps the worlds,
``guidefetch.llm`` instantiates online plans, ``guidefetch.analysis`` makes the tables.
"""
from guidefetch import _core
from guidefetch.errors import (
    ConfigError,
    GuideFetchError,
    PlanParseError,
    PlanValidationError,
    RecordError,
    RegistryError,
    SceneError,
    ShapeError,
)
from guidefetch.scene import Scene

__version__ = _core.__version__
SCENES = ("home", "supermarket", "hospital")
SCHEDULES = ("sequential", "parallel")
PROVENANCES = ("scripted", "online")

__all__ = [
    "ConfigError", "GuideFetchError", "PlanParseError", "PlanValidationError", "RecordError",
    "RegistryError", "Scene", "SceneError", "ShapeError", "SCENES", "SCHEDULES", "PROVENANCES", "__version__",
]
