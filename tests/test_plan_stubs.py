"""The shipped type stubs (python/guidefetch/_core.pyi) match bindings/stubs/*.pyi and cover
every public name of the extension module."""
from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import guidefetch._core as core

REPO = Path(__file__).resolve().parents[1]


def _gen():
    spec = importlib.util.spec_from_file_location("gen_stubs", REPO / "tools" / "gen_stubs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _stub_names(text: str) -> set[str]:
    names = set()
    for node in ast.parse(text).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return names


def test_core_pyi_is_the_concatenation():
    gen = _gen()
    assert gen.TARGET.read_text(encoding="utf-8") == gen.render(), "run python tools/gen_stubs.py"


def test_every_public_name_has_a_stub():
    names = _stub_names(_gen().TARGET.read_text(encoding="utf-8"))
    public = {n for n in dir(core) if not n.startswith("_")}
    missing = sorted(public - names)
    assert not missing, f"no stub in bindings/stubs/*.pyi for: {missing}"


def test_plan_stub_names_exist():
    names = _stub_names((REPO / "bindings" / "stubs" / "plan.pyi").read_text(encoding="utf-8"))
    assert names <= set(dir(core)), sorted(names - set(dir(core)))
