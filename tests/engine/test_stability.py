"""Numerical stability on hard cases, each a hand-placed scene whose outcome is certain.

Bounds stated here are the engine's own: the kinetic energy at the end of a fragment ramp is
compared with the energy fed in during the ramp ([breakage].ramp_energy_factor = 1, a
warning when exceeded), and a run stops when the kinetic energy exceeds the energy
available (wall work + growth work + kinetic and elastic energy at the start of loading,
[numerics].kinetic_energy_limit). Cases 1 and 2 of issue 7 (growth in a jammed layer at
about 20 MPa; many neighbours breaking at the same check) are the confined hexagonal layer
of test_breakage_run.py.
"""
import json
import re
import tomllib

import numpy as np
import pytest

from pycrush.config import config_from_dict
from pycrush.engine import EngineError
from pycrush.io.contacts import read_contacts
from pycrush.io.dumps import read_atom_dump
from pycrush.io.store import read_table
from pycrush.run import RunFailed
from pycrush.state import WALL_BOTTOM, WALL_SIDE, WALL_TOP
from scenes import Sabotage, config, hex_layer, jitter, placed_driver, square_layer

from .conftest import DATA
from .test_breakage_run import R, hex_config


def _ke_ratios(run_dir):
    ch = read_table(run_dir / "results.h5", "checks")
    done = np.isfinite(ch["ke_after_ramp"])
    return ch["ke_after_ramp"][done] / ch["ke_bound"][done]


def _assert_inside(run_dir, cfg):
    comp = read_table(run_dir / "results.h5", "compression")
    last = read_atom_dump(sorted((run_dir / "snapshots").glob("atoms.*.lammpstrj"))[-1])
    assert len(last.id) == comp["particles"][-1]
    assert np.hypot(last.position[:, 0], last.position[:, 1]).max() < cfg.specimen.radius
    z_bottom = comp["displacement"][-1] / 2
    assert last.position[:, 2].min() > z_bottom
    assert last.position[:, 2].max() < z_bottom + comp["height"][-1]


def _placed(**breakage):
    return config(compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.5,
                               "snapshot_interval_mm": 0.25},
                  breakage={"enabled": True, "configuration": 45, "check_interval_s": 4.8e-6,
                            "expansion": "concurrent", **breakage})


def test_grains_touching_a_plate_and_the_side_wall_break_inside(tmp_path, jitter_seed):
    """Hard case 3: the confined hexagonal layer crushed into 45 fragments per grain. The six
    outer grains are 5 um into the side wall and touch both plates at once; their smallest
    fragments (0.15 mm, less than the plate overlap at breakage) would start beyond a wall
    and escape unless the parent's pattern is moved inside. (Perturbed: 0.05 % of a radius,
    so the outer grains stay pressed into the wall: nothing in this layer pushes them out.)"""
    cfg = hex_config(configuration=45)
    cfg = cfg.__class__(**{**cfg.__dict__, "compression": cfg.compression.__class__(
        plate_speed_m_s=0.01, displacement_mm=0.4, snapshot_interval_mm=0.1)})
    centres, radii = jitter(*hex_layer(R), jitter_seed, fraction=5e-4)
    placed_driver(cfg, tmp_path, centres, radii, engine="lammps").run()
    # at 0.1 mm (below the crushing load) every outer grain touches both plates and the wall
    before = read_contacts(tmp_path / "snapshots" / "contacts.0001.txt")
    for grain in range(2, 8):
        assert {WALL_BOTTOM, WALL_TOP, WALL_SIDE} <= set(before.id2[before.id1 == grain].tolist())
    ev = read_table(tmp_path / "results.h5", "events")
    checks = read_table(tmp_path / "results.h5", "checks")
    assert set(range(2, 8)) <= set(ev["parent_id"].tolist())
    assert checks["fragments_moved_inside"].sum() > 0
    comp = read_table(tmp_path / "results.h5", "compression")
    assert np.all(np.abs(comp["mass_total"] / comp["mass_total"][0] - 1) < 1e-12)
    _assert_inside(tmp_path, cfg)


