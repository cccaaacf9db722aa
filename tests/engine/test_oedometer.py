"""The oedometer stages on a tiny specimen: geometry, stresses, files."""
import numpy as np
import pytest

from pycrush.io.contacts import read_contacts
from pycrush.io.store import read_attrs, read_table
from pycrush.mechanics import sphere_volume

pytestmark = pytest.mark.lammps


def _dump_radii_and_count(path):
    with open(path) as fh:
        lines = fh.read().splitlines()
    n = int(lines[lines.index("ITEM: NUMBER OF ATOMS") + 1])
    header = next(l for l in lines if l.startswith("ITEM: ATOMS")).split()[2:]
    start = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS")) + 1
    data = np.array([l.split() for l in lines[start:start + n]], float)
    return n, data[:, header.index("radius")], data[:, header.index("mass")]


def test_preparation_reaches_target_void_ratio(tiny_run):
    prep = tiny_run["summary"]["stages"]["prepare"]
    assert abs(prep["void_ratio_after_expansion"] - 0.70) < 0.005
    assert prep["particles"] > 50


def test_consolidation_reaches_target_stress(tiny_run):
    cons = tiny_run["summary"]["stages"]["consolidate"]
    for key in ("stress_top", "stress_bottom"):
        assert cons[key] == pytest.approx(1e5, rel=0.10)
    # the plates moved apart from the locked-in expansion stress: looser than after growth
    assert cons["void_ratio"] > tiny_run["summary"]["stages"]["prepare"]["void_ratio_after_expansion"]


def test_compression_curve_follows_geometry(tiny_run):
    cfg, run_dir = tiny_run["cfg"], tiny_run["run_dir"]
    comp = read_table(run_dir / "results.h5", "compression")
    n = len(comp["index"])
    assert n == 5  # start + every 0.3 mm up to 1.2 mm
    assert np.allclose(comp["displacement"], 0.3e-3 * np.arange(n), atol=1e-12)
    # stress rises, void ratio falls
    assert np.all(np.diff(comp["stress_vertical"]) > 0)
    assert np.all(np.diff(comp["void_ratio"]) < 0)
    # e from solid volume (from the dumped radii) and current height, to 1e-6
    h0 = comp["height"][0]
    area = np.pi * cfg.specimen.radius ** 2
    for i in range(n):
        count, radii, _ = _dump_radii_and_count(run_dir / "snapshots" / f"atoms.{i:04d}.lammpstrj")
        vs = sphere_volume(radii).sum()
        e_geom = area * (h0 - comp["displacement"][i]) / vs - 1
        assert comp["void_ratio"][i] == pytest.approx(e_geom, abs=1e-6)
        assert count == comp["particles"][0]       # no atom lost
    # top and bottom plates agree within 10 % once loading is established
    st, sb = comp["stress_top"][1:], comp["stress_bottom"][1:]
    assert np.all(np.abs(st - sb) / (0.5 * (st + sb)) < 0.10)


def test_run_folder_has_everything_to_reproduce(tiny_run):
    run_dir = tiny_run["run_dir"]
    for name in ("config.toml", "lammps_input.lmp", "log.lammps", "results.h5", "summary.json"):
        assert (run_dir / name).is_file(), name
    text = (run_dir / "lammps_input.lmp").read_text()
    assert "pair_style      granular" in text and "fix             pc_wall_side" in text
    attrs = read_attrs(run_dir / "results.h5", "run")
    assert attrs["lammps_version"] > 20250000 and attrs["seed"] == 5
    contacts = read_contacts(run_dir / "snapshots" / "contacts.0004.txt")
    walls = set(np.unique(contacts.id2[contacts.id2 < 0]))
    assert walls == {-1, -2, -3}
    assert np.all(contacts.normal_force > 0)
    assert np.allclose(np.linalg.norm(contacts.normal, axis=1), 1.0)
    # the top plate force from the contact file equals the plate force of the table
    comp = read_table(run_dir / "results.h5", "compression")
    area = np.pi * tiny_run["cfg"].specimen.radius ** 2
    f_top = contacts.normal_force[contacts.id2 == -2].sum()
    assert f_top / area == pytest.approx(comp["stress_top"][4], rel=1e-6)


