"""The package's layout: no import cycle between modules, the CLI's layers, and the moved module paths."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import fnftsm
from fnftsm import _moved
from fnftsm._moved import MOVED
from fnftsm.errors import FnftsmDeprecationWarning

ROOT = Path(fnftsm.__file__).parent


def _modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package is its ``__init__``)."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _type_checking_only(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return isinstance(test, ast.Name) and test.id == "TYPE_CHECKING"


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules that ``name`` imports anywhere in its body (function-local imports included).

    ``from a import b`` counts as an import of the module ``a.b`` when that is a module, else of ``a``.
    Imports under ``if TYPE_CHECKING:`` never run and are left out.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    skip: set[int] = set()
    for node in ast.walk(tree):
        if _type_checking_only(node):
            skip.update(id(n) for n in ast.walk(node))
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")
                anchor = anchor if is_package else anchor[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in modules else base)
    return {m for m in found if m in modules and m != name}


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[frozenset[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_cycle_through_a_function_local_import(tmp_path: Path) -> None:
    """The walk sees imports inside functions and `from package import module`, and Tarjan reports the cycle."""
    pkg = tmp_path / "fnftsm"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from fnftsm.sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text(
        "from typing import TYPE_CHECKING\nimport fnftsm.a\nif TYPE_CHECKING:  # never runs\n    import fnftsm\n"
    )
    modules = {
        "fnftsm": pkg / "__init__.py",
        "fnftsm.a": pkg / "a.py",
        "fnftsm.sub": pkg / "sub" / "__init__.py",
        "fnftsm.sub.b": pkg / "sub" / "b.py",
    }
    graph = {name: _imports(name, path, modules) for name, path in modules.items()}
    assert graph["fnftsm.a"] == {"fnftsm.sub.b"} and graph["fnftsm.sub.b"] == {"fnftsm.a"}
    assert _cycles(graph) == [frozenset({"fnftsm.a", "fnftsm.sub.b"})]


def test_no_import_cycle() -> None:
    """No two modules of fnftsm import each other, directly or through others, function-local imports included."""
    cycles = _cycles(_graph())
    assert not cycles, f"import cycles: {[sorted(c) for c in cycles]}"


def test_errors_import_nothing_from_fnftsm() -> None:
    """The exception tree is the bottom layer: every module may import it, it imports no module of fnftsm."""
    assert _graph()["fnftsm.errors"] == set()


def test_commands_never_import_the_entry_point() -> None:
    """Each command module imports the shared helpers (`fnftsm.cli._common`), never the entry point `fnftsm.cli`."""
    graph = _graph()
    commands = [m for m in graph if m.startswith("fnftsm.cli.")]
    assert {"fnftsm.cli.simulate", "fnftsm.cli.table1", "fnftsm.cli.robots", "fnftsm.cli._common"} <= set(commands)
    assert [m for m in commands if "fnftsm.cli" in graph[m]] == []
    users = {m for m, deps in graph.items() if "fnftsm.cli" in deps}
    assert users == {"fnftsm.__main__"}  # python -m fnftsm


def test_no_module_imports_an_old_path() -> None:
    """The moved paths exist only for users: no module of fnftsm imports one, and no file is left at one."""
    graph = _graph()
    assert not set(MOVED) & set(graph)  # no file at an old path
    for name, path in _modules().items():
        text = path.read_text(encoding="utf-8")
        for old in MOVED:
            parent, _, leaf = old.rpartition(".")
            assert f"import {old}" not in text and f"from {old} " not in text, (name, old)
            assert f"from {parent} import {leaf}\n" not in text, (name, old)


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_module_path_warns_and_still_works(old: str) -> None:
    """An old module path imports with a FnftsmDeprecationWarning and holds the public names of its new modules."""
    sys.modules.pop(old, None)
    with pytest.warns(FnftsmDeprecationWarning, match=rf"{old} moved to {MOVED[old][0]}"):
        module = importlib.import_module(old)
    sys.modules.pop(old, None)
    for new in MOVED[old]:
        target = importlib.import_module(new)
        for name in target.__all__:
            assert getattr(module, name) is getattr(target, name), (old, name)


def test_old_path_warning_names_the_user_line() -> None:
    """The deprecation warning points at the user's import statement (importlib's frames are skipped)."""
    code = (
        "import warnings\n"
        "warnings.simplefilter('always')\n"
        "from fnftsm.paper_cli import add_table1_arguments, run_table1_command\n"
        "from fnftsm.paper_cli import save_table1_outputs\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert "<string>:3: FnftsmDeprecationWarning: fnftsm.paper_cli moved to fnftsm.cli.table1" in proc.stderr


def test_new_paths_do_not_warn() -> None:
    """The new paths import without a deprecation warning (pyproject makes one an error in tests)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", FnftsmDeprecationWarning)
        for targets in MOVED.values():
            for new in targets:
                importlib.import_module(new)


