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
from pycrush.run.hooks import Hook
from scenes import HEX_R, MassTrace, config, hex_config, hex_layer, placed_driver

RAMP, CAP = 2000, 50_000


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    cfg = hex_config(expansion="static_solve", hold_ramp_steps=RAMP, hold_max_steps=CAP)
    # true masses while loading, so that every inertial mass outside a hold is the physical
    # one and a hold must give each back bit for bit (loading mass scaling, on by default,
    # moves inertial masses at every check: tests/engine/test_loading_stability_run.py)
    cfg = cfg.__class__(**{**cfg.__dict__, "numerics": cfg.numerics.__class__(
        **{**cfg.numerics.__dict__, "mass_scaling_fraction": 0.0})})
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
    # its fragments, grown back to their parents' mass, overlap their siblings: the masses
    # followed their contacts' stiffness (test_holds_stay_stable_at_more_than_twice_the_step)
    assert ch["stiffened"][first] > 0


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
    assert np.allclose(last.radius, (3 * last.physical_mass / (4 * np.pi * rho)) ** (1 / 3), rtol=1e-8)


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


class HaltProbe(Hook):
    """Once the plates have squeezed the grain by ``at`` [m]: plates held, the halt rule set
    on that grain alone, one run of at most ``cap`` steps; what the rule saw."""
    name = "halt_probe"

    def __init__(self, at: float, cap: int):
        self.at, self.cap, self.result = at, cap, None

    def after_chunk(self, ctx, steps):
        if self.result is not None or ctx.loading_state()["displacement"] < self.at:
            return
        e = ctx.engine
        held = {w: e.wall_velocity(w) for w in ctx.container.walls}
        for w in held:
            e.set_wall_velocity(w, 0.0)
        e.set_halt(np.array([1]), 0.01, 0.01, 10)
        ran = e.run(self.cap)
        ratio, speed = e.halt_measure()
        e.clear_halt()
        for w, v in held.items():
            e.set_wall_velocity(w, v)
        self.result = dict(ran=ran, ratio=ratio, speed=speed)


def test_a_grain_held_only_by_the_plates_ends_its_hold_on_the_rule(tmp_path):
    """A grain touching nothing but walls has no particle contact: the halt rule's force
    scale must count the walls' contacts. It counted pair contacts only (scale 1e-300), so
    such a hold ended only once the net force underflowed to exactly 0 (here after 7,155
    steps; on the small study specimen 1-2 % of the holds ran to the 50,000-step cap, a
    third of all held steps). The grain, squeezed quasi-statically by the plates (7 N) and
    held by their friction against the side wall, is static when the plates stop (ratio
    3e-13 at the first evaluation, step 5-10): the rule must end the run within 500."""
    r = 1.5e-3
    cfg = config(specimen={"particle_diameter_min_mm": 3.0, "particle_diameter_max_mm": 3.0},
                 material={"wall_friction": 0.5},
                 compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.04,
                              "snapshot_interval_mm": 0.04})
    probe = HaltProbe(at=2e-5, cap=20_000)
    # (2 um into the side wall, held there by the plates' friction: between smooth plates
    # alone the grain centres itself until the net force is exactly 0, which any scale accepts)
    x = cfg.specimen.radius - r + 2e-6
    placed_driver(cfg, tmp_path, [[x, 0.0, r]], [r], engine="lammps", hooks=[probe]).run()
    res = probe.result
    assert res is not None
    assert np.isfinite(res["ratio"]) and res["ratio"] < 0.01, res
    assert res["ran"] < 500, res


def _hex_holds_static(tmp_path, numerics=None, breakage=None):
    """The hexagonal-layer scene's static-solve run with ``numerics`` / ``breakage`` keys
    changed; asserts that every hold ended static on the halt rule with masses raised to
    their contacts' stiffness, and returns (cfg, checks table, hold rows)."""
    import dataclasses
    cfg = hex_config(expansion="static_solve", hold_ramp_steps=RAMP, hold_max_steps=CAP)
    cfg = dataclasses.replace(cfg, numerics=dataclasses.replace(cfg.numerics, **(numerics or {})),
                              breakage=dataclasses.replace(cfg.breakage, **(breakage or {})))
    placed_driver(cfg, tmp_path, *hex_layer(HEX_R), engine="lammps").run()
    ch = read_table(tmp_path / "results.h5", "checks")
    holds = ch["hold_steps"] > 0
    assert holds.sum() >= 2
    assert np.all(ch["hold_end"][holds] == 1)
    assert np.all(ch["stiffened"][holds] > 0)
    assert np.all(ch["unbalanced_ratio"][holds] < cfg.breakage.hold_tolerance)
    return cfg, ch, holds


