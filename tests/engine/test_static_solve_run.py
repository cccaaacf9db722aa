"""The held expansion as a static solve (the default) on LAMMPS, in the hexagonal-layer
scene of test_breakage_run: seven equal grains confined by the side wall break together; the
plates stop while the fragments grow in one ramp inside LAMMPS, at the original grains' step
with scaled masses, until fix halt finds them static; then the plates go on.

What is asserted holds for any trajectory: the clock and the plates, masses (bit for bit)
and their total, the radii at the end; and that every hold ended on the halt rule, with the
cap 14x above the longest hold seen here (3,529 steps, 2026-12-17)."""
import numpy as np
import pytest

from pycrush.io.dumps import read_atom_dump
from pycrush.io.store import read_attrs, read_table
from scenes import HEX_R, MassTrace, hex_config, hex_layer, placed_driver

RAMP, CAP = 2000, 50_000


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    cfg = hex_config(expansion="static_solve", hold_ramp_steps=RAMP, hold_max_steps=CAP)
    run_dir = tmp_path_factory.mktemp("hex_static")
    masses = MassTrace()
    driver = placed_driver(cfg, run_dir, *hex_layer(HEX_R), engine="lammps", hooks=[masses])
    driver.run()
    h5 = run_dir / "results.h5"
    return dict(cfg=cfg, driver=driver, run_dir=run_dir, masses=masses,
                comp=read_table(h5, "compression"), events=read_table(h5, "events"),
                checks=read_table(h5, "checks"), attrs=read_attrs(h5, "run"))


def test_every_hold_ends_static_on_the_halt_rule(solved):
    ch = solved["checks"]
    holds = ch["hold_steps"] > 0
    assert holds.sum() >= 2
    assert np.all(ch["hold_end"][holds] == 1)                       # never the cap
    assert np.all(ch["hold_steps"][holds] >= RAMP)                  # the ramp ran in full
    assert np.all(ch["unbalanced_ratio"][holds] < solved["cfg"].breakage.hold_tolerance)
    # the hold that began with the seven grains is booked on their check
    first = np.flatnonzero(holds)[0]
    assert ch["broken"][first] == 7


def test_every_event_is_counted_those_found_during_holds_too(solved):
    ev, comp = solved["events"], solved["comp"]
    assert solved["driver"].counters["events"] == len(ev["step"]) == comp["events"][-1]


def test_the_plates_stand_still_during_the_holds(solved):
    comp, ch, cfg = solved["comp"], solved["checks"], solved["cfg"]
    holds = ch["hold_time"][ch["hold_steps"] > 0]
    elapsed = comp["time"][-1] - comp["time"][0]
    loading = (comp["displacement"][-1] - comp["displacement"][0]) / (2 * cfg.compression.plate_speed)
    assert elapsed == pytest.approx(loading + holds.sum(), rel=1e-6)


def test_scaled_masses_come_back_exactly_and_mass_is_conserved(solved):
    assert solved["driver"].hook("breakage").hold.scaled_total > 0   # fragments were scaled
    m = solved["masses"]
    assert m.compared > 0 and m.changed == []
    comp, m0 = solved["comp"], solved["attrs"]["mass_initial"]
    assert np.all(np.abs(comp["mass_total"] - m0) / m0 < 1e-12)
    last = read_atom_dump(sorted((solved["run_dir"] / "snapshots").glob("atoms.*"))[-1])
    assert not np.any(last.growing)
    rho = solved["cfg"].simulation_density
    # every particle has the radius of its true mass (the dump keeps 10 digits)
    assert np.allclose(last.radius, (3 * last.mass / (4 * np.pi * rho)) ** (1 / 3), rtol=1e-8)


def test_no_fragment_breaks_during_its_own_hold(solved):
    ev, ch = solved["events"], solved["checks"]
    start = ch["hold_steps"] > 0
    spans = list(zip(ch["check_time"][start], ch["check_time"][start] + ch["hold_time"][start]))
    # fragments born in a hold (at its start or at a check during it) and when it ended
    end_of = {}
    for t, f0, m in zip(ev["time"], ev["first_fragment_id"], ev["fragments"]):
        span = next(s for s in spans if s[0] - 1e-12 <= t <= s[1] + 1e-12)
        end_of.update({f: span[1] for f in range(int(f0), int(f0 + m))})
    rebreaks = [(t, end_of[int(p)]) for p, t in zip(ev["parent_id"], ev["time"]) if int(p) in end_of]
    assert rebreaks
    assert all(t >= end * (1 - 1e-12) for t, end in rebreaks)
    assert not solved["driver"].warnings


def test_the_run_folder_stays_small(solved):
    """Chunk runs stay out of log.lammps (a line per snapshot goes in instead), and identical
    runs in a row are recorded once with their count in lammps_input.lmp."""
    import json
    d = solved["run_dir"]
    calls = json.loads((d / "summary.json").read_text())["stages"]["compress"]["run_calls_since_start"]
    log = (d / "log.lammps").read_text()
    assert calls > 500
    assert log.count("Loop time of") < 20 < calls
    assert log.count("pycrush: snapshot") == len(solved["comp"]["step"]) - 1
    record = (d / "lammps_input.lmp").read_text()
    assert "times in a row" in record
    assert record.count("\nrun ") < calls / 5
