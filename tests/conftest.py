import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))   # tests/scenes.py for every test


@pytest.fixture
def root():
    return ROOT


def pytest_configure(config):
    # OpenMP threads spin-wait and collapse when another process holds a core (docs/lammps-pitfalls.md)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