def test_adaptive_time_step_keeps_small_fragments_stable(tmp_path):
    """Hard case 4: a 3 mm grain breaks into 45 fragments, the smallest 0.35 mm (a tenth of
    the grain; d_limit = 0.1 d_min), at time-step safety 0.5. With the adaptive step the run
    is stable; with the step of the original grain (4.3 x the small fragments' Rayleigh step)
    it blows up and is stopped with a clear error, files kept."""
    outcomes = {}
    for adaptive in (True, False):
        cfg = config(compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.6,
                                  "snapshot_interval_mm": 0.3},
                     # true masses (loading mass scaling, on by default, would make the
                     # pieces stable at the grain's step: tests/engine/test_loading_stability_run.py)
                     numerics={"timestep_safety": 0.5, "mass_scaling_fraction": 0.0},
                     breakage={"enabled": True, "configuration": 45, "check_interval_s": 4.8e-6,
                               "adaptive_timestep": adaptive, "comminution_limit": 0.1,
                               "expansion": "concurrent"})
        out = tmp_path / f"adaptive_{adaptive}"
        out.mkdir()
        d = placed_driver(cfg, out, [[0, 0, R]], [R], engine="lammps")
        try:
            d.run()
            outcomes[adaptive] = ("finished", d)
        except (RunFailed, EngineError) as exc:
            outcomes[adaptive] = (str(exc), d)
    status, d = outcomes[True]
    assert status == "finished"
    comp = read_table(d.run_dir / "results.h5", "compression")
    assert comp["events"][-1] == 1
    assert comp["timestep"][-1] < 0.2 * comp["timestep"][0]
    ratios = _ke_ratios(d.run_dir)
    assert len(ratios) == 1 and ratios[0] < 1 and not d.warnings
    status, d = outcomes[False]
    assert status != "finished", "the fixed step did not blow up: this case no longer tests stability"
    assert "escaped" in status or "blow-up" in status, status
    assert (d.run_dir / "results.h5").is_file() and (d.run_dir / "checkpoint.json").is_file()


@pytest.mark.parametrize("configuration", [4, 45])
def test_largest_and_smallest_expansion_are_stable_at_the_default_ramp(tmp_path, configuration,
                                                                       jitter_seed):
    """Hard case 5a: 4 fragments grow by s = 1.40, 45 by s = 1.157; in the confined hexagonal
    layer every ramp at the default length (3.2 ms, about 3300 steps) ends with kinetic energy far below
    the energy fed in during it (measured: at most 0.04 of it for both)."""
    cfg = hex_config(configuration=configuration)
    cfg = cfg.__class__(**{**cfg.__dict__, "compression": cfg.compression.__class__(
        plate_speed_m_s=0.01, displacement_mm=0.4, snapshot_interval_mm=0.2)})
    d = placed_driver(cfg, tmp_path, *jitter(*hex_layer(R), jitter_seed), engine="lammps")
    d.run()
    assert cfg.breakage.ramp_duration_s == 3.2e-3
    ratios = _ke_ratios(tmp_path)
    assert len(ratios) >= 1 and np.all(ratios < 0.5)
    assert json.loads((tmp_path / "summary.json").read_text())["warnings"] == []
    _assert_inside(tmp_path, cfg)


def test_a_too_short_ramp_is_warned_about(tmp_path, capfd, jitter_seed):
    """Hard case 5b: nine 3 mm grains in a free square layer, 4 fragments grown in 19 us (20 steps):
    the fragments fly apart and crush each other, and after their ramps the kinetic energy
    is several times the energy fed in (measured 2026-12-13: 4.2 x the bound; the default
    ramp ends at 0.28 of it). The warning is in log.lammps, on stderr and in
    summary.json (and a run that then blows up, as a perturbed layer did, stops after it)."""
    cfg = config(compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.6,
                              "snapshot_interval_mm": 0.2},
                 specimen={"particle_diameter_min_mm": 2.0},
                 breakage={"enabled": True, "configuration": 4, "check_interval_s": 1.9e-5,
                           "ramp_duration_s": 1.9e-5, "comminution_limit": 0.25,
                           "expansion": "concurrent"})
    d = placed_driver(cfg, tmp_path, *jitter(*square_layer(3, R), jitter_seed), engine="lammps")
    try:
        d.run()
    except (RunFailed, EngineError):
        pass            # the blown-apart fragments may then leave the box: warned first
    assert d.warnings and all("the ramp may be too short" in w for w in d.warnings)
    # where the energy is: its rotational share, how many particles hold 90 %, the largest
    assert all(re.search(r"\d+ % of it rotational, 90 % in \d+ particle\(s\); the most in "
                         r"particle \d+ \(radius \d+ um", w) for w in d.warnings)
    assert np.max(_ke_ratios(tmp_path)) > 2          # well above the bound (1)
    assert "pycrush: warning: " in capfd.readouterr().err
    assert "pycrush warning: " in (tmp_path / "log.lammps").read_text()
    assert json.loads((tmp_path / "summary.json").read_text())["warnings"] == d.warnings


