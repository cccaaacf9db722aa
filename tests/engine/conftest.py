from pathlib import Path

import pytest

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
