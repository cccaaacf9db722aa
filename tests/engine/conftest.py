from pathlib import Path

import pytest

from pycrush.io.store import read_attrs as _read_attrs, read_table as _read_table

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.fixture(scope="session")
def tiny_config_path():
    return DATA / "tiny.toml"


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory, tiny_config_path):
    """One full prepare-consolidate-compress run of the tiny specimen, shared by tests."""
    from pycrush.config import load_config
    from pycrush.protocol.oedometer import OedometerTest
    run_dir = tmp_path_factory.mktemp("tiny_run")
    cfg = load_config(tiny_config_path)
    test = OedometerTest(cfg, run_dir, progress=False)
    summary = test.run()
    return dict(cfg=cfg, run_dir=run_dir, summary=summary, test=test)


@pytest.fixture(scope="session")
def breakage_run(tmp_path_factory):
    from pycrush.config import load_config
    from pycrush.protocol.oedometer import OedometerTest
    cfg = load_config(DATA / "tiny_breakage.toml")
    run_dir = tmp_path_factory.mktemp("breakage")
    test = OedometerTest(cfg, run_dir, progress=False)
    test.run()
    h5 = run_dir / "results.h5"
    return dict(cfg=cfg, test=test, run_dir=run_dir, comp=_read_table(h5, "compression"),
                events=_read_table(h5, "events"), checks=_read_table(h5, "checks"),
                attrs=_read_attrs(h5, "run"))


