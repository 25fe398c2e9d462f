"""GuideFetch: reference harness for heterogeneous guide-and-fetch missions.

plan → validate → compile → execute (gates, state machines) → record → analyze.
The Rust core lives in ``guidefetch._core``; ``guidefetch.sim`` steps the worlds,
``guidefetch.llm`` instantiates online plans, ``guidefetch.analysis`` makes the tables.

The research API (``docs/API.md``): :class:`Experiment` → :meth:`Experiment.run` → :class:`Run`
(``records``, ``tables()``, ``summary()``), :func:`load_run`; typed configurations
:class:`GateConfig`, :class:`ControllerConfig`, :class:`LLMConfig`; plan sources
:class:`PlanRequest`, :class:`RepairRequest`, :class:`Planner`, :class:`FunctionPlanner`, :class:`ScriptedPlanner`,
:class:`LLMPlanner`; scenes from files, :class:`Scene` (``docs/SCENES.md``). They are imported on
first use, so ``import guidefetch`` stays light.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from guidefetch import _core
from guidefetch.errors import (
    ConfigError,
    GuideFetchError,
    PlannerError,
    PlanParseError,
    PlanValidationError,
    RecordError,
    RegistryError,
    SceneError,
    ShapeError,
)
from guidefetch.vocab import PROVENANCES, SCENES, SCHEDULES

if TYPE_CHECKING:
    # for type checkers: the lazily imported public names (``_LAZY``), re-exported
    from guidefetch.api import Experiment as Experiment
    from guidefetch.api import Run as Run
    from guidefetch.api import load_run as load_run
    from guidefetch.configs import GateConfig as GateConfig
    from guidefetch.configs import LLMConfig as LLMConfig
    from guidefetch.planners import FunctionPlanner as FunctionPlanner
    from guidefetch.planners import LLMPlanner as LLMPlanner
    from guidefetch.planners import Planner as Planner
    from guidefetch.planners import PlanRequest as PlanRequest
    from guidefetch.planners import RegistryView as RegistryView
    from guidefetch.planners import RepairRequest as RepairRequest
    from guidefetch.planners import ScriptedPlanner as ScriptedPlanner
    from guidefetch.scenes.scene import Scene as Scene
    from guidefetch.sim.backends.warp.settings import WarpSettings as WarpSettings
    from guidefetch.sim.control.controllers import ControllerConfig as ControllerConfig

__version__ = _core.__version__

# public name -> module that defines it (imported lazily, PEP 562)
_LAZY = {
    "Experiment": "guidefetch.api", "Run": "guidefetch.api", "load_run": "guidefetch.api",
    "GateConfig": "guidefetch.configs", "LLMConfig": "guidefetch.configs",
    "ControllerConfig": "guidefetch.sim.control.controllers",
    "PlanRequest": "guidefetch.planners", "RepairRequest": "guidefetch.planners",
    "Planner": "guidefetch.planners", "FunctionPlanner": "guidefetch.planners",
    "ScriptedPlanner": "guidefetch.planners", "LLMPlanner": "guidefetch.planners",
    "RegistryView": "guidefetch.planners",
    "Scene": "guidefetch.scenes.scene",
    "WarpSettings": "guidefetch.sim.backends.warp.settings",
}


_SUBMODULES = ("api", "configs", "planners", "scene")


def __getattr__(name: str) -> Any:
    import importlib

    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"guidefetch.{name}")
    raise AttributeError(f"module 'guidefetch' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | set(_SUBMODULES))


__all__ = [
    "ConfigError", "GuideFetchError", "PlannerError", "PlanParseError", "PlanValidationError", "RecordError",
    "RegistryError", "SceneError", "ShapeError", "SCENES", "SCHEDULES", "PROVENANCES", "__version__", *_LAZY,
]