@pytest.mark.parametrize("how, message", [("escape", "escaped the container"), ("nan", "NaN")])
def test_escape_or_nan_stops_the_run_and_keeps_the_files(tmp_path, how, message):
    """Hard case 7: the run stops with a message naming the particle and the cause; every
    file written so far stays readable."""
    cfg = config(compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.5,
                              "snapshot_interval_mm": 0.25, "chunk_steps": 50})
    d = placed_driver(cfg, tmp_path, *hex_layer(R), engine="lammps", hooks=[Sabotage(how)])
    with pytest.raises((RunFailed, EngineError), match=message) as exc:
        d.run()
    assert "\n" not in str(exc.value)
    comp = read_table(tmp_path / "results.h5", "compression")
    assert comp["index"].size >= 1
    state = json.loads((tmp_path / "checkpoint.json").read_text())
    assert (tmp_path / state["restart"]).is_file()
    for name in ("config.toml", "summary.json", "log.lammps", "lammps_input.lmp"):
        assert (tmp_path / name).stat().st_size > 0
    assert read_atom_dump(tmp_path / "snapshots" / "atoms.0000.lammpstrj").id.size == 7


@pytest.mark.parametrize("changes, message", [
    ({"numerics": {"timestep_safety": 1.5}}, r"\[numerics\]\.timestep_safety = 1.5: must be a float in \(0, 1\]"),
    ({"compression": {"plate_speed_m_s": 0.5}}, r"\[compression\]\.plate_speed_m_s = 0.5: inertial number .* above 1e-2"),
    ({"compression": {"plate_speed_m_s": 0.05}, "numerics": {"density_scaling": 100.0}},
     r"plate_speed_m_s = 0.05: inertial number .*density_scaling = 100; must be <="),
])
def test_unsafe_numerics_are_refused_before_anything_runs(tmp_path, capsys, changes, message):
    """Hard case 6: a time-step safety factor above 1, or loading that is not quasi-static
    (inertial number above 1e-2 at the consolidation stress, mass scaling included), is
    refused with the reason and the limit before any file is written."""
    import tomli_w
    from pycrush.cli import main
    data = tomllib.loads((DATA / "tiny.toml").read_text())
    for section, values in changes.items():
        data.setdefault(section, {}).update(values)
    cfg = tmp_path / "unsafe.toml"
    cfg.write_text(tomli_w.dumps(data))
    out = tmp_path / "run"
    assert main(["run", str(cfg), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and re.search(message, err), err
    assert not out.exists()
    config_from_dict(tomllib.loads((DATA / "tiny.toml").read_text()))   # the base is valid


def _lattice_engine():
    """27 loaded, frictional spheres (tests/scenes.loaded_lattice) after 100 steps: moving,
    spinning (20 rad/s kicks) and in contact, in LAMMPS."""
    from pycrush.engine.lammps import LammpsEngine
    from scenes import SETUP, loaded_lattice
    e = LammpsEngine(None)
    e.commands(SETUP)
    e.command("fix pc_true_mass all property/atom d_true_mass ghost yes")   # (SETUP lacks it)
    loaded_lattice(e, 3)
    e.run(100)
    return e


def _kinetic_energy(engine):
    """Translational + rotational kinetic energy from LAMMPS' own masses, radii, velocities
    and spins (its computes keep their value until the step changes, so they cannot see a
    change made between runs)."""
    p = engine.particles()
    return float(0.5 * (p.mass * (p.velocity ** 2).sum(1)).sum()
                 + 0.5 * (0.4 * p.mass * p.radius ** 2 * (p.omega ** 2).sum(1)).sum())


def _momenta(engine, ids):
    p = engine.particles(ids)
    inertia = 0.4 * p.mass * p.radius ** 2
    return p.mass[:, None] * p.velocity, inertia[:, None] * p.omega


def test_raising_masses_for_a_stable_step_adds_no_kinetic_energy():
    """stiffen() (the static-solve hold's stability bound after every run) raises the masses
    of spinning, moving spheres by up to two orders of magnitude (a bound of omega dt 0.02):
    each one keeps its momentum and angular momentum, and the kinetic energy (from LAMMPS'
    own masses, radii, velocities and spins; the same as its computes before the change)
    falls.
    With the spin left as it was (before 2026-12-24), the rotational energy rose by the mass
    ratio: here the total rose 28x; now it falls to 3.5 %."""
    from pycrush.breakage.hold import rotation_factor, stiffen
    from pycrush.mechanics import effective_modulus
    with _lattice_engine() as e:
        ids = e.particles().id
        assert _kinetic_energy(e) == pytest.approx(e.kinetic_energy(), rel=1e-9)
        # spins of 2,000 rad/s (a surface speed of 2 m/s): the energy is mostly rotational
        e.set_per_atom(ids, omega=np.random.default_rng(1).normal(0.0, 2000.0, (len(ids), 3)))
        ke0 = _kinetic_energy(e)
        mass0 = e.particles().mass.copy()
        p0, l0 = _momenta(e, ids)
        raised, before = stiffen(e, effective_modulus(7.8e9, 0.3), rotation_factor(0.3), 1e-7, 0.02)
        assert len(raised) == len(ids) and np.array_equal(before, mass0)
        ratio = e.particles().mass / mass0
        assert ratio.min() > 5.0
        p1, l1 = _momenta(e, ids)
        assert np.allclose(p1, p0, rtol=1e-12, atol=0) and np.allclose(l1, l0, rtol=1e-12, atol=0)
        assert _kinetic_energy(e) < ke0 / 5.0


def test_loading_masses_that_fall_keep_velocity_and_spin(tmp_path):
    """LoadingMasses.stabilize sets every mass to its rule (size and contacts), both ways:
    where it lowers a mass (here every one, from 10x its physical mass) the velocity and spin
    stay, so the kinetic energy falls with the mass; a falling mass that kept its momentum
    raised the energy by the mass ratio (before 2026-12-24: 10x here)."""
    from types import SimpleNamespace
    from pycrush.breakage.hold import rotation_factor
    from pycrush.breakage.loading_masses import LoadingMasses
    from pycrush.mechanics import effective_modulus
    cfg = config(numerics={"mass_scaling_fraction": 0.5, "loading_stable_omega_dt": 0.5})
    hold = SimpleNamespace(youngs_star=effective_modulus(7.8e9, 0.3), rot_factor=rotation_factor(0.3))
    masses = LoadingMasses(cfg, hold)
    with _lattice_engine() as e:
        p = e.particles()
        e.set_per_atom(p.id, mass=10.0 * p.mass, true_mass=p.mass)
        ke_heavy = _kinetic_energy(e)
        v0, w0 = p.velocity.copy(), p.omega.copy()
        masses.stabilize(SimpleNamespace(engine=e, dt=1e-7))
        after = e.particles()
        assert np.all(after.mass < 10.0 * p.mass)                  # every mass fell
        assert np.array_equal(after.velocity, v0) and np.array_equal(after.omega, w0)
        assert _kinetic_energy(e) < ke_heavy * (1 - 1e-9)


def test_lammps_growth_keeps_the_spin_and_the_hold_keeps_the_angular_momentum():
    """In LAMMPS (Engine.start_growth: fix adapt diameter, mass no) three free spheres
    spinning at 1,000 rad/s and grown 4x in radius keep their spin, so their angular
    momentum rises 16x; with keep_angular_momentum after every run (as the static-solve hold
    does) it stays, to round-off. The same helper as on the fake engine
    (tests/unit/test_breakage.py), here against LAMMPS' own integration and inertia."""
    from pycrush.engine.lammps import LammpsEngine
    from scenes import SETUP
    from unit.test_breakage import _spinning_growth
    for keep, gain in ((False, 16.0), (True, 1.0)):
        with LammpsEngine(None) as e:
            e.commands(SETUP)
            e.command("fix pc_true_mass all property/atom d_true_mass ghost yes")
            (l0, _), (l1, _) = _spinning_growth(keep, engine=e)
            assert l1 == pytest.approx(gain * l0, rel=1e-9, abs=1e-30)
