"""The install is what the code needs: every runtime file is package data, the bundled plugins install under import
names of slamcore's own, and the core's imports have no cycle and never reach a plugin."""

import ast
import fnmatch
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11+
ROOT = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _package_of(folder: Path) -> str | None:
    """The import name a folder of the tree installs as, through [tool.setuptools] package-dir."""
    rel = folder.relative_to(ROOT).as_posix()
    for package, where in sorted(SETUPTOOLS["package-dir"].items(), key=lambda kv: -len(kv[1])):
        if rel == where or rel.startswith(where + "/"):
            return package + rel[len(where):].replace("/", ".")
    return None


def test_every_runtime_file_is_package_data():
    data = SETUPTOOLS["package-data"]
    missing = []
    for top in ("slamcore", "sensors", "plugins"):
        for f in (ROOT / top).rglob("*"):
            if not f.is_file() or f.suffix in (".py", ".pyc", ".md") or "__pycache__" in f.parts:
                continue
            covered = False
            for folder in [f.parent, *f.parent.parents]:
                if folder == ROOT:
                    break
                package = _package_of(folder)
                inside = f.relative_to(folder).as_posix()
                covered |= package is not None and any(
                    fnmatch.fnmatch(inside, pat) and pat.count("/") == inside.count("/")
                    for pat in data.get(package, []))
            if not covered:
                missing.append(str(f.relative_to(ROOT)))
    assert not missing, f"not in [tool.setuptools.package-data]: {missing}"


def test_every_python_folder_is_a_listed_package_under_a_name_of_slamcores_own():
    listed = set(SETUPTOOLS["packages"])
    found = {_package_of(init.parent) for top in ("slamcore", "sensors", "plugins")
             for init in (ROOT / top).rglob("__init__.py")}
    assert found == listed
    assert all(p == "slamcore" or p.startswith(("slamcore.", "slamcore_")) for p in found)


def _modules() -> dict[str, Path]:
    """Every module of the core by its dotted name (a package by its own name)."""
    out = {}
    for f in (ROOT / "slamcore").rglob("*.py"):
        parts = f.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def _core_imports() -> dict[str, set[str]]:
    """Module -> the slamcore modules it imports, at any depth of the file: lazy imports and annotation-only ones
    (under `if TYPE_CHECKING:`) count, since a cycle through annotations is a cycle of the design all the same."""
    graph, modules = {}, _modules()
    for name, f in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                # `from P import m` of a module m imports m; of any other name, P (its __init__)
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    targets.add(sub if sub in modules else node.module)
        graph[name] = targets
    return graph


def _names_from_parents() -> list[str]:
    """`from PACKAGE import NAME` in a module of that package (or below it) where NAME is not a submodule: the
    child then needs its parent's `__init__` finished, which is a cycle whenever the parent imports the child.
    Importing a sibling module through the parent (`from slamcore import metrics`) is not one."""
    modules = _modules()
    found = []
    for name, f in modules.items():
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                    and name.startswith(node.module + "."):
                found += [f"{name}: from {node.module} import {a.name}" for a in node.names
                          if f"{node.module}.{a.name}" not in modules]
    return found


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every cycle the depth-first walk meets. No edge is dropped: a package's `__init__` re-exporting its
    modules is an edge like any other, and a child that takes a name from it closes a cycle."""
    edges = {m: {t for t in ts if t in graph and t != m} for m, ts in graph.items()}
    found, state = [], {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in sorted(edges[m]):
            if state.get(t) == 1:
                found.append(path[path.index(t):] + [t])
            elif t not in state:
                visit(t, [*path, t])
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    return found


def test_no_module_of_the_core_imports_a_name_from_its_parent_package():
    assert _names_from_parents() == []


def test_the_core_has_no_import_cycle():
    assert _cycles(_core_imports()) == []


def test_the_cycle_check_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]


def test_the_core_imports_no_plugin_or_sensor():
    bundled = tuple(p for p in SETUPTOOLS["packages"] if p.startswith("slamcore_")) + ("plugins", "sensors")
    reached = {(m, t) for m, ts in _core_imports().items() for t in ts if t.split(".")[0] in bundled}
    assert reached == set()


def test_no_function_of_the_core_is_longer_than_sixty_lines():
    """The core stays readable: one step is a straight line, and no function grows into a hub again."""
    long = []
    for f in (ROOT / "slamcore").rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 60:
                long.append(f"{f.relative_to(ROOT)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1})")
    assert long == []
