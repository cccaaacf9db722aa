"""Every module of the package imports (a syntax error anywhere fails here, not in a user's
hands), and nothing outside pycrush.engine imports LAMMPS."""
import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import pycrush

PACKAGE = Path(pycrush.__file__).parent
MODULES = sorted(m.name for m in pkgutil.walk_packages([str(PACKAGE)], "pycrush."))


def test_the_package_has_modules():
    # walk_packages found the subpackages (a broken walk would make the tests below vacuous)
    assert {"pycrush.cli", "pycrush.config", "pycrush.plotting.fragments"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_module_imports(name):
    importlib.import_module(name)


def test_only_the_engine_imports_lammps():
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] == "engine":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(n == "lammps" or n.startswith("lammps.") for n in names):
                offenders.append(str(rel))
    assert offenders == []


def test_benchmarks_and_workflows_import(root):
    """Scripts outside the package import what exists (a stale import fails here)."""
    import importlib.util
    import sys
    sys.path.insert(0, str(root / "benchmarks"))         # (benchmarks import their helpers)
    for path in sorted((root / "benchmarks").glob("*.py")) + sorted((root / "workflows").glob("*.py")):
        spec = importlib.util.spec_from_file_location(f"_check_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)          # top-level imports only; main() is not run
        assert hasattr(module, "main") or path.stem == "ensemble", path


def _imports(name: str, path: Path) -> set[str]:
    """pycrush modules that ``name`` imports anywhere (a deferred import inside a function
    hides a circle from Python, not from the design), except under ``if TYPE_CHECKING:``."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                   and getattr(node.test, "id", "") == "TYPE_CHECKING" for n in ast.walk(node)}
    out = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("pycrush")}
        elif isinstance(node, ast.ImportFrom):
            base = package
            for _ in range(node.level - 1):
                base = base.rpartition(".")[0]
            mod = (f"{base}.{node.module}" if node.module else base) if node.level else node.module
            if mod and mod.startswith("pycrush"):
                subs = {f"{mod}.{a.name}" for a in node.names} & set(MODULES)
                out |= subs or {mod}      # "from . import x" of a module x: that module only
    return out


def test_no_import_circle_in_the_package():
    """The package's imports form no cycle (config once imported the protocol registry,
    deferred into a function, while the protocols imported config: now both import
    pycrush.schema)."""
    paths = {m: PACKAGE.joinpath(*m.split(".")[1:]) for m in MODULES}
    paths = {m: (p / "__init__.py" if p.is_dir() else p.with_suffix(".py")) for m, p in paths.items()}
    graph = {m: _imports(m, p) & set(MODULES) - {m} for m, p in paths.items()}
    assert "pycrush.schema" in graph["pycrush.config"]          # (the graph is not empty)
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = 1
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append(" -> ".join(stack[stack.index(n):] + [n]))
            elif n not in state:
                visit(n, stack + [n])
        state[m] = 2
    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert cycles == []
