"""Typed configurations of an experiment: gate thresholds, controller constants, the LLM plan source.

Units are in the field names (``_m``, ``_s``, ``_deg``, ``_mps``). Each class has a readable
``repr`` (only the fields that differ from the defaults), ``to_json()`` (a plain dict: what the run
records store under ``config.*``) and ``from_json(dict | str)``, and is validated when it is made:
a bad value raises :class:`~guidefetch.errors.ConfigError`, the error the command line raises.

- :class:`GateConfig` — the Rust executor's gate configuration. Its defaults are read from the core
  (``_core.gate_config_json()``, the paper's values) and every value is validated by the core's own
  check (``GateConfig::validate`` in ``core/src/config.rs``, reached through the executor binding),
  so the ranges and the messages are the core's. ``tests/test_api_configs.py`` ties the field list
  to ``gate_config_json()``.
- :class:`~guidefetch.sim.controllers.ControllerConfig` — controller constants of the simulation.
- :class:`LLMConfig` — which model answers online plans and how hard to try
  (a :class:`guidefetch.llm.config.ClientConfig` that chooses its wire format from the endpoint).
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Any, TypeVar

from guidefetch import _core
from guidefetch.errors import ConfigError
from guidefetch.llm.config import ClientConfig, protocol_of
from guidefetch.sim.controllers import ControllerConfig

__all__ = ["ControllerConfig", "GateConfig", "LLMConfig", "core_gate_defaults", "validate_gates"]

_T = TypeVar("_T")


def core_gate_defaults() -> dict[str, float]:
    """The Rust core's default gate configuration (``_core.gate_config_json()``): the paper's values."""
    return {k: float(v) for k, v in json.loads(_core.gate_config_json()).items()}


_DEFAULTS = core_gate_defaults()


def validate_gates(gates: Mapping[str, Any]) -> dict[str, float]:
    """Validate a (partial) gate configuration with the Rust executor's own check and return the full
    configuration in force. Raises :class:`ConfigError` with the core's message (unknown names,
    wrong types, out-of-range values: every problem at once)."""
    import numpy as np

    try:
        text = json.dumps(dict(gates), allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"gates: expected finite numbers, found {dict(gates)!r} ({e})") from None
    ex = _core.Executor([], [], [], [], [], text, np.zeros((0, _core.NROUTE, 2)), 0.005)
    return {k: float(v) for k, v in json.loads(ex.config_json()).items()}


def _load_json_object(obj: Mapping[str, Any] | str, what: str) -> dict[str, Any]:
    if isinstance(obj, str):
        try:
            obj = json.loads(obj)
        except ValueError as e:
            raise ConfigError(f"{what}: expected a JSON object, found {obj!r:.80} ({e})") from None
    if not isinstance(obj, Mapping):
        raise ConfigError(f"{what}: expected a JSON object (a dict), found {type(obj).__name__} {obj!r:.80}")
    return dict(obj)


def compact_repr(obj: Any, defaults: Any = None) -> str:
    """``Name(field=value, ...)`` listing only the dataclass fields that differ from ``defaults``
    (an instance made with no arguments, by default)."""
    cls = type(obj)
    base = cls() if defaults is None else defaults
    parts = [f"{f.name}={getattr(obj, f.name)!r}" for f in dataclasses.fields(obj)
             if f.repr and getattr(obj, f.name) != getattr(base, f.name)]
    return f"{cls.__name__}({', '.join(parts)})"


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected a number, found {type(value).__name__} {value!r:.60}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{where}: expected a finite number, found {value!r}")
    return x


@dataclasses.dataclass(frozen=True, repr=False)
class GateConfig:
    """Completion thresholds, grasp-phase durations and timeouts of the executor (paper §3, §4.3–4.4).

    The defaults are the paper's (read from the Rust core); ``GateConfig()`` is the paper
    configuration. Override any subset: ``GateConfig(tilt_max_deg=10.0)``. The core validates every
    value when the config is made (``ConfigError`` names each bad field with what it expected).
    Written into every run record as ``config.gates`` (:meth:`to_json`).
    """

    # --- completion thresholds (paper §4.3) ---
    arrival_radius_m: float = _DEFAULTS["arrival_radius_m"]
    """Navigate / move / carry arrival: root xy within this distance of the route's final waypoint."""
    lift_min_m: float = _DEFAULTS["lift_min_m"]
    """Lift gate: peak object rise over the lift phase, from the object z at grasp start."""
    hold_s: float = _DEFAULTS["hold_s"]
    """Hold (retention) window; evaluated over exactly ``round(hold_s / dt_s)`` physics frames."""
    retained_rise_min_m: float = _DEFAULTS["retained_rise_min_m"]
    """Hold: object rise at the final hold frame."""
    hold_contact_fraction_min: float = _DEFAULTS["hold_contact_fraction_min"]
    """Hold: fraction of hold frames with bilateral (both pads) contact, in (0, 1]."""
    separation_min_m: float = _DEFAULTS["separation_min_m"]
    """Hold: minimum signed distance between object and support collision geoms over the window."""
    tilt_max_deg: float = _DEFAULTS["tilt_max_deg"]
    """Hold: maximum angle between the object's z axis and world z over the window, in (0, 180)."""
    grasp_ref_distance_max_m: float = _DEFAULTS["grasp_ref_distance_max_m"]
    """Hold and delivery: distance from the registered grasp reference to the end-effector origin."""
    # --- controller phases the executor sequences inside grasp ---
    stage_s: float = _DEFAULTS["stage_s"]
    """Arm staging in joint space (mode STAGE)."""
    approach_s: float = _DEFAULTS["approach_s"]
    """World-frame IK to the registered handle (mode APPROACH)."""
    close_timeout_s: float = _DEFAULTS["close_timeout_s"]
    """Gripper closing (mode CLOSE): ``grasp.bilateral_contact`` fails without a bilateral frame."""
    lift_s: float = _DEFAULTS["lift_s"]
    """Fixed lift duration (mode LIFT); the lift gate is checked at its last frame."""
    # --- timeouts (failure records) ---
    navigate_timeout_s: float = _DEFAULTS["navigate_timeout_s"]
    """Guider navigate action."""
    move_timeout_s: float = _DEFAULTS["move_timeout_s"]
    """Fetcher move action."""
    carry_timeout_s: float = _DEFAULTS["carry_timeout_s"]
    """Fetcher carry action."""
    episode_timeout_s: float = _DEFAULTS["episode_timeout_s"]
    """Whole episode, from the end of stabilization."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _number(getattr(self, f.name), f"gates.{f.name}"))
        validate_gates(self.to_json())

    # -- conversions -----------------------------------------------------------------------------
    def to_json(self) -> dict[str, float]:
        """Every gate value by name (the core's key order): the record's ``config.gates``."""
        return _DEFAULTS | {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any] | str) -> GateConfig:
        """From a dict or JSON text naming any subset of the fields (the rest keep the paper's
        values), e.g. a record's ``config.gates`` or the CLI's ``--gates``. Unknown names, wrong
        types and bad values raise the core's :class:`ConfigError`."""
        data = _load_json_object(obj, "gates")
        validate_gates(data)    # unknown names and wrong types: the core's message
        return cls(**data)

    def overrides(self) -> dict[str, float]:
        """The fields that differ from the paper's values."""
        return {k: v for k, v in self.to_json().items() if v != _DEFAULTS.get(k)}

    def replace(self, **changes: float) -> GateConfig:
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        return f"GateConfig({', '.join(f'{k}={v!r}' for k, v in self.overrides().items())})"


@dataclasses.dataclass(frozen=True, repr=False)
class LLMConfig(ClientConfig):
    """Which model answers online plans, and how (every field of
    :class:`~guidefetch.llm.config.ClientConfig`, units in the names).

    ``api`` defaults to ``"auto"``: ``"embedded"`` (the offline SmolLM2 model) without an
    ``endpoint``, ``"openai"`` (an OpenAI-compatible server) with one; say ``api="ollama"`` for
    Ollama's native API. The defaults are the *constrained* protocol (JSON schema, up to 3
    attempts with the validator's messages); :meth:`paper` gives the paper's online condition
    (prompt-only, the first answer counts). :meth:`from_env` reads ``GUIDEFETCH_LLM_ENDPOINT``,
    ``GUIDEFETCH_LLM_MODEL`` and ``GUIDEFETCH_LLM_API`` as the command line does.

    >>> LLMConfig.paper(endpoint="http://localhost:11434", api="ollama", model="qwen3:4b")
    """

    api: str = "auto"

    def __post_init__(self) -> None:
        if self.api == "auto":
            object.__setattr__(self, "api", "embedded" if self.endpoint is None else "openai")
        if self.api == "embedded" and self.endpoint:
            raise ConfigError(f"llm api 'embedded' takes no endpoint, found {self.endpoint!r} "
                              "(leave api='auto' or name 'openai' / 'ollama')")
        super().__post_init__()

    @classmethod
    def from_env(cls, **fields: Any) -> LLMConfig:
        """As the command line: ``fields`` win, then the ``GUIDEFETCH_LLM_*`` environment, and with
        no endpoint anywhere the embedded model. ``None`` values are ignored."""
        cfg = cls.resolve(**fields)
        assert isinstance(cfg, LLMConfig)
        return cfg

    @classmethod
    def paper(cls, **fields: Any) -> LLMConfig:
        """The paper's online condition (``--protocol paper``): prompt-only, one request a plan."""
        return cls(**(fields | ClientConfig.protocol_overrides("paper", fields.get("max_attempts"),
                                                               fields.get("use_schema"))))

    @classmethod
    def constrained(cls, **fields: Any) -> LLMConfig:
        """``--protocol constrained``: the plan JSON schema, re-asks with the validator's messages."""
        return cls(**(fields | ClientConfig.protocol_overrides("constrained", fields.get("max_attempts"),
                                                               fields.get("use_schema"))))

    @classmethod
    def from_json(cls, obj: Mapping[str, Any] | str) -> LLMConfig:
        """From a dict or JSON text of fields (:meth:`to_json`'s output, or a subset of it).
        A record's ``config.llm`` holds the plan-source fields and its ``protocol`` (derived from
        them, so it is checked rather than set)."""
        data = _load_json_object(obj, "llm")
        protocol = data.pop("protocol", None)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"llm: unknown field(s) {unknown}; expected some of {sorted(names)}")
        cfg = cls(**data)
        if protocol is not None and protocol != cfg.protocol:
            raise ConfigError(f"llm: protocol {protocol!r} does not match max_attempts {cfg.max_attempts} and "
                              f"use_schema {cfg.use_schema} "
                              f"(which make {protocol_of(cfg.max_attempts, cfg.use_schema)!r})")
        return cfg

    def __repr__(self) -> str:
        base = LLMConfig(endpoint=self.endpoint, api=self.api, model=self.model)
        parts = [f"{k}={getattr(self, k)!r}" for k in ("api", "endpoint", "model") if getattr(self, k) is not None]
        parts += [f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self)
                  if f.name not in ("api", "endpoint", "model") and getattr(self, f.name) != getattr(base, f.name)]
        return f"LLMConfig({', '.join(parts)})"


