"""The held ("quasi-static") expansion on LAMMPS, in the hexagonal-layer scene of
test_breakage_run: seven equal grains confined by the side wall break together at the first
check that sees their limit; the plates then stop while the 28 fragments grow in increments
with relaxation, and go on afterwards.

Every assertion holds for any trajectory: what the hold does to the clock and the plates,
the bookkeeping and mass conservation are certain by construction."""
import numpy as np
import pytest

from pycrush.io.dumps import read_atom_dump
from pycrush.io.store import read_attrs, read_table
from scenes import HEX_R, hex_config, hex_layer, placed_driver


@pytest.fixture(scope="module")
def held(tmp_path_factory):
    cfg = hex_config(expansion="quasi_static")
    run_dir = tmp_path_factory.mktemp("hex_held")
    driver = placed_driver(cfg, run_dir, *hex_layer(HEX_R), engine="lammps")
    driver.run()
    h5 = run_dir / "results.h5"
    return dict(cfg=cfg, driver=driver, run_dir=run_dir, comp=read_table(h5, "compression"),
                events=read_table(h5, "events"), checks=read_table(h5, "checks"),
                attrs=read_attrs(h5, "run"))


def test_the_plates_stand_still_while_fragments_grow(held):
    """Simulated time = loading time + the holds: the plates covered the displacement in
    the time the loading ran, not in the holds."""
    comp, ch, cfg = held["comp"], held["checks"], held["cfg"]
    holds = ch["hold_time"][ch["broken"] > 0]
    assert len(holds) >= 1 and np.all(holds > 0)
    elapsed = comp["time"][-1] - comp["time"][0]
    loading = (comp["displacement"][-1] - comp["displacement"][0]) / (2 * cfg.compression.plate_speed)
    assert elapsed == pytest.approx(loading + holds.sum(), rel=1e-6)


def test_no_fragment_breaks_during_its_hold(held):
    ev, ch = held["events"], held["checks"]
    hold_at = dict(zip(ch["check_time"][ch["broken"] > 0].tolist(), ch["hold_time"][ch["broken"] > 0].tolist()))
    birth = {int(f): (t, hold_at[t]) for t, f0, m in zip(ev["time"], ev["first_fragment_id"], ev["fragments"])
             for f in range(f0, f0 + m)}
    rebreaks = [(t, birth[int(p)]) for p, t in zip(ev["parent_id"], ev["time"]) if int(p) in birth]
    assert rebreaks, "the confined fragments break again under the plates"
    for t, (t_birth, hold) in rebreaks:
        assert t >= t_birth + hold * (1 - 1e-9)


def test_fragments_leave_the_hold_full_grown_and_mass_is_conserved(held):
    comp = held["comp"]
    m0 = held["attrs"]["mass_initial"]
    assert np.all(np.abs(comp["mass_total"] - m0) / m0 < 1e-12)
    last = read_atom_dump(sorted((held["run_dir"] / "snapshots").glob("atoms.*"))[-1])
    assert not np.any(last.growing)                 # nothing is left growing between holds
    rho = held["cfg"].simulation_density
    mass_radius = (3 * last.physical_mass / (4 * np.pi * rho)) ** (1 / 3)
    # every particle has the radius of its mass (the dump keeps 10 digits)
    assert np.allclose(last.radius, mass_radius, rtol=1e-8)
    ev = held["events"]
    originals = ev["generation"] == 0
    assert sorted(ev["parent_id"][originals].tolist()) == list(range(1, 8))
    assert np.all(ev["step"][originals] == ev["step"].min())        # one check breaks all seven
    assert not held["driver"].warnings
