"""guidefetch.errors: the exception classes the Rust extension creates (bindings/src/errors.rs),
raised by the bindings and by Python code alike."""
from __future__ import annotations

import copy
import pickle
import sys

import pytest

from guidefetch import _core, errors
from guidefetch.errors import (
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

BUILTIN_BASE = {
    PlanParseError: ValueError, PlanValidationError: ValueError, RegistryError: KeyError,
    ConfigError: ValueError, ShapeError: ValueError, RecordError: None,
    BackendUnavailable: RuntimeError, BackendError: RuntimeError,
}


def test_classes_are_the_extensions_and_keep_their_bases():
    # Python subclasses of the same base
    python_side = {"LLMRequestError", "LLMUnavailable", "PlannerError", "SceneError"}
    assert set(errors.__all__) == {c.__name__ for c in BUILTIN_BASE} | {"GuideFetchError"} | python_side
    assert issubclass(errors.LLMRequestError, GuideFetchError)
    assert issubclass(errors.LLMUnavailable, GuideFetchError) and issubclass(errors.LLMUnavailable, RuntimeError)
    assert GuideFetchError.__bases__ == (Exception,)
    for cls, base in BUILTIN_BASE.items():
        assert getattr(_core, cls.__name__) is cls
        assert cls.__module__ == "guidefetch.errors" and cls.__doc__
        assert cls.__bases__ == ((GuideFetchError, base) if base else (GuideFetchError,))


def test_raised_by_the_bindings_with_violations():
    with pytest.raises(PlanParseError) as e:
        _core.parse_plan("   ", "home")
    assert e.value.rules == ["parse.empty"] and e.value.args == (str(e.value),)
    assert e.value.violations == [{"rule": "parse.empty", "message": str(e.value)}]
    with pytest.raises(KeyError) as e:
        _core.registry_json("moon")
    assert type(e.value) is RegistryError and str(e.value).startswith("registry: unknown scene \"moon\"")
    assert e.value.rules == ["registry"]


def test_python_code_raises_and_subclasses_them():
    e = GuideFetchError("bad", violations=[{"rule": "a.b", "message": "m"}])
    assert str(e) == "bad" and e.args == ("bad",) and e.rules == ["a.b"]
    assert ConfigError("plain").violations == [] and ConfigError("plain").rules == []
    given = ({"rule": "x", "message": "y"},)
    e = PlanValidationError("m", given)
    assert e.violations == list(given) and type(e.violations) is list
    assert str(RegistryError("no such scene")) == "no such scene"   # not KeyError's repr

    class Request(GuideFetchError):
        def __init__(self, message, violations, latency_s):
            super().__init__(message, violations)
            self.latency_s = latency_s

    class Unavailable(GuideFetchError, RuntimeError):
        pass

    r = Request("late", [{"rule": "llm.timeout", "message": "t"}], 1.5)
    assert r.rules == ["llm.timeout"] and r.latency_s == 1.5 and str(r) == "late"
    assert isinstance(Unavailable("x"), RuntimeError) and Unavailable("x").violations == []
    with pytest.raises(TypeError):
        GuideFetchError()


def test_round_trip_through_pickle_and_copy():
    e = ShapeError("shape: x", violations=[{"rule": "shape", "message": "x"}])
    for c in (pickle.loads(pickle.dumps(e)), copy.copy(e), copy.deepcopy(e)):
        assert type(c) is ShapeError and c.args == e.args and c.violations == e.violations


def test_a_raise_looks_nothing_up_in_python(monkeypatch):
    # an import of guidefetch.errors at raise time would now fail with ImportError
    monkeypatch.setitem(sys.modules, "guidefetch.errors", None)
    with pytest.raises(PlanParseError):
        _core.parse_plan("", "home")
