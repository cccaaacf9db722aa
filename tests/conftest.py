import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def root():
    return ROOT


def pytest_configure(config):
    # OpenMP threads spin-wait and collapse when another process holds a core (docs/lammps-pitfalls.md)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
