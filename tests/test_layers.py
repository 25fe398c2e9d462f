"""The package is layered (docs/ARCHITECTURE.md, "Layers"): a module imports only from its own layer
or below, at top level or inside a function. This test reads every import of every module of the
package and fails on an upward edge, naming the file and the line."""
from __future__ import annotations

import ast
import textwrap
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "python" / "guidefetch"

# Bottom to top. A module belongs to the layer of the longest prefix that names it; each entry is a
# module or a package (then every module under it).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("guidefetch._core", "guidefetch.vocab", "guidefetch.errors", "guidefetch.fields", "guidefetch.calls")),
    ("scenes", ("guidefetch.scenes",)),
    ("planning", ("guidefetch.plans", "guidefetch.llm", "guidefetch.planners", "guidefetch.schedule_choice",
                  "guidefetch.repairs")),
    ("sim.model", ("guidefetch.sim", "guidefetch.sim.model")),
    ("sim.control", ("guidefetch.sim.control",)),
    ("sim.backends", ("guidefetch.sim.backends",)),
    ("runner", ("guidefetch.runner",)),
    ("diagnostics", ("guidefetch.diagnostics",)),
    ("top", ("guidefetch", "guidefetch.api", "guidefetch.configs", "guidefetch.cli", "guidefetch.commands",
             "guidefetch.analysis", "guidefetch.sweep", "guidefetch.train")),
)


def layer_of(module: str) -> int:
    """Index into :data:`LAYERS` of ``module`` (a dotted name under ``guidefetch``)."""
    best, best_len = None, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best_len:
                best, best_len = i, len(p)
    if best is None:
        raise KeyError(f"{module}: in no layer of tests/test_layers.py LAYERS; add it to the layer it belongs to")
    return best


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path) -> list[tuple[str, int]]:
    """``(imported module, line)`` of every import in ``path`` that names a module of the package,
    at any depth (inside functions, ``if TYPE_CHECKING`` blocks, try blocks). ``from a import b``
    counts as an import of ``a.b`` when ``a.b`` is a module, else of ``a``."""
    mod = module_name(path, root)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == root.name]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package
                for _ in range(node.level - 1):
                    base = base.rpartition(".")[0]
                head = f"{base}.{node.module}" if node.module else base
            else:
                head = node.module or ""
            if head.split(".")[0] != root.name:
                continue
            for a in node.names:
                sub = f"{head}.{a.name}"
                is_module = (root.parent / Path(*sub.split("."))).with_suffix(".py").is_file() or \
                    (root.parent / Path(*sub.split(".")) / "__init__.py").is_file() or sub == f"{root.name}._core"
                out.append((sub if is_module else head, node.lineno))
    return out


def upward_edges(root: Path = PKG) -> list[str]:
    found = []
    for path in sorted(root.rglob("*.py")):
        mod = module_name(path, root)
        here = layer_of(mod)
        for target, line in imports_of(path, root):
            there = layer_of(target)
            if there > here:
                found.append(f"{path.relative_to(root.parent.parent)}:{line}: {mod} (layer {LAYERS[here][0]}) "
                             f"imports {target} (layer {LAYERS[there][0]}, above it)")
    return found


def test_no_module_imports_from_a_layer_above():
    found = upward_edges()
    assert not found, "upward imports (docs/ARCHITECTURE.md, Layers):\n" + "\n".join(found)


def test_every_module_has_a_layer():
    for path in PKG.rglob("*.py"):
        layer_of(module_name(path, PKG))


@pytest.mark.parametrize("where", ["top", "function"])
def test_an_upward_import_fails(tmp_path, where):
    """A temporary copy of the package with one upward import added fails the check."""
    import shutil

    root = tmp_path / "guidefetch"
    shutil.copytree(PKG, root, ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.npz", "logs"))
    assert upward_edges(root) == []
    body = "from guidefetch.runner import batch\n" if where == "top" else textwrap.dedent("""\
        def later():
            from guidefetch.api import Experiment
            return Experiment
        """)
    (root / "scenes" / "upward_probe.py").write_text('"""probe"""\n' + body)
    found = upward_edges(root)
    assert len(found) == 1, found
    assert "guidefetch/scenes/upward_probe.py:" in found[0]
    assert ("imports guidefetch.runner.batch" if where == "top" else "imports guidefetch.api") in found[0]
