"""The sweep file: which episodes, which backend, which gate-threshold variants.

A sweep file is TOML (``.toml``) or JSON (``.json``) with these keys (all but ``name`` optional)::

    name = "threshold_sensitivity"
    backend = "cpu"                      # cpu (C MuJoCo) or warp (one GPU per Ray worker)
    scenes = ["home", "hospital"]        # list or "home,hospital" (default: every paper scene)
    seeds = 30                           # count, "3-7", "1,4,9" or a list of ints
    provenance = ["scripted"]
    schedules = ["sequential", "parallel"]
    gait = "scripted"                    # or "policy:<path.npz>"
    design = "one_at_a_time"             # or "grid" (cartesian product of [grid])
    include_paper = true                 # add the variant with the paper's thresholds
    max_retries = 3                      # Ray retries of a shard whose worker died
    cpus_per_worker = 1                  # CPU threads of one CPU worker

    [gates]                              # overrides applied to every variant
    [grid]                               # threshold -> values (units in the name)
    arrival_radius_m = [0.15, 0.2, 0.25]
    [[variant]]                          # extra explicit variants (tables of overrides)
    hold_s = 2.0

``replan`` (repairs per episode, an integer 0..16; 0 = the paper's protocol) is an axis the same way;
its variants share a batch with the others of the same gates (``sweeps/replanning.toml``).

``perturbation_scale`` (``[grid]``, ``[gates]`` or a ``[[variant]]``) is an axis like a threshold:
it multiplies the paper's perturbation bounds (``sim/model/perturb.py``; 1 = the paper, the default).
Variants that differ only in their scale run locally as ONE batch (one backend launch, e.g. one
batched warp launch for a whole scale sweep; ``runner/batch.run_groups``).

A **variant** is one full gate configuration. Its id is derived from its overrides alone, with
values equal to the paper defaults (``_core.gate_config_json()``) dropped, keys sorted, floats in
``repr`` form: ``paper`` (no override), ``arrival_radius_m-0.15``,
``hold_s-0.5__tilt_max_deg-20.0``. So one configuration always has one id, and two variants that
differ only by restating a default are the same variant. Every variant's full gate config is
validated by the Rust executor's own check (``GateConfig::validate``) at load time.
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import math
import re
import tomllib
from pathlib import Path

from guidefetch.errors import ConfigError
from guidefetch.runner.store import Episode, episode_list, parse_seeds
from guidefetch.vocab import PROVENANCES, SCENES, SCHEDULES

BACKENDS = ("cpu", "warp")
DESIGNS = ("one_at_a_time", "grid")
PAPER_VARIANT = "paper"
_KEYS = {"name", "backend", "scenes", "seeds", "provenance", "schedules", "gait", "design", "include_paper",
         "max_retries", "cpus_per_worker", "gates", "grid", "variant", "description"}
_ID_OK = re.compile(r"^[A-Za-z0-9_.\-]+$")
SCALE_KEY = "perturbation_scale"
REPLAN_KEY = "replan"      # repairs per episode (runner/repair.py), an axis like the scale; 0 = the paper


def default_gates() -> dict:
    from guidefetch import _core

    return json.loads(_core.gate_config_json())


def _number(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ConfigError(f"{where}: expected a finite number, found {v!r}")
    return float(v)


def normalize_overrides(overrides: dict, defaults: dict | None = None, where: str = "gates") -> dict:
    """Known gate keys (and ``perturbation_scale``) only, values as floats, paper-default values
    dropped, keys sorted."""
    defaults = default_gates() if defaults is None else defaults
    out = {}
    for k, v in overrides.items():
        if k == REPLAN_KEY:
            from guidefetch.runner.repair import check_replan

            try:
                n = check_replan(int(v) if isinstance(v, float) and v.is_integer() else v)
            except ConfigError as e:
                raise ConfigError(f"{where}.{k}: {e}") from None
            if n:
                out[k] = float(n)
            continue
        if k == SCALE_KEY:
            from guidefetch.sim.model.perturb import scale_problem

            x = _number(v, f"{where}.{k}")
            problem = scale_problem(x)
            if problem:
                raise ConfigError(f"{where}.{k}: {problem}")
            if x != 1.0:
                out[k] = x
            continue
        if k not in defaults:
            raise ConfigError(f"{where}: unknown gate threshold {k!r}; expected one of {', '.join(sorted(defaults))}")
        x = _number(v, f"{where}.{k}")
        if x != float(defaults[k]):
            out[k] = x
    return dict(sorted(out.items()))


def variant_id(overrides: dict, defaults: dict | None = None) -> str:
    """Stable id of the gate configuration ``defaults | overrides`` (see module docstring)."""
    norm = normalize_overrides(overrides, defaults)
    if not norm:
        return PAPER_VARIANT
    return "__".join(f"{k}-{v!r}" for k, v in norm.items())


@dataclasses.dataclass(frozen=True)
class Variant:
    """One configuration: its id, its gate overrides of the paper values, the full gate config and
    the perturbation scale."""

    id: str
    overrides: dict
    gates: dict
    perturbation_scale: float = 1.0
    replan: int = 0

    def to_json(self) -> dict:
        out = {"id": self.id, "overrides": self.overrides, "gates": self.gates,
               "perturbation_scale": self.perturbation_scale}
        return out | ({"replan": self.replan} if self.replan else {})


def make_variant(overrides: dict, defaults: dict | None = None) -> Variant:
    defaults = default_gates() if defaults is None else defaults
    norm = normalize_overrides(overrides, defaults)
    gate_over = {k: v for k, v in norm.items() if k not in (SCALE_KEY, REPLAN_KEY)}
    return Variant(variant_id(norm, defaults), gate_over, defaults | gate_over, norm.get(SCALE_KEY, 1.0),
                   int(norm.get(REPLAN_KEY, 0.0)))


def check_gates(gates: dict, where: str) -> None:
    """Run the executor's own validation of a full gate config (one source of truth for ranges;
    ``guidefetch.configs.validate_gates``, which ``GateConfig`` uses too)."""
    from guidefetch.configs import validate_gates

    try:
        validate_gates(gates)
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None


@dataclasses.dataclass
class SweepConfig:
    """A parsed, validated sweep file."""

    name: str
    episodes: list[Episode]
    variants: list[Variant]
    backend: str = "cpu"
    gait: str = "scripted"
    max_retries: int = 3
    cpus_per_worker: int = 1
    source: str | None = None
    raw: dict = dataclasses.field(default_factory=dict)

    def units(self) -> list[tuple[str, Episode]]:
        """The full work list ``(variant id, episode)`` in a stable order."""
        return [(v.id, e) for v in self.variants for e in self.episodes]

    def variant(self, vid: str) -> Variant:
        for v in self.variants:
            if v.id == vid:
                return v
        raise ConfigError(f"variant {vid!r} is not in sweep {self.name!r}; expected one of "
                          f"{', '.join(v.id for v in self.variants)}")

    def to_json(self) -> dict:
        return {"name": self.name, "backend": self.backend, "gait": self.gait, "max_retries": self.max_retries,
                "cpus_per_worker": self.cpus_per_worker, "source": self.source,
                "variants": [v.to_json() for v in self.variants],
                "episodes": [e.to_json() for e in self.episodes], "file": self.raw}


def _list(value, what: str) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return ",".join(value)
    raise ConfigError(f"{what}: expected a list of names or a comma-separated string, found {value!r}")


def _seeds(value) -> list[int]:
    if isinstance(value, list):
        if not value or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value):
            raise ConfigError(f"seeds: expected a non-empty list of non-negative integers, found {value!r}")
        return sorted(set(value))
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise ConfigError(f"seeds: expected a count, a range string, a list string or a list, found {value!r}")
    return parse_seeds(value)


def parse_config(data: dict, source: str | None = None) -> SweepConfig:
    """Validate a sweep document (the parsed TOML/JSON object); errors name the file."""
    where = source or "sweep config"
    try:
        return _parse(data, where, source)
    except ConfigError as e:
        if str(e).startswith(f"{where}:"):
            raise
        raise ConfigError(f"{where}: {e}") from None


def _parse(data: dict, where: str, source: str | None) -> SweepConfig:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a table/object at the top level, found {type(data).__name__}")
    extra = sorted(set(data) - _KEYS)
    if extra:
        raise ConfigError(f"{where}: unknown keys {extra}; expected some of {sorted(_KEYS)}")
    name = data.get("name")
    if not isinstance(name, str) or not _ID_OK.match(name):
        raise ConfigError(f"{where}: 'name' must be a non-empty string of letters, digits, '_', '.', '-'; "
                          f"found {name!r}")
    backend = data.get("backend", "cpu")
    if backend not in BACKENDS:
        raise ConfigError(f"{where}: backend: expected one of {', '.join(BACKENDS)}; found {backend!r}")
    episodes = episode_list(_list(data.get("scenes", list(SCENES)), "scenes"), _seeds(data.get("seeds", 30)),
                            _list(data.get("provenance", ["scripted"]), "provenance"),
                            _list(data.get("schedules", list(SCHEDULES)), "schedules"))
    design = data.get("design", "one_at_a_time")
    if design not in DESIGNS:
        raise ConfigError(f"{where}: design: expected one of {', '.join(DESIGNS)}; found {design!r}")
    defaults = default_gates()
    base = data.get("gates", {})
    if not isinstance(base, dict):
        raise ConfigError(f"{where}: [gates]: expected a table of threshold overrides, found {base!r}")
    base = normalize_overrides(base, defaults, "gates")
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise ConfigError(f"{where}: [grid]: expected a table 'threshold = [values]', found {grid!r}")
    axes = {}
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"{where}: grid.{k}: expected a non-empty list of values, found {vals!r}")
        normalize_overrides({k: vals[0]}, defaults, "grid")  # key check
        axes[k] = [_number(v, f"grid.{k}") for v in vals]
    combos: list[dict] = []
    if data.get("include_paper", True):
        combos.append({})
    if design == "one_at_a_time":
        combos += [{k: v} for k, vals in axes.items() for v in vals]
    elif axes:
        keys = list(axes)
        combos += [dict(zip(keys, vs)) for vs in itertools.product(*(axes[k] for k in keys))]
    explicit = data.get("variant", [])
    if not isinstance(explicit, list) or not all(isinstance(v, dict) for v in explicit):
        raise ConfigError(f"{where}: [[variant]]: expected an array of tables of overrides, found {explicit!r}")
    combos += explicit
    variants: dict[str, Variant] = {}
    for i, c in enumerate(combos):
        v = make_variant(base | normalize_overrides(c, defaults, f"variant {i}"), defaults)
        variants.setdefault(v.id, v)  # restating a default or repeating a value is the same variant
    if not variants:
        raise ConfigError(f"{where}: no variants (include_paper = false and no [grid] or [[variant]])")
    for v in variants.values():
        check_gates(v.gates, f"{where}: variant {v.id}")
    max_retries = data.get("max_retries", 3)
    cpus = data.get("cpus_per_worker", 1)
    for k, x, lo in (("max_retries", max_retries, 0), ("cpus_per_worker", cpus, 1)):
        if isinstance(x, bool) or not isinstance(x, int) or x < lo:
            raise ConfigError(f"{where}: {k}: expected an integer >= {lo}, found {x!r}")
    gait = data.get("gait", "scripted")
    if not isinstance(gait, str):
        raise ConfigError(f"{where}: gait: expected 'scripted' or 'policy:<path.npz>', found {gait!r}")
    return SweepConfig(name, episodes, list(variants.values()), backend, gait, max_retries, cpus, source,
                       raw=json.loads(json.dumps(data)))


def load_config(path: str | Path, **overrides) -> SweepConfig:
    """Read a ``.toml`` or ``.json`` sweep file; keyword arguments replace top-level keys."""
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"sweep config {p}: cannot read ({e.strerror or e})") from None
    try:
        if p.suffix == ".json":
            data = json.loads(text)
        elif p.suffix == ".toml":
            data = tomllib.loads(text.decode("utf-8"))
        else:
            raise ConfigError(f"sweep config {p}: expected a .toml or .json file, found suffix {p.suffix!r}")
    except (ValueError, UnicodeDecodeError) as e:
        raise ConfigError(f"sweep config {p}: not valid {p.suffix[1:].upper()}: {e}") from None
    if isinstance(data, dict):
        data = data | {k: v for k, v in overrides.items() if v is not None}
    return parse_config(data, str(p))


__all__ = ["BACKENDS", "DESIGNS", "PAPER_VARIANT", "PROVENANCES", "SCENES", "SCHEDULES", "SweepConfig", "Variant",
           "SCALE_KEY", "check_gates", "default_gates", "load_config", "make_variant", "normalize_overrides",
           "parse_config", "variant_id"]
