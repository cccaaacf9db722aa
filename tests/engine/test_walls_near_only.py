"""The wall fixes kept to the particles near a wall (``[numerics].walls_near_only``, the
pycrush plugin ``fix near/walls``) give the run of the walls on every particle, bit for bit.

Two scenes whose runs would differ if a particle that touches a wall were ever left out of
the group the wall fixes act on (its wall force and contact history would be missing):

- the hexagonal layer of seven 3 mm grains crushed with 4-fragment breakage and static-solve
  holds: particles are created (fragments of a parent touching both plates, some of them in
  its middle, more than the margin from any wall) and grow inside LAMMPS within runs. With
  holds that move a region, the frozen particles' wall contacts are also left out of the
  wall fixes after the first run of each freeze and kept by pycrush instead
  (lammps_freeze.FrozenWalls): every read of them during and right after the hold (breakage
  checks, the loading's mass scaling, plate stresses) must give what the walls computed;
- two square layers of nine 2 mm grains on the plates, one grain between their centres, and
  one free grain between the layers, 2 mm from each plate and 1.4 mm from the side wall
  (out of the group: the margin is 1.25 skins, 0.25 mm), shot at 1 m/s towards the side
  wall: it reaches it after 1.4 ms and bounces back (the run lasts 2.5 ms); left out of
  the group it would fly through the wall.

Each runs twice, with and without the plugin, and everything written must be equal to the
bit. Both also assert that the group left particles out, so the comparison is not between
two runs of the same thing.
"""
import dataclasses

import numpy as np
import pytest

from pycrush.io.store import read_table
from pycrush.run.hooks import Hook
from scenes import HEX_R, config, hex_config, hex_layer, placed_driver

TABLES = ("events", "checks", "compression")


class Watch(Hook):
    """After every chunk: the share of particles the wall fixes looked at, and the x
    velocity of particle ``pid``."""
    name = "watch"

    def __init__(self, pid: int = 0):
        self.pid, self.shares, self.vx = pid, [], []

    def after_chunk(self, ctx, steps):
        self.shares.append(ctx.engine.near_walls_share())
        self.frozen_wall_contacts = ctx.engine.freeze.walls.captured
        if self.pid:
            p = ctx.engine.particles(np.array([self.pid]))
            self.vx.append(float(p.velocity[0, 0]))


class Shoot(Hook):
    """Before the first run: particle ``pid`` moves at ``speed`` along +x."""
    name = "shoot"

    def __init__(self, pid: int, speed: float):
        self.pid, self.speed, self.done = pid, speed, False

    def steps_wanted(self, ctx):
        if not self.done:
            self.done = True
            ctx.engine.set_per_atom(np.array([self.pid]), velocity=np.array([[self.speed, 0.0, 0.0]]))
        return None


def _with_walls(cfg, near: bool):
    return dataclasses.replace(cfg, numerics=dataclasses.replace(cfg.numerics, walls_near_only=near))


def _pair(tmp_path, cfg, scene, hooks_for, tables=TABLES):
    """The same scene with the walls near only and on every particle: the two run folders'
    tables, and the near-only run's hooks."""
    out = {}
    for near in (True, False):
        hooks = hooks_for()
        d = placed_driver(_with_walls(cfg, near), tmp_path / str(near), *scene, engine="lammps",
                          hooks=hooks)
        d.run()
        out[near] = ({t: read_table(tmp_path / str(near) / "results.h5", t) for t in tables}, hooks)
    return out


def _assert_same(out):
    (a, _), (b, _) = out[True], out[False]
    for table in a:
        assert a[table].keys() == b[table].keys()
        for k in a[table]:
            if k == "wall_time":          # (seconds of this machine's clock)
                continue
            np.testing.assert_array_equal(a[table][k], b[table][k], err_msg=f"{table}/{k}")


@pytest.mark.parametrize("region, skin, style", [(0.0, 1.0, "bin"), (1.0, 1.0, "bin"),
                                                 (1.0, 4.0, "bin"), (1.0, 4.0, "multi")])