def test_public_surface_is_small_and_enough_for_a_first_run() -> None:
    """`fnftsm.__all__` holds about ten names: enough to load a robot, build a controller, a reference and simulate."""
    from fnftsm.reference import Reference

    names = set(fnftsm.__all__) - {"__version__"}
    assert len(names) <= 12 and {"FnftsmError", "load_robot", "simulate", "Result"} <= names
    assert any(isinstance(getattr(fnftsm, n), type) and issubclass(getattr(fnftsm, n), Reference) for n in names)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FnftsmDeprecationWarning)
        for name in names:
            getattr(fnftsm, name)
    robot = fnftsm.load_robot("two_link")
    ref = fnftsm.SinusoidReference([0.0, 0.0], amplitude=0.3, frequency=0.5)
    result = fnftsm.simulate(robot, fnftsm.method1(robot, 1e-3), ref, duration=0.05)
    assert isinstance(result, fnftsm.Result) and result.metadata["status"] == "complete"


@pytest.mark.parametrize("name", sorted(_moved.MOVED_NAMES))
def test_old_top_level_name_warns_and_still_works(name: str) -> None:
    """A name that left `fnftsm`'s namespace still resolves, to the same object, with a deprecation warning."""
    with pytest.warns(FnftsmDeprecationWarning, match=rf"fnftsm\.{name} moved to {_moved.MOVED_NAMES[name]}\.{name}"):
        value = getattr(fnftsm, name)
    assert value is getattr(importlib.import_module(_moved.MOVED_NAMES[name]), name)
    assert name not in fnftsm.__all__
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        fnftsm.no_such_name  # noqa: B018


#: The layers of docs/develop.md, bottom first: a component imports only from its own row's modules
#: (its own package) and from the rows below.
LAYERS: list[set[str]] = [
    {"errors"},
    {"_validation", "_io", "_limits", "_interrupts", "_progress", "_compiled", "_moved"},
    {"fractional", "dynamics", "reference", "disturbance", "result"},
    {"control", "metrics", "task"},
    {"simulation", "figures"},
    {"studies", "replay"},
    {"paper"},
    {"scenarios"},
    {"tuning"},
    {"report"},
    {"fnftsm"},
    {"cli"},
    {"__main__"},
]


def _component(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "fnftsm"


def test_components_import_only_the_layers_below() -> None:
    """Every import goes down the layers of docs/develop.md (or stays inside its component)."""
    row = {c: k for k, layer in enumerate(LAYERS) for c in layer}
    graph = _graph()
    assert {_component(m) for m in graph} == set(row), "a component is missing from LAYERS"
    upward = sorted(
        (m, d)
        for m, deps in graph.items()
        for d in deps
        if _component(d) != _component(m) and row[_component(d)] >= row[_component(m)]
    )
    assert not upward, f"imports that do not go down the layers: {upward}"
