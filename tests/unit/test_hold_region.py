"""A static-solve hold that moves only a region ([breakage].hold_region_radii > 0), on the
fake engine: one grain between the plates breaks while a small grain far from it drifts
along the bottom plate. During the hold the far grain is frozen (not one bit of its position
changes, its velocity is zero); after the hold it has its velocity of before, exactly; the
breaking grain's region moves and the hold ends as a whole-specimen hold does."""
import numpy as np
import pytest

from pycrush.engine.fake import FakeEngine
from pycrush.engine.fake_contacts import CylinderWall, Plane
from pycrush.io.store import read_table
from pycrush.run import Hook
from pycrush.run.driver import Driver
from scenes import MassTrace, PlacedOedometer, config

R = 1e-3          # the breaking grain's radius [m]
K = 1e6           # fake contact stiffness [N/m]
FAR = 2           # the far grain's id (the breaking grain is 1)
DRIFT = np.array([1e-3, 0.0, 0.0])     # its velocity along the bottom plate [m/s]


class SpyEngine(FakeEngine):
    """Records the far grain at every freeze, unfreeze and run."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.log = []

    def _far(self):
        p = self.particles(np.array([FAR]))
        return p.position[0].copy(), p.velocity[0].copy()

    def freeze_except(self, ids, skin=None):
        if self._moving is None:
            self.log.append(("freeze", *self._far(), np.isin(FAR, ids)))
        self.skins = getattr(self, "skins", []) + [skin]
        super().freeze_except(ids, skin)

    def unfreeze(self):
        super().unfreeze()
        self.log.append(("unfreeze", *self._far(), False))

    def run(self, steps):
        before = self._far()
        ran = super().run(steps)
        self.log.append(("run", *self._far(), self._moving is not None, *before))
        return ran


class Drift(Hook):
    """Sets the far grain drifting once, after the first chunk."""
    name = "drift"
    done = False

    def after_chunk(self, ctx, steps):
        if not self.done:
            ctx.engine.set_per_atom(np.array([FAR]), velocity=DRIFT[None, :])
            self.done = True
            self.engine = ctx.engine


def _cfg(numerics=None, **breakage):
    return config(numerics=numerics or {},
                  compression={"plate_speed_m_s": 0.05, "displacement_mm": 0.8,
                               "snapshot_interval_mm": 0.2},
                  breakage={"enabled": True, "configuration": 4, "check_interval_s": 3.2e-6,
                            "comminution_limit": 0.1, "expansion": "static_solve",
                            "hold_ramp_steps": 200, "hold_tolerance": 0.05,
                            "hold_max_steps": 1000, **breakage})


class NoFreezeEngine(SpyEngine):
    """An engine without the freeze (LAMMPS where its plugin cannot be built)."""

    def can_freeze(self):
        return False


def _run(tmp_path, engine=SpyEngine, numerics=None, **breakage):
    cfg = _cfg(numerics, **breakage)
    # the breaking grain on the axis (id 1); the far one (id 2, radius R/2, resting on the
    # bottom plate without overlap) 6 R off it, beyond the region of hold_region_radii = 1
    # (2.5 R from the axis)
    centres, radii = [[0, 0, R], [6 * R, 0, 0.5 * R]], [R, 0.5 * R]
    protocol = PlacedOedometer(cfg, centres, radii)
    engines = []

    def make(run_dir, comm=None, append_log=False):
        e = engine(walls=dict(bottom=Plane(+1.0, 0.0), top=Plane(-1.0, protocol.top),
                                 side=CylinderWall(cfg.specimen.radius)),
                      stiffness=K, damping=2.0, box=0.1)
        engines.append(e)
        return e
    drift, masses = Drift(), MassTrace()
    d = Driver(cfg, tmp_path, protocol, engine_factory=make, progress=False, hooks=[drift, masses])
    d.run()
    return cfg, d, engines[-1], masses


def test_the_far_grain_is_frozen_in_the_hold_and_gets_its_velocity_back(tmp_path):
    cfg, d, e, masses = _run(tmp_path, hold_region_radii=1.0)
    ids = e.particles().id
    assert FAR in ids
    freezes = [k for k, row in enumerate(e.log) if row[0] == "freeze"]
    assert freezes, "no hold froze anything"
    for k in freezes:
        _, x0, v0, far_moves = e.log[k]
        assert not far_moves                               # outside the region
        assert v0[0] == pytest.approx(DRIFT[0], rel=1e-9)  # it was drifting when frozen
        end = next(j for j in range(k, len(e.log)) if e.log[j][0] == "unfreeze")
        runs = [row for row in e.log[k:end] if row[0] == "run"]
        assert runs and all(row[3] for row in runs)        # every run of the hold frozen
        for row in runs:
            assert np.array_equal(row[1], x0)              # not one bit moved
            assert np.array_equal(row[2], np.zeros(3))
        after = next(row for row in e.log[end:] if row[0] == "run")
        assert np.array_equal(after[5], v0)                # its velocity back, exactly
    ch = read_table(tmp_path / "results.h5", "checks")
    holds = ch["hold_steps"] > 0
    assert holds.sum() >= 1
    assert np.all(np.isin(ch["hold_end"][holds], [1, 2]))
    assert np.all(ch["hold_steps"][holds] >= 200)          # the ramp ran in full
    # the region moved (the fragments at least), the far grain did not
    assert np.all(ch["hold_moving"][holds] >= cfg.breakage.configuration)
    assert np.all(ch["hold_moving"][~holds] == 0)
    # masses come back and are conserved, as in any hold
    assert masses.compared > 0 and masses.changed == []
    comp = read_table(tmp_path / "results.h5", "compression")
    assert np.all(np.abs(comp["mass_total"] - comp["mass_total"][0]) <= 1e-12 * comp["mass_total"][0])
    assert not d.hook("breakage").growing


@pytest.mark.parametrize("engine,region", [(SpyEngine, 0.0), (NoFreezeEngine, 1.0)])
def test_without_a_region_the_far_grain_drifts_on_through_the_hold(tmp_path, engine, region):
    """hold_region_radii = 0, or an engine that cannot freeze: the whole specimen moves in
    a hold; nothing is frozen."""
    cfg, d, e, _ = _run(tmp_path, engine=engine, hold_region_radii=region)
    assert cfg.breakage.hold_region_radii == region
    assert not any(row[0] == "freeze" for row in e.log)
    ch = read_table(tmp_path / "results.h5", "checks")
    holds = ch["hold_steps"] > 0
    assert holds.sum() >= 1 and np.all(ch["hold_moving"] == 0)
    # the far grain kept drifting while the plates were held
    moved = [row for row in e.log if row[0] == "run" and not np.array_equal(row[1], row[4])]
    assert moved


@pytest.mark.parametrize("bad", [-1.0, 101.0])
def test_a_region_out_of_range_is_a_one_line_error(bad):
    from pycrush.config import ConfigError
    with pytest.raises(ConfigError, match="hold_region_radii"):
        _cfg(hold_region_radii=bad)


def test_a_region_hold_asks_for_its_own_neighbour_skin_and_only_that(tmp_path):
    """[numerics].region_hold_skin_factor: every freeze of a region hold passes the engine
    that many loading skins; at the default (1) none is passed (the input's stays)."""
    _, _, e, _ = _run(tmp_path / "default", hold_region_radii=1.0)
    assert e.skins and all(s is None for s in e.skins)
    cfg, _, e, _ = _run(tmp_path / "wide", hold_region_radii=1.0,
                        numerics={"region_hold_skin_factor": 3.0})
    skin = cfg.numerics.neighbor_skin_fraction * cfg.specimen.d_min
    assert cfg.numerics.region_hold_skin_factor == 3.0
    assert e.skins and all(s == pytest.approx(3.0 * skin, rel=1e-12) for s in e.skins)

