# --- plan core: registry, plan, validate, mutate, compile, record
#     (bindings/src/{registry,plan,validate,mutate,compile,record}.rs)
# JSON crosses the boundary as str (run records and executor results also as dicts).
# Errors: guidefetch.errors (PlanParseError, PlanValidationError,
# RegistryError, ConfigError, RecordError), each with .violations = [{"rule", "message"}].

from typing import Any, overload

__version__: str
RECORD_SCHEMA_VERSION: int
"""Run-record schema version this build reads and writes."""

def registry_json(scene: str) -> str:
    """Full registry of a scene (robots, stations, objects, skills, geometry). Raises RegistryError."""

def scenes() -> list[str]:
    """Built-in scene names in canonical order: home, supermarket, hospital."""

def register_scene(registry_json: str) -> str:
    """Register a scene from its full registry JSON (geometry included) for the life of the process;
    returns its name. guidefetch.Scene.from_files builds and checks that JSON from scene files first.
    Raises RegistryError (built-in or malformed name, a name registered with other content, a
    registry that rejects the scripted plans)."""

def registered_scenes() -> list[str]:
    """Names of the scenes registered at run time, in registration order."""

def scripted_plan_json(scene: str, schedule: str) -> str:
    """The scripted reference plan (plan format). Raises RegistryError / ConfigError."""

MAX_PLAN_TEXT_BYTES: int
"""Longest plan text read (65536 bytes); a longer one is parse.too_long, and records keep its first
MAX_PLAN_TEXT_BYTES bytes with the full length beside them."""

def parse_plan(text: str, scene: str) -> str:
    """Raw model text -> {"plan": <normalized plan>, "notes": [str]}. Raises PlanParseError."""

def parse_plan_bytes(data: bytes, scene: str) -> str:
    """parse_plan over raw bytes; invalid UTF-8 raises PlanParseError (parse.encoding)."""

def parse_json_document(data: bytes) -> str:
    """Strict JSON layer alone: one RFC 8259 document (depth <= 128), re-serialized. Raises PlanParseError."""

def validate_plan(text: str, scene: str, schedule: str) -> str:
    """{"accepted", "plan", "errors", "notes", "levels"}; never raises for a bad plan."""

def validate_plan_bytes(data: bytes, scene: str, schedule: str) -> str:
    """validate_plan over raw bytes (invalid UTF-8 -> rejected with parse.encoding)."""

def validate_repair(text: str, current_compiled_json: str, feedback_json: str, scene: str, schedule: str) -> str:
    """A repair answer checked against the mission state: JSON {decision ("repair" | "give_up"),
    accepted, errors [{rule, message}], plan, effective, compiled (the effective plan with the kept
    ids, new ones suffixed -r{attempt}), notes}."""

def compile_plan(normalized_plan_json: str, schedule: str) -> str:
    """{"actions": [{"id", "step", "robot", "skill", "target", "params", "deps"}], "levels": [[id]]}.
    Raises PlanParseError (malformed plan) or PlanValidationError (wrong level shape)."""

def mutation_test() -> str:
    """{"controls": [...], "mutants": [{"id", "category", "schedule", "edit", "rejected", "rules"}],
    "summary": {...}}."""

# check_record: validate a run record (schema_version 1). A dict (the runner's record) is converted
# straight into the core's typed record and comes back as the canonical record dict; JSON text goes
# through the strict JSON layer (duplicate keys refused) and comes back as canonical JSON.
# Raises RecordError.
@overload
def check_record(record: str) -> str: ...
@overload
def check_record(record: dict[str, Any]) -> dict[str, Any]: ...