def test_holds_stay_stable_at_more_than_twice_the_step(tmp_path):
    """A hard case: the hexagonal-layer scene at timestep_safety 0.45 (2.25x the default).
    The hold's masses of size alone (the Rayleigh rule) do not bound a fragment's stiffness,
    which grows with its overlap with its siblings: at the default step such fragments
    settled into a limit cycle at the integrator's stability limit (the net force flipping
    sign every step, the velocity near zero: holds ran to the cap, 1 % of them on the small
    study specimen, a quarter of all held steps), and at this step, with masses of size
    alone, a fragment left the box at step 169,630 (2026-12-17). With the masses following
    each contact's stiffness (StaticHold._stabilize) every hold ends on the halt rule."""
    _hex_holds_static(tmp_path, numerics={"timestep_safety": 0.45})


def test_a_hold_at_twice_the_step_ends_on_the_rule_at_the_step_it_was_given(tmp_path):
    """[breakage].hold_timestep_factor = 2: the hold's step is twice the original grains'
    safe Rayleigh step (exactly: hold time / hold steps), and with the masses following the
    contacts' stiffness every hold still ends on the halt rule, static, with the ramp run in
    full. (Stable is not the same physics: at 2x the small study specimen breaks a third
    less, docs/convergence-static_solve.md.)"""
    from pycrush.run.driver import stable_timestep
    cfg, ch, holds = _hex_holds_static(tmp_path, breakage={"hold_timestep_factor": 2.0})
    assert np.all(ch["hold_steps"][holds] >= RAMP)
    dt_hold = ch["hold_time"][holds] / ch["hold_steps"][holds]
    assert dt_hold == pytest.approx(2.0 * stable_timestep(cfg, HEX_R), rel=1e-6)


def test_multi_neighbour_lists_give_the_run_of_bin(solved, tmp_path):
    """[numerics].neighbor_style = "multi" bins particles by size; the pairs it finds are
    bin's, only their order differs, so sums differ in the last bits. Up to the first breakage
    (seven grains at one check, certain in this scene) the same scene run with it gives bin's
    stresses to 1e-9 at every record point, and the same seven grains break at the same
    check. (After that the fragments' rattling is chaotic: last-bit differences grow, and
    later events are not compared.)"""
    import dataclasses
    cfg = solved["cfg"]
    # the placed grains are 3 mm: the size classes must reach them ([specimen] diameter max
    # also sets the box margin, which changes no force); stop soon after the first breakage
    cfg = dataclasses.replace(
        cfg, numerics=dataclasses.replace(cfg.numerics, neighbor_style="multi"),
        specimen=dataclasses.replace(cfg.specimen, particle_diameter_max_mm=3.0),
        compression=dataclasses.replace(cfg.compression, displacement_mm=0.4))
    driver = placed_driver(cfg, tmp_path, *hex_layer(HEX_R), engine="lammps")
    driver.run()
    record = (tmp_path / "lammps_input.lmp").read_text()
    assert "multi\nneigh_modify    delay 0 every 1 check yes collection/interval 3 " in record
    h5 = tmp_path / "results.h5"
    ev, rec = read_table(h5, "events"), read_table(h5, "record")
    ref_ev, ref_rec = solved["events"], read_table(solved["run_dir"] / "results.h5", "record")
    first = ref_ev["step"][0]
    assert np.sum(ref_ev["step"] == first) == 7
    np.testing.assert_array_equal(ev["step"][:7], ref_ev["step"][:7])
    np.testing.assert_array_equal(np.sort(ev["parent_id"][:7]), np.sort(ref_ev["parent_id"][:7]))
    before = ref_rec["step"] < first
    n = int(before.sum())
    assert n >= 5
    np.testing.assert_array_equal(rec["step"][:n], ref_rec["step"][:n])
    np.testing.assert_allclose(rec["stress_vertical"][:n], ref_rec["stress_vertical"][:n], rtol=1e-9)
    np.testing.assert_allclose(rec["stress_side"][:n], ref_rec["stress_side"][:n], rtol=1e-9)


