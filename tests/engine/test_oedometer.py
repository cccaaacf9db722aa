"""The oedometer stages on the tiny random specimen. A random packing evolves differently on
another CPU, so every assertion here holds for any trajectory: geometry (exact), what a
stage guarantees by its own stopping rule (the servo's tolerance), bookkeeping, files."""
import json

import numpy as np
import pytest

from pycrush.io.contacts import read_contacts
from pycrush.io.dumps import read_atom_dump
from pycrush.io.store import read_attrs, read_table
from pycrush.mechanics import sphere_volume


def test_preparation_reaches_the_target_void_ratio_exactly(tiny_run):
    prep = tiny_run["summary"]["stages"]["prepare"]
    # the diameters are drawn to fill the solid volume of e = 0.70 exactly (round-off)
    assert prep["void_ratio_after_expansion"] == pytest.approx(0.70, abs=1e-12)
    assert prep["particles"] > 50


def test_isotropic_consolidation_ends_within_its_tolerance_and_freezes_the_radius(tiny_run):
    cfg = tiny_run["cfg"].consolidation
    cons = tiny_run["summary"]["stages"]["consolidate"]
    assert cons["mode"] == "isotropic"
    # the servo stops only when all three walls hold the target within the tolerance
    for key in ("stress_top", "stress_bottom", "stress_side"):
        assert abs(cons[key] / cfg.stress - 1) <= cfg.tolerance
    assert cons["k0"] == pytest.approx(1.0, abs=2.5 * cfg.tolerance)
    assert cons["kinetic_energy"] <= cfg.kinetic_tolerance * cfg.stress * np.pi * cons["radius"] ** 2 * cons["height"]
    # the side wall moved while consolidating, and not at all while loading
    comp = read_table(tiny_run["run_dir"] / "results.h5", "compression")
    assert cons["radius"] != pytest.approx(tiny_run["cfg"].specimen.radius, rel=1e-6)
    np.testing.assert_array_equal(comp["radius"], cons["radius"])
    # the plates moved apart from the locked-in expansion stress: looser than after growth
    assert cons["void_ratio"] > tiny_run["summary"]["stages"]["prepare"]["void_ratio_after_expansion"]
    assert cons["k0"] == pytest.approx(cons["stress_side"] / (0.5 * (cons["stress_top"] + cons["stress_bottom"])))


def test_k0_consolidation_leaves_the_side_wall_where_it_was(tiny_config_path, tmp_path):
    import tomllib
    from pycrush.config import config_from_dict
    from pycrush.run import make_driver
    data = tomllib.loads(tiny_config_path.read_text())
    data["consolidation"]["mode"] = "k0"
    d = make_driver(config_from_dict(data), tmp_path, progress=False)
    d.run(stop_after="consolidate")
    cons = d.protocol.stage_reports["consolidate"]
    assert cons["mode"] == "k0" and cons["radius"] == d.cfg.specimen.radius
    for key in ("stress_top", "stress_bottom"):
        assert abs(cons[key] / d.cfg.consolidation.stress - 1) <= d.cfg.consolidation.tolerance


def test_compression_lands_on_its_snapshots_and_e_follows_the_geometry(tiny_run):
    run_dir = tiny_run["run_dir"]
    comp = read_table(run_dir / "results.h5", "compression")
    n = len(comp["index"])
    assert n == 5  # start + every 0.3 mm up to 1.2 mm
    np.testing.assert_allclose(comp["displacement"], 0.3e-3 * np.arange(n), rtol=0, atol=1e-15)
    assert np.all(np.diff(comp["void_ratio"]) < 0)           # the same solid, less volume
    h0 = comp["height"][0]
    area = np.pi * comp["radius"][0] ** 2            # the consolidated (frozen) radius
    for i in range(n):
        p = read_atom_dump(run_dir / "snapshots" / f"atoms.{i:04d}.lammpstrj")
        e_geom = area * (h0 - comp["displacement"][i]) / sphere_volume(p.radius).sum() - 1
        assert comp["void_ratio"][i] == pytest.approx(e_geom, abs=1e-6)
        assert len(p) == comp["particles"][0]              # no atom lost
    assert comp["strain"][-1] == pytest.approx(1.2e-3 / h0, rel=1e-12)


