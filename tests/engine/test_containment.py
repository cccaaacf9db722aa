"""A particle shot through a wall is put back inside (pycrush/run/containment.py).

The scene: the hexagonal layer of seven 3 mm grains in its cylinder, compressed without
breakage. Just before the second chunk's run a hook places one outer grain 0.1 mm beyond the
side wall (its whole sphere outside: the wall no longer touches it), moving outwards at 0.5
m/s, which is where a fragment shot through a wall ends up. (A sphere whose centre is beyond
the wall but still within its radius of it is pushed *outwards* by the region wall: placed
0.3 mm beyond, a 3 mm grain left at 210 m/s after one step, docs/lammps-pitfalls.md 23.) The
outcome is certain: a chunk moves it by 0.5 m/s x about 0.5 ms = 0.24 mm, less than what is
left of the box's margin beyond the wall (the largest grain, 2.2 mm, minus 1.6 mm), so it is
still in the box after that run; without the return it leaves the box within a few chunks.
"""
import numpy as np
import pytest

from pycrush.engine import LostAtomsError
from pycrush.io.store import read_table
from pycrush.run.driver import RunFailed
from pycrush.run.hooks import Hook
from scenes import HEX_R, config, hex_layer, placed_driver

SPEED = 0.5


class ShootThroughWall(Hook):
    """Just before the second chunk's run (``steps_wanted`` is asked right before each run),
    as a fragment shot through a wall during a run would be at its end."""
    name = "shoot"

    def __init__(self, ids=(2,)):
        self.ids, self.chunks, self.done = np.array(ids), 0, False

    def after_chunk(self, ctx, steps):
        self.chunks += 1

    def steps_wanted(self, ctx):
        if self.done or self.chunks < 1:
            return None
        self.done = True
        e, c = ctx.engine, ctx.container
        p = e.particles(self.ids)
        x = p.position.copy()
        unit = x[:, :2] / np.hypot(x[:, 0], x[:, 1])[:, None]
        x[:, :2] = unit * (c.radius + p.radius + 0.1e-3)[:, None]      # clear of the wall, outside
        v = np.column_stack([SPEED * unit, np.zeros(len(p.id))])
        e.set_per_atom(p.id, position=x, velocity=v)
        return None


def hex_scene(**numerics):
    return config(specimen={"cylinder_diameter_mm": 6 * HEX_R * 1e3 - 0.01,
                            "particle_diameter_min_mm": 2.2, "particle_diameter_max_mm": 2.2},
                  compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.2,
                               "snapshot_interval_mm": 0.1},
                  numerics=numerics)


def test_a_particle_shot_through_the_side_wall_comes_back_and_the_run_goes_on(tmp_path):
    cfg = hex_scene()
    driver = placed_driver(cfg, tmp_path, *hex_layer(HEX_R), engine="lammps", hooks=[ShootThroughWall()])
    summary = driver.run()
    assert driver.counters["returned"] == 1
    assert len(driver.warnings) == 1 and "particle 2 " in driver.warnings[0]
    assert "put back touching it, at rest" in driver.warnings[0]
    comp = read_table(tmp_path / "results.h5", "compression")
    assert comp["particles"][-1] == 7
    m0 = comp["mass_total"][0]
    assert np.all(np.abs(comp["mass_total"] - m0) <= 1e-12 * m0)
    assert summary["returned"] == 1


def test_without_the_return_the_same_shot_ends_the_run(tmp_path):
    cfg = hex_scene(return_escaped_max=0)
    driver = placed_driver(cfg, tmp_path, *hex_layer(HEX_R), engine="lammps", hooks=[ShootThroughWall()])
    with pytest.raises((LostAtomsError, RunFailed)):
        driver.run()


def test_touching_inside_puts_centres_one_radius_inside_each_wall():
    from pycrush.protocols.container import Cylinder

    class Walls:
        def wall_position(self, name):
            return dict(side=0.01, bottom=0.0, top=0.005)[name]

    c = Cylinder(Walls())
    x = np.array([[0.012, 0.0, 0.002],          # beyond the side wall
                  [0.0, 0.003, -0.001],         # below the bottom plate
                  [0.006, 0.0, 0.0049],         # inside, but closer to the top than r
                  [0.0, 0.0, 0.0025]])          # well inside: unchanged
    r = np.full(4, 0.0005)
    y = c.touching_inside(x, r)
    np.testing.assert_allclose(y[0], [0.0095, 0.0, 0.002])
    np.testing.assert_allclose(y[1], [0.0, 0.003, 0.0005])
    np.testing.assert_allclose(y[2], [0.006, 0.0, 0.0045])
    np.testing.assert_array_equal(y[3], x[3])
    assert not c.outside(y).any()


def test_more_escapes_at_once_than_allowed_stop_the_run_as_a_blow_up(tmp_path):
    cfg = hex_scene(return_escaped_max=1)
    driver = placed_driver(cfg, tmp_path, *hex_layer(HEX_R), engine="lammps",
                           hooks=[ShootThroughWall(ids=(2, 5))])
    with pytest.raises(RunFailed, match=r"2 particles passed the container's walls at once .*"
                                         r"return_escaped_max = 1.*blow-up") as err:
        driver.run()
    assert "\n" not in str(err.value)
    assert (tmp_path / "results.h5").is_file()