def from_json_fields(cls: type[_T], obj: Mapping[str, Any] | str, what: str) -> _T:
    """``cls(**fields)`` of a dataclass from a dict or JSON text, unknown names refused."""
    data = _load_json_object(obj, what)
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{what}: unknown field(s) {unknown}; expected some of {names}")
    return cls(**data)


_CONTROLLER_RULES: dict[str, tuple[str, float]] = {
    # name: (rule, bound) — "gt": > bound, "ge": >= bound
    "guider_speed_mps": ("gt", 0.0), "fetcher_speed_mps": ("gt", 0.0), "turn_blend_m": ("gt", 0.0),
    "yaw_rate_rps": ("gt", 0.0), "gait_stride_m": ("gt", 0.0), "gait_thigh_amp_rad": ("ge", 0.0),
    "gait_calf_amp_rad": ("ge", 0.0), "stabilization_s": ("ge", 0.0), "fault_object_mass_scale": ("gt", 0.0),
}


def check_controller(cfg: ControllerConfig) -> None:
    """Validate a :class:`ControllerConfig` in place (numbers become floats); ``ConfigError`` says
    which field, what it expected and what it found."""
    problems = []
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        where = f"controller.{f.name}"
        if f.name == "gait":
            if not isinstance(v, str) or not (v in ("scripted", "policy") or (v.startswith("policy:") and len(v) > 7)):
                problems.append(f"{where}: expected 'scripted', 'policy' or 'policy:<path>', found {v!r}")
        elif f.name == "control_substeps":
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                problems.append(f"{where}: expected an integer >= 1, found {v!r}")
        elif f.name.startswith("fault_") and f.name != "fault_object_mass_scale":
            if not isinstance(v, bool):
                problems.append(f"{where}: expected true or false, found {v!r}")
        else:
            try:
                x = _number(v, where)
            except ConfigError as e:
                problems.append(str(e))
                continue
            rule, bound = _CONTROLLER_RULES.get(f.name, ("any", 0.0))
            if (rule == "gt" and not x > bound) or (rule == "ge" and not x >= bound):
                problems.append(f"{where}: expected a value {'>' if rule == 'gt' else '>='} {bound:g}, found {v!r}")
            else:
                setattr(cfg, f.name, x)
    if problems:
        raise ConfigError("; ".join(problems), [{"rule": "config.controller", "message": p} for p in problems])
