from pathlib import Path

import pytest

from pycrush.io.store import read_attrs as _read_attrs, read_table as _read_table

DATA = Path(__file__).resolve().parent.parent / "data"


# Tests that share an expensive run stay on one pytest-xdist worker (``--dist loadgroup``
# in pyproject.toml), so each shared run is computed once: the session-scoped runs below
# (one group: a test may use both), a module's module-scoped run by the module. Unit tests
# are spread one by one.
SHARED_RUNS = ("breakage_run", "tiny_run")


def pytest_collection_modifyitems(items):
    for item in items:                      # every test here runs LAMMPS
        item.add_marker(pytest.mark.lammps)
        shared = any(f in getattr(item, "fixturenames", ()) for f in SHARED_RUNS)
        group = "shared_runs" if shared else item.module.__name__
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(params=[0, pytest.param(1, marks=pytest.mark.slow),
                        pytest.param(2, marks=pytest.mark.slow),
                        pytest.param(3, marks=pytest.mark.slow)], ids=lambda s: f"jitter{s}")
def jitter_seed(request):
    """0: the scene as placed (default run); 1-3 (``-m slow``): every centre moved at random
    by up to 2 % of the smallest radius, to show the outcome does not hinge on exact
    positions or on this machine's rounding."""
    return request.param


@pytest.fixture
def no_compiler(tmp_path, monkeypatch):
    """A process that has built and loaded no pycrush plugin and has no C++ compiler: an
    empty plugin cache, CXX a compiler that does not exist, the once-per-process warnings
    not yet given."""
    import pycrush.engine.lammps_plugins as plugins
    import pycrush.engine.lammps_read as reading
    monkeypatch.setenv("PYCRUSH_PLUGIN_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("CXX", "no-such-compiler-pycrush")
    monkeypatch.setattr(reading, "_WARNED", set())
    monkeypatch.setattr(plugins, "_LOADED", {})   # as in a process that never loaded one


@pytest.fixture(scope="session")
def tiny_config_path():
    return DATA / "tiny.toml"


def _run(cfg_path, run_dir):
    from pycrush.config import load_config
    from pycrush.run import make_driver
    cfg = load_config(cfg_path)
    driver = make_driver(cfg, run_dir, progress=False)
    summary = driver.run()
    return cfg, driver, summary


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory, tiny_config_path):
    """One full prepare-consolidate-compress run of the tiny random specimen (no breakage),
    shared by tests that assert what does not depend on its trajectory."""
    run_dir = tmp_path_factory.mktemp("tiny_run")
    cfg, driver, summary = _run(tiny_config_path, run_dir)
    return dict(cfg=cfg, run_dir=run_dir, summary=summary, driver=driver)


@pytest.fixture(scope="session")
def breakage_run(tmp_path_factory):
    """The tiny random specimen with breakage (tests/data/tiny_breakage.toml)."""
    run_dir = tmp_path_factory.mktemp("breakage")
    cfg, driver, summary = _run(DATA / "tiny_breakage.toml", run_dir)
    h5 = run_dir / "results.h5"
    return dict(cfg=cfg, driver=driver, run_dir=run_dir, summary=summary,
                comp=_read_table(h5, "compression"), events=_read_table(h5, "events"),
                checks=_read_table(h5, "checks"), attrs=_read_attrs(h5, "run"))