def test_kinetic_energy_blow_up_stops_the_run_and_keeps_files(tmp_path, tiny_config_path, capsys):
    # a limit no real run can meet (1e-9 x plate work) must trip the energy check
    from pycrush.cli import main
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(tiny_config_path.read_text() + "\n[numerics]\nkinetic_energy_limit = 1e-9\n")
    out = tmp_path / "run"
    assert main(["run", str(cfg), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert "kinetic energy" in err and "blow-up" in err and "files written so far are kept" in err
    assert (out / "results.h5").is_file() and (out / "snapshots" / "atoms.0000.lammpstrj").is_file()


def test_real_runs_stay_far_below_the_energy_limit(tiny_run):
    test = tiny_run["test"]
    ke = read_table(tiny_run["run_dir"] / "results.h5", "compression")["kinetic_energy"]
    assert test.plate_work > 0 and ke.max() < 1e-3 * test.plate_work


def test_speed_knobs_compress_the_same_specimen(tiny_config_path, tmp_path):
    """Mass scaling x4 with 2 OpenMP threads, and gran/hertz/history, compress the specimen the
    faithful settings prepared.

    Mass scaling: a time step twice as long and the same curve within 5 % (measured 1-6 %).
    gran/hertz/history: the same Hertz-Mindlin contact (normal and tangential forces agree with
    pair granular to 1 % on two spheres), but its damping grows with the overlap differently
    from Tsuji's; on this 100-grain specimen the curve agrees at 5 % strain (6 %) and is 30 %
    softer at 10 % strain, where rearrangements are dynamic. benchmarks/speed_vs_error.py
    measures what that costs on the small sample. (Each law also prepares its own specimen
    differently: the locked-in stress after radius expansion depends on the damping.)"""
    import tomllib
    from pycrush.config import config_from_dict
    from pycrush.protocol.oedometer import OedometerTest
    data = tomllib.loads(tiny_config_path.read_text())
    data["compression"]["displacement_mm"] = 0.6
    specimen = tmp_path / "specimen"
    specimen.mkdir()
    OedometerTest(config_from_dict(data), specimen, progress=False).run(stop_after="consolidate")
    curves = {}
    for name, numerics in (("ref", {}), ("mass", dict(omp_threads=2, density_scaling=4.0)),
                           ("law", dict(contact_law="hertz/history"))):
        out = tmp_path / name
        out.mkdir()
        OedometerTest(config_from_dict(dict(data, numerics=numerics)), out,
                      progress=False).run(start_from=specimen)
        curves[name] = read_table(out / "results.h5", "compression")
    assert "2 OpenMP thread(s) per MPI task" in (tmp_path / "mass" / "log.lammps").read_text()
    assert "pair_style      gran/hertz/history" in (tmp_path / "law" / "lammps_input.lmp").read_text()
    ref, mass, law = curves["ref"], curves["mass"], curves["law"]
    assert mass["timestep"][-1] / ref["timestep"][-1] == pytest.approx(2.0, rel=0.02)
    for run in (mass, law):
        np.testing.assert_allclose(run["displacement"], ref["displacement"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(run["void_ratio"], ref["void_ratio"], atol=1e-9)
    # masses are scaled x4; the void ratio is not (solid volume = mass / scaled density)
    assert mass["mass_total"][0] / ref["mass_total"][0] == pytest.approx(4.0, rel=1e-12)
    np.testing.assert_allclose(mass["stress_vertical"][1:], ref["stress_vertical"][1:], rtol=0.05)
    assert law["stress_vertical"][1] == pytest.approx(ref["stress_vertical"][1], rel=0.10)
