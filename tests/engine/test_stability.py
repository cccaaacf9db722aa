"""Numerical stability on hard cases (issue 7), each on a tiny specimen or a placed grain.

Bounds stated here are the engine's own: the kinetic energy at the end of a fragment ramp is
compared with the plate work of one ramp ([breakage].ramp_energy_factor = 1, a warning when
exceeded), and a run stops when the kinetic energy exceeds the energy available (plate work
+ kinetic and elastic energy at the start of compression, [numerics].kinetic_energy_limit).
"""
import json
import tomllib

import numpy as np
import pytest

from pycrush.config import config_from_dict
from pycrush.engine.session import EngineError
from pycrush.io.contacts import read_contacts
from pycrush.io.dumps import read_atom_dump
from pycrush.io.store import read_table
from pycrush.protocol.oedometer import OedometerTest, RunFailed
from pycrush.state import WALL_BOTTOM, WALL_SIDE, WALL_TOP

from .conftest import DATA
from .scenes import PlacedGrains

pytestmark = pytest.mark.lammps


def _tiny(**sections):
    data = tomllib.loads((DATA / "tiny_breakage.toml").read_text())
    for name, values in sections.items():
        data.setdefault(name, {}).update(values)
    return data


def _specimen(tmp_path_factory, stress_kpa):
    data = _tiny(consolidation={"stress_kpa": stress_kpa})
    folder = tmp_path_factory.mktemp(f"specimen_{int(stress_kpa)}kpa")
    OedometerTest(config_from_dict(data), folder, progress=False).run(stop_after="consolidate")
    return data, folder


@pytest.fixture(scope="module")
def specimen_100kpa(tmp_path_factory):
    return _specimen(tmp_path_factory, 100.0)


@pytest.fixture(scope="module")
def specimen_20mpa(tmp_path_factory):
    return _specimen(tmp_path_factory, 20000.0)


def _compress(specimen, out, **sections):
    data, folder = specimen
    data = json.loads(json.dumps(data))
    for name, values in sections.items():
        data.setdefault(name, {}).update(values)
    cfg = config_from_dict(data)
    test = OedometerTest(cfg, out, progress=False)
    test.run(start_from=folder)
    h5 = out / "results.h5"
    return dict(test=test, cfg=cfg, comp=read_table(h5, "compression"),
                checks=read_table(h5, "checks"), events=read_table(h5, "events"))


def _assert_inside(run_dir, cfg, z_bottom0):
    """Every centre of the last snapshot inside the cylinder and between the plates."""
    comp = read_table(run_dir / "results.h5", "compression")
    last = sorted((run_dir / "snapshots").glob("atoms.*.lammpstrj"))[-1]
    atoms = read_atom_dump(last)
    assert len(atoms.id) == comp["particles"][-1]
    rho = np.hypot(atoms.position[:, 0], atoms.position[:, 1])
    assert rho.max() < cfg.specimen.radius
    z_bottom = z_bottom0 + comp["displacement"][-1] / 2     # both plates move by half
    z = atoms.position[:, 2]
    assert z.min() > z_bottom and z.max() < z_bottom + comp["height"][-1]


def _assert_conserved_and_inside(run):
    """Mass to round-off, particle count from the event log, every centre in the container."""
    comp, ev, test = run["comp"], run["events"], run["test"]
    assert np.all(np.abs(comp["mass_total"] / comp["mass_total"][0] - 1) < 1e-12)
    assert comp["particles"][-1] == comp["particles"][0] + int(np.sum(ev["fragments"] - 1))
    _assert_inside(test.run_dir, test.cfg, test.z_bottom0)


def _finished_ramps(checks):
    done = (checks["broken"] > 0) & np.isfinite(checks["ke_after_ramp"])
    return checks["ke_after_ramp"][done], checks["ke_bound"][done]