def test_a_particle_above_the_multi_size_classes_is_a_one_line_error(tmp_path):
    """multi's last size class ends at 1.1 x the largest grain ([specimen] diameter max): a
    grain placed larger than that stops the run with LAMMPS' reason on one line, not with a
    wrong neighbour list."""
    from pycrush.engine import EngineError
    cfg = config(numerics={"neighbor_style": "multi"},
                 specimen={"particle_diameter_min_mm": 1.0, "particle_diameter_max_mm": 2.0})
    centres, radii = hex_layer(1.5e-3)              # 3 mm grains: above 1.1 x 2 mm
    with pytest.raises(EngineError) as err:
        placed_driver(cfg, tmp_path, centres, radii, engine="lammps").run()
    msg = str(err.value)
    assert "exceeds interval cutoffs" in msg and "particle_diameter_max_mm" in msg and "\n" not in msg


@pytest.mark.skipif(__import__("shutil").which("g++") is None,
                    reason="the plugin computes need a C++ compiler (g++)")
def test_lammps_own_contact_computes_give_the_same_run_bit_for_bit(solved, tmp_path):
    """[numerics].contact_reads = "builtin" (LAMMPS' pair/local, property/local and
    contact/atom, each building its own neighbour list) against the default plugin computes
    that read a copy of the pair style's list: the same pairs in the same order, so the whole
    run, holds, halt rule and breakage included, is the same to the bit: every record point,
    event and check (tests/engine/test_contact_reads.py compares the tables themselves)."""
    import dataclasses
    cfg = solved["cfg"]
    assert cfg.numerics.contact_reads == "pair_list"
    cfg = dataclasses.replace(cfg, numerics=dataclasses.replace(cfg.numerics,
                                                                contact_reads="builtin"))
    driver = placed_driver(cfg, tmp_path, *hex_layer(HEX_R), engine="lammps")
    driver.run()
    h5, ref = tmp_path / "results.h5", solved["run_dir"] / "results.h5"
    for table in ("record", "events", "checks", "compression"):
        got, want = read_table(h5, table), read_table(ref, table)
        assert set(got) == set(want)
        for key in set(want) - {"wall_time"}:        # the clock on the wall differs
            np.testing.assert_array_equal(got[key], want[key], err_msg=f"{table}/{key}")
    assert len(solved["events"]["step"]) > 7            # breakage went on after the first batch
    assert "pair/local force dx dy dz" in (tmp_path / "lammps_input.lmp").read_text()
    assert "contacts/local/pairlist" in (solved["run_dir"] / "lammps_input.lmp").read_text()


def test_auto_neighbour_style_switches_to_multi_at_the_first_reload_above_its_count(solved, tmp_path):
    """[numerics].neighbor_style = "auto": bin while the specimen holds at most
    neighbor_multi_above particles, multi from the first reload (a snapshot's checkpoint)
    after it holds more. Here the threshold is 10: the seven grains start on bin, break into
    28 fragments, and the next reload renders multi; the first breakage, before any reload,
    is bin's own, and the run ends with every particle accounted for."""
    import dataclasses
    import re
    cfg = solved["cfg"]
    cfg = dataclasses.replace(
        cfg, numerics=dataclasses.replace(cfg.numerics, neighbor_style="auto",
                                          neighbor_multi_above=10),
        specimen=dataclasses.replace(cfg.specimen, particle_diameter_max_mm=3.0))
    driver = placed_driver(cfg, tmp_path, *hex_layer(HEX_R), engine="lammps")
    driver.run()
    record = (tmp_path / "lammps_input.lmp").read_text()
    styles = re.findall(r"^neighbor\s+\S+\s+(bin|multi)\s*$", record, flags=re.M)
    assert styles[0] == "bin" and "multi" in styles
    first_multi = styles.index("multi")
    assert all(s == "bin" for s in styles[:first_multi])
    ev, ref = read_table(tmp_path / "results.h5", "events"), solved["events"]
    np.testing.assert_array_equal(ev["step"][:7], ref["step"][:7])
    comp = read_table(tmp_path / "results.h5", "compression")
    assert comp["particles"][-1] > 10
    np.testing.assert_allclose(comp["mass_total"], comp["mass_total"][0], rtol=1e-12)
