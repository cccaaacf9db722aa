"""benchmarks/knob_from_checkpoint.py --to-mm judges an exact change by whether the two
continuations are the same run to the bit: its comparison must find a difference in any
column of the run's tables or any snapshot file, and ignore only the wall times."""
import sys

import h5py
import numpy as np
import pytest


@pytest.fixture
def differences(root):
    sys.path.insert(0, str(root / "benchmarks"))
    from knob_from_checkpoint import differences
    return differences


def _folder(path, force=1.0, wall=0.0, dump="x 1.0\n"):
    (path / "snapshots").mkdir(parents=True)
    (path / "snapshots" / "particles.0001.txt").write_text(dump)
    with h5py.File(path / "results.h5", "w") as h:
        h.create_group("events").create_dataset("force", data=np.array([force, np.nan]))
        h.create_group("checks").create_dataset("ratio_max", data=np.array([0.5, 0.9]))
        c = h.create_group("compression")
        c.create_dataset("stress_vertical", data=np.array([1e5, 2e5]))
        c.create_dataset("wall_time", data=np.array([wall, wall + 1.0]))
    return path


def test_the_same_run_with_other_wall_times_is_the_same(tmp_path, differences):
    a, b = _folder(tmp_path / "a"), _folder(tmp_path / "b", wall=7.0)
    assert differences(a, b) == []


def test_a_last_bit_or_a_snapshot_byte_is_a_difference(tmp_path, differences):
    a = _folder(tmp_path / "a")
    b = _folder(tmp_path / "b", force=np.nextafter(1.0, 2.0))
    c = _folder(tmp_path / "c", dump="x 1.00000000001\n")
    assert differences(a, b) == ["events.force"]
    assert differences(a, c) == ["snapshots/particles.0001.txt"]


def test_the_travel_at_a_checkpoint_is_where_the_plates_saved_motion_puts_them(tmp_path, root):
    import json
    sys.path.insert(0, str(root / "benchmarks"))
    from knob_from_checkpoint import checkpoint_travel_mm
    # plates at 0.01 m/s each way, saved 0.002 s before the checkpoint 1 mm apart from their
    # starts in all: 1 mm + 2 x 0.01 m/s x 0.002 s = 1.04 mm
    ck = dict(stage="compress", time=0.5,
              protocol=dict(z_bottom0=0.0, z_top0=0.015),
              walls=dict(bottom=dict(x0=0.0005, v=0.01, t0=0.498),
                         top=dict(x0=0.0145, v=-0.01, t0=0.498),
                         side=dict(x0=0.03, v=0.0, t0=0.498)))
    (tmp_path / "checkpoint.json").write_text(json.dumps(ck))
    assert checkpoint_travel_mm(tmp_path) == pytest.approx(1.04, rel=1e-12)
    (tmp_path / "checkpoint.json").write_text(json.dumps(dict(ck, stage="consolidate")))
    assert checkpoint_travel_mm(tmp_path) == 0.0