def test_fragment_growth_in_a_jammed_packing_at_20_mpa(specimen_20mpa, tmp_path):
    """Hard case 1: grains break at 20 MPa; their fragments grow against jammed neighbours."""
    run = _compress(specimen_20mpa, tmp_path, breakage={"strength_mpa": 2000.0},
                    compression={"displacement_mm": 0.1, "snapshot_interval_mm": 0.1})
    assert run["comp"]["stress_vertical"][0] == pytest.approx(20e6, rel=0.05)
    # the first batch breaks at 20 MPa (the specimen then softens: later ones break lower)
    assert np.sum(run["events"]["stress_vertical"] > 19e6) >= 20
    ke, bound = _finished_ramps(run["checks"])
    assert len(ke) >= 5
    # stated bound: the kinetic energy after every ramp below the plate work of one ramp
    # (measured: at most 0.72 of it)
    assert np.all(ke < bound)
    assert not run["test"].breakage.warnings
    _assert_conserved_and_inside(run)


def test_many_neighbours_breaking_at_the_same_check(specimen_100kpa, tmp_path):
    """Hard case 2: weak grains (200 MPa) at 100 kPa: nearly all break at the first check,
    touching each other; their fragments are created together and grow together."""
    run = _compress(specimen_100kpa, tmp_path, breakage={"strength_mpa": 200.0},
                    compression={"displacement_mm": 0.08, "snapshot_interval_mm": 0.08})
    ev, checks = run["events"], run["checks"]
    first = ev["step"] == ev["step"].min()
    parents = set(ev["parent_id"][first].tolist())
    n0 = run["comp"]["particles"][0]
    assert len(parents) > 0.8 * n0
    # neighbours: the contact that broke a parent was often with another parent of the batch
    neighbour_pairs = sum(1 for p, o in zip(ev["parent_id"][first], ev["other_id"][first])
                          if o in parents)
    assert neighbour_pairs >= 10
    assert checks["broken"][np.argmax(checks["broken"] > 0)] == len(parents)
    assert checks["fragments_moved_inside"].sum() >= 0
    # the first batch's ramp ended and was measured; (stated bound) its kinetic energy stayed
    # below the energy fed in during the ramp, growth included
    ke, bound = _finished_ramps(checks)
    assert len(ke) >= 1 and np.all(ke < bound)
    print("neighbours: ke/bound", ke / bound, "warnings", run["test"].breakage.warnings)
    _assert_conserved_and_inside(run)
    # the run did not stop: the kinetic energy stayed below the energy available
    assert run["comp"]["displacement"][-1] == pytest.approx(0.08e-3, rel=1e-9)


def _placed_config(configuration=45, cylinder_diameter_mm=20.0, displacement_mm=0.5,
                   timestep_safety=0.2, **breakage):
    return config_from_dict({
        "run": {"name": "placed", "seed": 1},
        "specimen": {"cylinder_diameter_mm": cylinder_diameter_mm, "height_mm": 8.0,
                     "particle_diameter_min_mm": 2.0, "particle_diameter_max_mm": 4.0},
        "compression": {"plate_speed_m_s": 0.01, "displacement_mm": displacement_mm,
                        "snapshot_interval_mm": displacement_mm / 2},
        "numerics": {"timestep_safety": timestep_safety},
        "breakage": {"enabled": True, "configuration": configuration, "check_interval": 5,
                     **breakage},
    })