def test_run_folder_has_everything_to_reproduce(tiny_run):
    run_dir = tiny_run["run_dir"]
    for name in ("config.toml", "lammps_input.lmp", "log.lammps", "results.h5", "summary.json"):
        assert (run_dir / name).is_file(), name
    text = (run_dir / "lammps_input.lmp").read_text()
    assert "pair_style      granular" in text and "fix             wall_side" in text
    attrs = read_attrs(run_dir / "results.h5", "run")
    assert attrs["lammps_version"] > 20250000 and attrs["seed"] == 5 and attrs["protocol"] == "oedometer"
    assert json.loads((run_dir / "summary.json").read_text())["complete"] is True
    contacts = read_contacts(run_dir / "snapshots" / "contacts.0004.txt")
    assert set(np.unique(contacts.id2[contacts.id2 < 0])) == {-1, -2, -3}
    assert np.all(contacts.normal_force > 0)
    assert np.allclose(np.linalg.norm(contacts.normal, axis=1), 1.0)
    # the top plate force from the contact file equals the plate stress of the table
    comp = read_table(run_dir / "results.h5", "compression")
    area = np.pi * comp["radius"][4] ** 2
    f_top = contacts.normal_force[contacts.id2 == -2].sum()
    assert f_top / area == pytest.approx(comp["stress_top"][4], rel=1e-6)
    # the side stress of the table is the side wall's contact forces over its area
    f_side = contacts.normal_force[contacts.id2 == -3].sum()
    side_area = 2 * np.pi * comp["radius"][4] * comp["height"][4]
    assert f_side / side_area == pytest.approx(comp["stress_side"][4], rel=1e-6)


def test_kinetic_energy_blow_up_stops_the_run_and_keeps_files(tmp_path, tiny_config_path, capsys):
    # a limit no real run can meet (1e-9 x the energy fed in) must trip the energy check
    from pycrush.cli import main
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(tiny_config_path.read_text() + "\n[numerics]\nkinetic_energy_limit = 1e-9\n")
    out = tmp_path / "run"
    assert main(["run", str(cfg), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert "kinetic energy" in err and "blow-up" in err and "files written so far are kept" in err
    assert (out / "results.h5").is_file() and (out / "snapshots" / "atoms.0000.lammpstrj").is_file()


def test_real_runs_stay_far_below_the_energy_limit(tiny_run):
    d = tiny_run["driver"]
    ke = read_table(tiny_run["run_dir"] / "results.h5", "compression")["kinetic_energy"]
    assert d.energy.wall_work > 0 and ke.max() < 1e-2 * d.energy.available


def test_speed_knobs_compress_the_same_specimen(tiny_config_path, tmp_path):
    """Mass scaling x4 with 2 OpenMP threads, and gran/hertz/history, compress the specimen
    the faithful settings prepared: the step doubles with masses x4 (sqrt 4), the void ratios
    are the same geometry (solid volume = mass / scaled density), the styles are the ones
    asked for. (Their effect on the curve is measured in docs/speed-and-accuracy.md.)"""
    import tomllib
    from pycrush.config import config_from_dict
    from pycrush.run import make_driver
    data = tomllib.loads(tiny_config_path.read_text())
    data["compression"]["displacement_mm"] = 0.6
    specimen = tmp_path / "specimen"
    specimen.mkdir()
    make_driver(config_from_dict(data), specimen, progress=False).run(stop_after="consolidate")
    curves = {}
    for name, numerics in (("ref", {}), ("mass", dict(omp_threads=2, density_scaling=4.0)),
                           ("law", dict(contact_law="hertz/history"))):
        out = tmp_path / name
        out.mkdir()
        make_driver(config_from_dict(dict(data, numerics=numerics)), out, progress=False).run(
            start_from=specimen)
        curves[name] = read_table(out / "results.h5", "compression")
    assert "2 OpenMP thread(s) per MPI task" in (tmp_path / "mass" / "log.lammps").read_text()
    assert "pair_style      gran/hertz/history" in (tmp_path / "law" / "lammps_input.lmp").read_text()
    ref, mass, law = curves["ref"], curves["mass"], curves["law"]
    # (each step is lowered by less than one part in the steps to the next snapshot to land)
    assert mass["timestep"][-1] / ref["timestep"][-1] == pytest.approx(2.0, rel=1e-3)
    for run in (mass, law):
        np.testing.assert_allclose(run["displacement"], ref["displacement"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(run["void_ratio"], ref["void_ratio"], atol=1e-9)
    assert mass["mass_total"][0] / ref["mass_total"][0] == pytest.approx(4.0, rel=1e-12)