def test_breaking_with_the_walls_near_only_is_the_run_with_every_particle_bit_for_bit(
        tmp_path, region, skin, style):
    """Whole-specimen holds, and holds that move only a region (1 parent radius beyond each
    breaking parent: frozen particles near a wall stay in the group, as they are now), with
    the loading's neighbour skin and with 4 of them during the region holds (the near-walls
    margin widened with it, back after each hold), also with multi lists (whose size classes
    the skin's 'neighbor' command would set back to one)."""
    cfg = hex_config(expansion="static_solve", hold_ramp_steps=2000, hold_max_steps=50_000,
                     hold_region_radii=region)
    cfg = dataclasses.replace(cfg, numerics=dataclasses.replace(
        cfg.numerics, region_hold_skin_factor=skin, neighbor_style=style))
    if style == "multi":    # (its size classes reach 1.1 x the largest diameter: 3 mm here)
        cfg = dataclasses.replace(cfg, specimen=dataclasses.replace(
            cfg.specimen, particle_diameter_max_mm=2 * HEX_R * 1e3))
    out = _pair(tmp_path, cfg, hex_layer(HEX_R), lambda: [Watch()])
    _assert_same(out)
    tables, (watch,) = out[True]
    if skin != 1.0:     # the skin was changed for every hold and given back after it
        lines = (tmp_path / "True" / "lammps_input.lmp").read_text().splitlines()
        skins = [float(line.split()[1]) for line in lines if line.startswith("neighbor ")]
        loading = skins[0]
        widened = [x for x in skins if x != loading]
        assert widened and all(x == pytest.approx(skin * loading) for x in widened)
        # (the input's own line comes again at every checkpoint reload too)
        assert all(b == loading for a, b in zip(skins, skins[1:]) if a != loading)
        assert skins[-1] == loading
        margins = [line for line in lines if line.startswith("fix_modify pc_near_walls margin")]
        assert len(margins) == 2 * len(widened)
        if style == "multi":    # the input's size classes came again after every change
            classes = [k for k, line in enumerate(lines) if "collection/interval" in line]
            assert len(classes) >= 2 * len(widened)
    assert len(tables["events"]["step"]) >= 7               # the layer broke, fragments made
    assert min(watch.shares) < 1.0                           # fragments were left out
    if region:                                               # holds froze part of the layer
        holds = tables["checks"]["hold_steps"] > 0
        assert (tables["checks"]["hold_moving"][holds] > 0).any()
        # and frozen particles touched walls: their wall contacts were kept, not computed
        assert watch.frozen_wall_contacts > 50
    else:
        assert watch.frozen_wall_contacts == 0
    assert out[False][1][0].shares == [1.0] * len(out[False][1][0].shares)


def _layers_and_a_free_grain(r: float = 1e-3):
    k = np.arange(3) - 1.0
    x, y = np.meshgrid(2 * r * k, 2 * r * k)
    layer = lambda z: np.column_stack([x.ravel(), y.ravel(), np.full(9, z)])  # noqa: E731
    centres = np.concatenate([layer(r), [[0.0, 0.0, 3 * r]], layer(5 * r), [[2.6 * r, 0.0, 3 * r]]])
    return centres, np.full(len(centres), r)


def test_a_particle_that_flies_into_the_side_wall_from_outside_the_group_bounces_off_it(tmp_path):
    cfg = config(specimen={"cylinder_diameter_mm": 10.0, "particle_diameter_min_mm": 2.0,
                           "particle_diameter_max_mm": 2.0},
                 compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.05,
                              "snapshot_interval_mm": 0.025},
                 # the shot grain's 5.5 uJ are not the plates' work: the blow-up guard would stop it
                 numerics={"kinetic_energy_limit": 1e3})
    centres, radii = _layers_and_a_free_grain()
    pid = len(centres)                 # the free grain, 1.4 mm from the side wall (radius 5 mm)
    out = _pair(tmp_path, cfg, (centres, radii), lambda: [Shoot(pid, 1.0), Watch(pid)],
                tables=("compression",))
    _assert_same(out)
    watch = out[True][1][1]
    assert watch.vx == out[False][1][1].vx
    assert min(watch.shares) < 1.0
    assert watch.vx[0] > 0.9                                 # on its way out ...
    assert watch.vx[-1] < -0.2                               # ... and back from the wall
