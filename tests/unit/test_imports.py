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