def test_grains_touching_a_plate_and_the_side_wall_break_inside(tmp_path):
    """Hard case 3: a row of six 3 mm grains spans the cylinder from wall to wall (10 um into
    the side wall at each end); the plates crush all of them into 45 fragments each. The end
    grains touch a plate and the side wall at once; their fragments next to the plates are
    smaller (0.15 mm) than the plate overlap at breakage (~0.17 mm), so without being moved
    inside they would start beyond the wall and escape."""
    r, n, preload = 1.5e-3, 6, 10e-6
    diameter_mm = 1e3 * (2 * n * r - 2 * preload)
    cfg = _placed_config(cylinder_diameter_mm=diameter_mm, comminution_limit=0.05)
    wall = cfg.specimen.radius
    x = -wall - preload + r + 2 * r * np.arange(n)
    centres = np.column_stack([x, np.zeros(n), np.full(n, r)])
    test = PlacedGrains(cfg, tmp_path, centres, np.full(n, r))
    test.run()
    # at 0.25 mm (plates 0.125 mm into each grain, below the crushing load) the end grains
    # touch both plates and the side wall
    before = read_contacts(tmp_path / "snapshots" / "contacts.0001.txt")
    for end in (1, n):
        others = set(before.id2[before.id1 == end].tolist())
        assert {WALL_BOTTOM, WALL_TOP, WALL_SIDE} <= others, (end, others)
    ev = read_table(tmp_path / "results.h5", "events")
    checks = read_table(tmp_path / "results.h5", "checks")
    assert {1, n} <= set(ev["parent_id"].tolist())
    assert checks["fragments_moved_inside"].sum() > 0
    comp = read_table(tmp_path / "results.h5", "compression")
    assert np.all(np.abs(comp["mass_total"] / comp["mass_total"][0] - 1) < 1e-12)
    _assert_inside(tmp_path, cfg, 0.0)


def test_adaptive_time_step_keeps_small_fragments_stable(tmp_path):
    """Hard case 4: a 3 mm grain breaks into 45 fragments, the smallest 0.35 mm (a tenth of
    the grain; d_limit = 0.1 d_min), at time-step safety 0.5. With the adaptive step the run
    is stable; with the step of the original grain (4.3 x the small fragments' Rayleigh step)
    it blows up and is stopped with a clear error (measured: lost atoms), files kept."""
    d = 3e-3
    outcomes = {}
    for adaptive in (True, False):
        # the grain breaks at 0.33 mm; the fragments are then squeezed for 0.27 mm
        cfg = _placed_config(adaptive_timestep=adaptive, comminution_limit=0.1,
                             displacement_mm=0.6, timestep_safety=0.5)
        out = tmp_path / f"adaptive_{adaptive}"
        out.mkdir()
        test = PlacedGrains(cfg, out, [[0, 0, d / 2]], [d / 2])
        try:
            test.run()
            outcomes[adaptive] = ("finished", test)
        except (RunFailed, EngineError) as exc:
            outcomes[adaptive] = (str(exc), test)
    status, test = outcomes[True]
    assert status == "finished"
    comp = read_table(test.run_dir / "results.h5", "compression")
    assert comp["events"][-1] == 1
    assert comp["timestep"][-1] < 0.2 * comp["timestep"][0]
    ke, bound = _finished_ramps(read_table(test.run_dir / "results.h5", "checks"))
    assert len(ke) == 1 and ke[0] < bound[0]
    assert not test.breakage.warnings
    status, test = outcomes[False]
    assert status != "finished" or test.breakage.warnings, status
    assert "escaped" in status or "blow-up" in status or test.breakage.warnings, status
    assert (test.run_dir / "results.h5").is_file() and (test.run_dir / "checkpoint.json").is_file()
    assert read_table(test.run_dir / "results.h5", "compression")["index"].size >= 1


@pytest.mark.parametrize("configuration", [4, 45])
def test_largest_and_smallest_expansion_are_stable_at_the_default_ramp(specimen_100kpa, tmp_path,
                                                                       configuration):
    """Hard case 5a: 4 fragments grow by s = 1.40, 45 by s = 1.157; at the default ramp
    (4000 steps) every ramp ends with kinetic energy below the energy fed in during it
    (measured: at most 0.14 of it for 4 fragments, 0.03 for 45)."""
    run = _compress(specimen_100kpa, tmp_path, breakage={"configuration": configuration},
                    compression={"displacement_mm": 0.75, "snapshot_interval_mm": 0.75})
    assert run["test"].cfg.breakage.ramp_steps == 4000
    ke, bound = _finished_ramps(run["checks"])
    assert len(ke) >= 3
    assert np.all(ke < bound)
    assert not run["test"].breakage.warnings
    assert json.loads((tmp_path / "summary.json").read_text())["warnings"] == []
    _assert_conserved_and_inside(run)


def test_a_too_short_ramp_is_warned_about(specimen_100kpa, tmp_path, capfd):
    """Hard case 5b: a 20-step ramp (4 fragments) blows the fragments apart: the kinetic
    energy after the ramp exceeds the energy fed in (measured: 3.2x), and the warning is in
    the log, on stderr and in summary.json. (It also breaks 15x more grains than the default
    ramp: the force overshoot cascades; 50 steps still warned, 100 steps did not.)"""
    run = _compress(specimen_100kpa, tmp_path, breakage={"ramp_steps": 20},
                    compression={"displacement_mm": 0.66, "snapshot_interval_mm": 0.66})
    warnings = run["test"].breakage.warnings
    assert warnings and all("the ramp may be too short" in w for w in warnings)
    ke, bound = _finished_ramps(run["checks"])
    assert np.any(ke > bound)
    assert "pycrush: warning: " in capfd.readouterr().err
    assert "pycrush warning: " in (tmp_path / "log.lammps").read_text()
    assert json.loads((tmp_path / "summary.json").read_text())["warnings"] == warnings


class Sabotaged(OedometerTest):
    """The tiny oedometer with one particle sabotaged at the first progress line: pushed
    beyond the side wall and flying outwards, or given a NaN velocity."""

    def __init__(self, cfg, run_dir, how):
        super().__init__(cfg, run_dir, progress=False)
        self.how, self.done = how, False

    def _progress_line(self):
        if self.done:
            return super()._progress_line()
        self.done = True
        p = self.session.particles()
        k = int(np.argmax(np.hypot(p.position[:, 0], p.position[:, 1])))
        x, ids = p.position[k].copy(), p.id[k:k + 1]
        unit = np.array([x[0], x[1], 0.0]) / np.hypot(x[0], x[1])
        if self.how == "escape":
            x[:2] = unit[:2] * (self.cfg.specimen.radius + 0.2e-3)
            self.session.set_per_atom(ids, position=x[None], velocity=(0.5 * unit)[None])
        else:
            self.session.set_per_atom(ids, velocity=np.full((1, 3), np.nan))


@pytest.mark.parametrize("how, message", [("escape", "escaped the container"),
                                          ("nan", "NaN")])
def test_escape_or_nan_stops_the_run_and_keeps_the_files(specimen_100kpa, tmp_path, how, message):
    """Hard case 7: the run stops with a message naming the particle and the cause; every
    file written so far stays readable."""
    data, folder = specimen_100kpa
    data = json.loads(json.dumps(data))
    data["compression"].update(displacement_mm=0.6, snapshot_interval_mm=0.1, chunk_steps=500)
    test = Sabotaged(config_from_dict(data), tmp_path, how)
    with pytest.raises((RunFailed, EngineError), match=message) as exc:
        test.run(start_from=folder)
    assert "\n" not in str(exc.value)
    comp = read_table(tmp_path / "results.h5", "compression")
    assert comp["index"].size >= 1
    state = json.loads((tmp_path / "checkpoint.json").read_text())
    assert (tmp_path / state["restart"]).is_file()
    for name in ("config.toml", "summary.json", "log.lammps", "lammps_input.lmp"):
        assert (tmp_path / name).stat().st_size > 0
    assert read_atom_dump(tmp_path / "snapshots" / "atoms.0000.lammpstrj").id.size > 50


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
    import re
    from pycrush.cli import main
    data = tomllib.loads((DATA / "tiny.toml").read_text())
    for section, values in changes.items():
        data.setdefault(section, {}).update(values)
    cfg = tmp_path / "unsafe.toml"
    cfg.write_text("\n".join(f"[{sec}]\n" + "\n".join(f"{k} = {json.dumps(v)}" for k, v in vals.items())
                             for sec, vals in data.items()) + "\n")
    out = tmp_path / "run"
    assert main(["run", str(cfg), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and re.search(message, err), err
    assert not out.exists()
