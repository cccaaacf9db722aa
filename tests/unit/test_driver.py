"""The driver, the servo, the breakage hook's bookkeeping, checkpoints and the guards on the
numpy fake engine: no LAMMPS, about a second each. Scenes are hand-placed (tests/scenes.py);
the fake's linear springs make every outcome here a matter of arithmetic, not of chaos."""
import dataclasses
import json
import time

import numpy as np
import pytest

from pycrush.breakage.criterion import limit_force
from pycrush.breakage.strength import size_strength
from pycrush.io.store import read_table
from pycrush.mechanics import effective_modulus
from pycrush.run import Hook, RunFailed
from pycrush.run.driver import Driver
from scenes import MassTrace, Sabotage, PlacedOedometer, config, fake_factory, placed_driver, square_layer

R = 1e-3          # grain radius [m]
K = 1e6           # fake contact stiffness [N/m]


def _grain_cfg(**breakage):
    return config(compression={"plate_speed_m_s": 0.05, "displacement_mm": 0.8,
                               "snapshot_interval_mm": 0.2},
                  breakage={"enabled": True, "configuration": 4, "check_interval_s": 3.2e-6,
                            "ramp_duration_s": 1.28e-4, "ramp_update_interval_s": 6.4e-6,
                            "comminution_limit": 0.1, **{"expansion": "concurrent", **breakage}})


def _run_grain(tmp_path, **breakage):
    cfg = _grain_cfg(**breakage)
    d = placed_driver(cfg, tmp_path, [[0, 0, R]], [R], stiffness=K)
    d.run()
    return cfg, d


def test_snapshots_land_exactly_on_their_displacements(tmp_path):
    cfg = config(compression={"plate_speed_m_s": 0.05})
    centres, radii = square_layer(2, R)
    d = placed_driver(cfg, tmp_path, centres, radii)
    summary = d.run()
    comp = read_table(tmp_path / "results.h5", "compression")
    assert summary["complete"] and list(comp["index"]) == [0, 1, 2]
    # the time step is lowered so that the plates land on 0, 0.25 and 0.5 mm to round-off
    np.testing.assert_allclose(comp["displacement"], [0.0, 0.25e-3, 0.5e-3], rtol=0, atol=1e-15)
    assert np.all(comp["timestep"] <= d.timestep_for(R) * (1 + 1e-12))
    # four grains of r = 1 mm pressed by the plates 0.25 mm (0.125 mm each): F = k delta per
    # contact, the stress follows sigma = 4 k delta / (pi R_cyl^2) exactly (linear springs)
    delta = comp["displacement"] / 2
    np.testing.assert_allclose(comp["stress_vertical"][1:], 4 * K * delta[1:] / (np.pi * 0.01 ** 2),
                               rtol=2e-3)


def test_servo_consolidates_both_plates_to_the_target(tmp_path):
    # k0: the plates only (the side wall, far from these grains, would chase nothing)
    cfg = config(consolidation={"mode": "k0", "stress_kpa": 100.0, "tolerance": 0.02,
                                "chunk_steps": 200})
    centres, radii = square_layer(2, R)
    centres[:, 2] -= 0.02e-3                  # pressed 20 um into the bottom plate: preloaded
    d = placed_driver(cfg, tmp_path, centres, radii, consolidate=True)
    d.run(stop_after="consolidate")
    rep = d.protocol.stage_reports["consolidate"]
    for key in ("stress_bottom", "stress_top"):
        assert rep[key] == pytest.approx(1e5, rel=0.02)
    # the plates are left at rest where the target holds
    assert d.engine is None
    state = json.loads((tmp_path / "checkpoint.json").read_text())
    assert state["stage"] == "consolidate"
    assert all(w["v"] == 0.0 for w in state["walls"].values())


def test_a_grain_breaks_at_its_limit_and_its_fragments_are_booked(tmp_path):
    cfg, d = _run_grain(tmp_path)
    b = cfg.breakage
    f_lim = limit_force(size_strength(2 * R, b.strength, b.reference_diameter, b.weibull_modulus),
                        R, effective_modulus(b.grain_youngs_modulus, b.grain_poisson_ratio))
    ev = read_table(tmp_path / "results.h5", "events")
    first = {k: v[0] for k, v in ev.items()}
    assert first["parent_id"] == 1 and first["generation"] == 0 and first["fragments"] == 4
    assert first["force_limit"] == pytest.approx(f_lim, rel=1e-9)
    # checked every 5 steps while the plates close at 0.1 m/s: F overshoots by < 1 %
    assert f_lim <= first["force"] < 1.01 * f_lim
    hook = d.hook("breakage")
    comp = read_table(tmp_path / "results.h5", "compression")
    # mass to round-off; particle count from the event log
    assert np.all(np.abs(comp["mass_total"] / comp["mass_total"][0] - 1) < 1e-13)
    assert comp["particles"][-1] == 1 + int(np.sum(ev["fragments"] - 1))
    # every fragment names its parent and generation; ramps that ended left nothing growing
    from pycrush.io.dumps import read_atom_dump
    last = read_atom_dump(tmp_path / "snapshots" / f"atoms.{len(comp['index']) - 1:04d}.lammpstrj")
    born = {int(f): (int(p), int(g)) for p, g, f0, m in zip(ev["parent_id"], ev["generation"],
                                                            ev["first_fragment_id"], ev["fragments"])
            for f in range(f0, f0 + m)}
    for i, par, gen in zip(last.id, last.parent, last.generation):
        assert (par, gen) == (born[int(i)][0], born[int(i)][1] + 1)
    assert not hook.growing and not last.growing.any()
    # a fragment that broke again did so only after its ramp (0.128 ms)
    birth = {f: t for t, f0, m in zip(ev["time"], ev["first_fragment_id"], ev["fragments"])
             for f in range(int(f0), int(f0) + m)}
    assert all(t - birth[int(p)] >= 1.28e-4 * (1 - 1e-9)
               for t, p in zip(ev["time"], ev["parent_id"]) if int(p) in birth)
    # the energy book: growth work booked, never negative
    assert d.energy.growth_work > 0


def test_fragments_grow_linearly_to_the_parents_volume(tmp_path):
    """Snapshots every 10 um during a 1.28 ms ramp: every fragment's radius grows linearly in
    simulated time to the radius of its own mass, s x inscribed x k (k <= 1 when
    the parent was pressed into a plate), and its mass is fixed from the start."""
    # radii updated after every chunk (else a snapshot sees the radius of the last update)
    cfg = _grain_cfg(ramp_duration_s=1.28e-3, ramp_update_interval_s=1e-12)
    cfg = cfg.__class__(**{**cfg.__dict__, "compression": cfg.compression.__class__(
        plate_speed_m_s=0.05, displacement_mm=0.75, snapshot_interval_mm=0.01)})
    d = placed_driver(cfg, tmp_path, [[0, 0, R]], [R], stiffness=K)
    d.run()
    ev = read_table(tmp_path / "results.h5", "events")
    comp = read_table(tmp_path / "results.h5", "compression")
    from pycrush.io.dumps import read_atom_dump
    ramp_start, T = ev["time"][0], 1.28e-3
    ages, shortfall, masses = [], [], []
    for k in range(len(comp["index"])):
        p = read_atom_dump(tmp_path / "snapshots" / f"atoms.{k:04d}.lammpstrj")
        frag = p.parent == 1
        if frag.any() and ramp_start < comp["time"][k]:
            r_final = (3 * p.mass[frag] / (4 * np.pi * cfg.simulation_density)) ** (1 / 3)
            ages.append(comp["time"][k] - ramp_start)
            shortfall.append(1 - p.radius[frag] / r_final)        # per fragment
            masses.append(np.sort(p.mass[frag]))
    ages = np.array(ages)
    shortfall = np.array(shortfall)
    during = ages < T * (1 - 1e-9)
    assert during.sum() >= 4 and (~during).sum() >= 1
    # linear ramp: shortfall = (1 - r0/r1) (1 - age/T); a snapshot follows the chunk whose end
    # updated the radii, so age is the snapshot's own
    per_fragment = shortfall[during] / (1 - ages[during] / T)[:, None]
    # (dumps keep 10 digits of each radius)
    np.testing.assert_allclose(per_fragment, np.broadcast_to(per_fragment[0], per_fragment.shape), rtol=1e-7)
    assert np.all(per_fragment[0] > 0)
    np.testing.assert_allclose(shortfall[~during], 0.0, atol=1e-9)    # final: the mass radius
    np.testing.assert_array_equal(masses, np.broadcast_to(masses[0], np.shape(masses)))  # fixed masses
    assert not d.hook("breakage").growing


class Crash(Hook):
    """Stops the process at a given snapshot (before its checkpoint), as a kill would."""
    name = "crash"

    def __init__(self, at):
        self.at = at

    def at_snapshot(self, ctx, snap):
        if snap.index == self.at:
            raise KeyboardInterrupt


def _resume_and_compare(cfg, cut, full, top):
    """Resume the grain run in ``cut``: its tables end equal to the uninterrupted ``full``'s."""
    resumed = Driver(cfg, cut, PlacedOedometer(cfg, [[0, 0, R]], [R]),
                     engine_factory=fake_factory(cfg, top, stiffness=K), progress=False)
    assert resumed.run(start_from=cut)["complete"]
    for table in ("compression", "events", "checks"):
        a, b = read_table(full / "results.h5", table), read_table(cut / "results.h5", table)
        for k in a:
            if k != "wall_time":
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{table}/{k}")
    # the engine's run calls (and time, kept alike) over both processes, as if uninterrupted;
    # the resumed process' own count is only its part
    a, b = (json.loads((d / "summary.json").read_text())["stages"]["compress"] for d in (full, cut))
    assert b["run_calls"] == a["run_calls"] == a["run_calls_since_start"]
    assert b["run_calls_since_start"] < b["run_calls"]


def test_a_run_resumed_from_its_checkpoint_ends_exactly_like_an_uninterrupted_one(tmp_path):
    cfg = _grain_cfg()
    top = 2 * R
    full = tmp_path / "full"
    full.mkdir()
    placed_driver(cfg, full, [[0, 0, R]], [R], stiffness=K).run()
    cut = tmp_path / "cut"
    cut.mkdir()
    with pytest.raises(KeyboardInterrupt):
        placed_driver(cfg, cut, [[0, 0, R]], [R], stiffness=K, hooks=[Crash(3)]).run()
    assert json.loads((cut / "checkpoint.json").read_text())["snapshot"] == 2
    _resume_and_compare(cfg, cut, full, top)


@pytest.mark.parametrize("how, message", [("escape", "particle 1 escaped the container"),
                                          ("nan", "NaN")])
def test_guards_stop_an_escape_or_a_nan_with_one_line(tmp_path, how, message):
    cfg = config(compression={"chunk_steps": 1})
    d = placed_driver(cfg, tmp_path, *square_layer(2, R), hooks=[Sabotage(how)])
    with pytest.raises(RunFailed, match=message) as exc:
        d.run()
    assert "\n" not in str(exc.value)
    assert read_table(tmp_path / "results.h5", "compression")["index"].size >= 1   # files kept


def test_guards_stop_a_kinetic_energy_above_the_energy_fed_in(tmp_path):
    """A grain kicked sideways at 1 m/s: 5.5 uJ of kinetic energy that nothing fed in (the
    walls fed about 1e-9 J by then)."""
    cfg = config(numerics={"kinetic_energy_limit": 1.0}, compression={"chunk_steps": 50})
    d = placed_driver(cfg, tmp_path, *square_layer(2, R), hooks=[Sabotage("kick")])
    with pytest.raises(RunFailed, match=r"kinetic energy 5.\d+e-06 J exceeds 1 x the energy available"):
        d.run()


def test_warnings_are_kept_once_and_reach_the_summary(tmp_path, capsys):
    """A ramp of 1.3 us (a few steps) for a grain crushed between the plates: the fragments'
    kinetic energy after each ramp is far above the energy fed in - warned once per check, on
    stderr and in summary.json, which keeps it whether the run then finishes or the fragments fly out of
    the box and stop it."""
    from pycrush.engine import LostAtomsError
    cfg = _grain_cfg(ramp_duration_s=1.28e-6, ramp_update_interval_s=6.4e-7)
    d = placed_driver(cfg, tmp_path, [[0, 0, R]], [R], stiffness=K)
    try:
        d.run()
    except (LostAtomsError, RunFailed):
        pass
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["warnings"] and summary["warnings"] == d.warnings     # kept once each
    # the fragments that fly out are put back inside, each with a warning of its own
    ramp = [w for w in summary["warnings"] if "the ramp may be too short" in w]
    assert ramp and all(w in ramp or "put back touching it" in w for w in summary["warnings"])
    steps = [w.split(":")[0] for w in ramp]
    assert len(steps) == len(set(steps))           # one line per check, not one per ramp
    assert all("ramp_duration_s" in w for w in ramp)   # the key of this (concurrent) expansion
    assert capsys.readouterr().err.count("pycrush: warning:") == len(d.warnings)


class Trace(Hook):
    """Records (time, displacement) after every chunk."""
    name = "trace"

    def __init__(self):
        self.rows = []

    def after_chunk(self, ctx, steps):
        self.rows.append((ctx.time, ctx.loading_state()["displacement"]))
        self.engine = ctx.engine


def test_quasi_static_expansion_holds_the_walls_while_fragments_grow(tmp_path):
    """expansion = quasi_static: at the check that breaks the grain the plates stop, the
    fragments grow in 10 increments with relaxation, then the plates go on. The time the
    hold took passes without displacement; the fragments leave the hold full-grown and
    breakable (nothing is left growing)."""
    trace = Trace()
    cfg = _grain_cfg(expansion="quasi_static", expansion_increments=10, relax_tolerance=0.05)
    d = placed_driver(cfg, tmp_path, [[0, 0, R]], [R], stiffness=K, hooks=[trace])
    d.run()
    ch = read_table(tmp_path / "results.h5", "checks")
    held = ch["hold_time"][ch["broken"] > 0]
    assert len(held) >= 1 and np.all(held > 0)
    assert np.all(ch["unbalanced_ratio"][ch["broken"] > 0] < 0.05) or \
        np.all(ch["relax_time"][ch["broken"] > 0] >= cfg.breakage.relax_max_s * (1 - 1e-9))
    t, x = np.array(trace.rows).T
    rate = 2 * cfg.compression.plate_speed            # closing speed while loading
    lost = (np.diff(t) * rate - np.diff(x))          # displacement a chunk did not make
    k = int(np.argmax(lost))
    assert lost[k] == pytest.approx(rate * held[0], rel=1e-6)
    assert np.sum(lost > 1e-12) == len(held)          # only the holds stopped the plates
    assert read_table(tmp_path / "results.h5", "compression")["displacement"][-1] == pytest.approx(0.8e-3)
    assert not d.hook("breakage").growing
    # the throughput counts the steps of the holds too (they are run by the hook)
    assert d.atom_steps == trace.engine.atom_steps > 0


def test_ignored_sibling_contacts_are_the_same_parents_fragments():
    from pycrush.breakage.hook import BreakageHook
    from pycrush.state import ContactEnds
    hook = BreakageHook(_grain_cfg(sibling_contacts="ignore"))
    ends = ContactEnds(pid=np.array([5, 6, 7, 5]), other=np.array([6, 5, 9, -1]),
                       force=np.ones(4), r_particle=np.ones(4), r_other=np.ones(4),
                       strength=np.ones(4), growing=np.zeros(4, np.int64),
                       parent=np.array([1, 1, 1, 1]), parent_other=np.array([1, 1, 2, 0]),
                       owned=np.ones(4, bool))
    assert list(hook._ignored(ends)) == [True, True, False, False]
    assert BreakageHook(_grain_cfg())._ignored(ends) is None        # "count": nothing ignored


@pytest.mark.parametrize("profile", ["linear", "ease_out"])
def test_static_solve_holds_the_walls_and_ends_static_with_true_masses(tmp_path, profile):
    """expansion = static_solve on the fake engine: the plates stop for the hold, the
    fragments grow in one ramp inside the engine, then relax until the halt rule or the cap
    (frictionless fragments squeezed between free plates slide apart, so here the cap: the
    LAMMPS scene of test_quasi_static_run shows the rule); masses scaled for the hold come
    back bit for bit, total mass is conserved, and nothing is left growing - with either
    growth profile."""
    trace, masses = Trace(), MassTrace()
    cfg = _grain_cfg(expansion="static_solve", hold_ramp_steps=200, hold_tolerance=0.05,
                     hold_max_steps=1000, hold_ramp_profile=profile)
    d = placed_driver(cfg, tmp_path, [[0, 0, R]], [R], stiffness=K, hooks=[trace, masses])
    d.run()
    ch = read_table(tmp_path / "results.h5", "checks")
    holds = ch["broken"] > 0
    assert holds.sum() >= 1
    assert np.all(np.isin(ch["hold_end"][holds], [1, 2]))
    assert np.all(ch["hold_steps"][holds] >= 200)                 # the ramp ran in full
    capped = ch["hold_end"][holds] == 2
    assert np.all(ch["relax_steps"][holds][capped] == 1000)       # the cap, exactly
    assert np.all(ch["relax_steps"][holds] <= 1000)
    held = ch["hold_time"][holds]
    t, x = np.array(trace.rows).T
    rate = 2 * cfg.compression.plate_speed
    lost = (np.diff(t) * rate - np.diff(x))
    assert np.sort(lost[lost > 1e-12]) == pytest.approx(np.sort(held) * rate, rel=1e-6)
    assert d.hook("breakage").hold.scaled_total > 0               # the fragments were scaled
    assert masses.compared > 0 and masses.changed == []
    comp = read_table(tmp_path / "results.h5", "compression")
    m0 = read_table(tmp_path / "results.h5", "compression")["mass_total"][0]
    assert np.all(np.abs(comp["mass_total"] - m0) <= 1e-12 * m0)
    assert not d.hook("breakage").growing
    assert not np.any(trace.engine.particles().growing)
    # the fragments end at their final radii: radius = mass radius at the simulation density
    p = trace.engine.particles()
    rho = cfg.simulation_density
    assert np.allclose(p.radius, (3 * p.mass / (4 * np.pi * rho)) ** (1 / 3), rtol=1e-12)
    assert d.atom_steps == trace.engine.atom_steps > 0


class NoContactAtFirst(Hook):
    """Makes the engine's halt rule report 'a force but no contact in the group' (the ratio
    over the 1e-300 scale) for its first ``times`` measurements, as when a fragment that flew
    off lands on a particle outside the hold's neighbourhood; records every set_halt."""
    name = "no_contact"

    def __init__(self, times: int):
        self.times, self.groups, self.engine = times, [], None

    def after_chunk(self, ctx, steps):
        if self.engine is not None:
            return
        e = self.engine = ctx.engine
        real_measure, real_set = e.halt_measure, e.set_halt

        def measure():
            ratio, speed = real_measure()
            if self.times > 0:
                self.times -= 1
                return 1e295, speed
            return ratio, speed

        def set_halt(ids, *a, **kw):
            self.groups.append(np.array(ids))
            return real_set(ids, *a, **kw)
        e.halt_measure, e.set_halt = measure, set_halt


def test_a_hold_whose_group_has_no_contact_takes_its_neighbourhood_again(tmp_path):
    """While the halt rule sees a force on the group but no contact inside it, the hold
    takes the neighbourhood again (fragments and every particle touching them now) instead
    of waiting for the cap; once the rule reads a ratio again, the hold ends on it."""
    probe = NoContactAtFirst(times=3)
    cfg = _grain_cfg(expansion="static_solve", hold_ramp_steps=200, hold_tolerance=0.05,
                     hold_max_steps=100_000)
    d = placed_driver(cfg, tmp_path, [[0, 0, R]], [R], stiffness=K, hooks=[probe])
    d.run()
    ch = read_table(tmp_path / "results.h5", "checks")
    holds = ch["broken"] > 0
    assert holds.sum() >= 1 and probe.times == 0
    # the first hold: one group at the end of the growth, then one per 'no contact' reading
    assert len(probe.groups) >= 1 + 3
    assert np.all(ch["hold_end"][holds] == 1)                     # none reached the cap
    assert np.all(ch["relax_steps"][holds] < 100_000)


def test_loading_mass_scaling_keeps_physical_masses_and_the_step(tmp_path):
    """[numerics].mass_scaling_fraction = d_s / d_min: a fragment of mass diameter d < d_s
    integrates with m (d_s / d)^2, its physical mass kept per atom; the time step never
    falls below the scaling diameter's; physical mass is conserved; the dumps carry it."""
    from pycrush.io.dumps import read_atom_dump
    d_s = 1.0                                              # [mm]: d_min of this scene
    cfg = config(numerics={"mass_scaling_fraction": 1.0, "loading_stable_omega_dt": 0.0},
                 compression={"plate_speed_m_s": 0.05, "displacement_mm": 0.8,
                              "snapshot_interval_mm": 0.2},
                 breakage={"enabled": True, "configuration": 9, "check_interval_s": 3.2e-6,
                           "ramp_duration_s": 1.28e-4, "ramp_update_interval_s": 6.4e-6,
                           "comminution_limit": 0.1, "expansion": "concurrent"})
    trace = Trace()       # (9 fragments of a 2 mm grain: 0.26, 0.75 and 1.16 mm)
    d = placed_driver(cfg, tmp_path, [[0, 0, R]], [R], stiffness=K, hooks=[trace])
    d.run()
    p = trace.engine.particles()
    rho = cfg.simulation_density
    physical = p.physical_mass
    diameter = (6 * physical / (np.pi * rho)) ** (1 / 3)
    small = diameter < d_s * 1e-3
    assert small.any() and (~small).any()
    assert np.allclose(p.mass[small], physical[small] * (d_s * 1e-3 / diameter[small]) ** 2, rtol=1e-12)
    assert np.all(p.mass[~small] == physical[~small])
    comp = read_table(tmp_path / "results.h5", "compression")
    m0 = comp["mass_total"][0]
    assert np.all(np.abs(comp["mass_total"] - m0) <= 1e-12 * m0)
    # the step is that of the scaling diameter, not of the 0.26 mm fragments
    assert physical.min() < rho * np.pi / 6 * (0.5 * d_s * 1e-3) ** 3
    assert d.hook("breakage").radius_min(None) == 0.5e-3 * d_s
    last = read_atom_dump(sorted((tmp_path / "snapshots").glob("atoms.*"))[-1])
    assert np.allclose(last.physical_mass.sum(), m0, rtol=1e-9)


class StabilityProbe(Hook):
    """After every breakage check of the loading: omega dt of every particle's stiffest mode,
    bounded from its contacts now (hold.stable_masses' bound), at the loading step."""
    name = "stability_probe"

    def __init__(self):
        self.seen, self.worst = 0, []

    def after_chunk(self, ctx, steps):
        from pycrush.breakage.hold import contact_stiffness, rotation_factor
        from pycrush.mechanics import effective_modulus
        hook = self.hook                   # the run's breakage hook (set by the test)
        if len(hook.checks) == self.seen:
            return
        self.seen = len(hook.checks)
        c = ctx.engine.contacts()
        if not len(c):
            return
        m = hook.cfg.material
        p = ctx.engine.particles()
        k = contact_stiffness(p.id, p.radius, c, effective_modulus(m.youngs_modulus, m.poisson_ratio))
        omega_dt = np.sqrt(2 * rotation_factor(m.poisson_ratio) * k / p.mass) * ctx.dt
        self.worst.append(float(omega_dt.max()))
        # never below the size rule (mass_scaling_fraction's)
        assert np.all(p.mass >= hook.loading_mass(p.physical_mass) * (1 - 1e-12))


def test_loading_masses_follow_the_contacts_stiffness_with_mass_scaling(tmp_path):
    """With mass scaling the loading masses are the solver's: after every check each
    particle's stiffest mode is at omega dt <= [numerics].loading_stable_omega_dt at the
    loading step (masses raised where the size rule left it above); never below the size
    rule; the physical mass conserved. Without the bound (0) the same scene runs above it,
    so the bound is what decides."""
    worst = {}
    for limit in (0.0, 0.5):
        cfg = config(numerics={"mass_scaling_fraction": 1.0, "loading_stable_omega_dt": limit},
                     compression={"plate_speed_m_s": 0.05, "displacement_mm": 0.5,
                                  "snapshot_interval_mm": 0.25},
                     breakage={"enabled": True, "configuration": 9, "check_interval_s": 3.2e-6,
                               "ramp_duration_s": 1.28e-4, "ramp_update_interval_s": 6.4e-6,
                               "comminution_limit": 0.1, "expansion": "concurrent"})
        probe = StabilityProbe()
        d = placed_driver(cfg, tmp_path / f"limit_{limit}", [[0, 0, R]], [R], stiffness=K,
                          hooks=[probe])
        probe.hook = d.hook("breakage")
        d.run()
        worst[limit] = np.array(probe.worst)
        ch = read_table(tmp_path / f"limit_{limit}" / "results.h5", "checks")
        comp = read_table(tmp_path / f"limit_{limit}" / "results.h5", "compression")
        m0 = comp["mass_total"][0]
        assert np.all(np.abs(comp["mass_total"] - m0) <= 1e-12 * m0)
        if limit > 0:
            assert ch["loading_stiffened"].sum() > 0
        else:
            assert np.all(ch["loading_stiffened"] == 0)
    assert len(worst[0.5]) > 10
    assert np.all(worst[0.5] <= 0.5 * (1 + 1e-9))
    assert worst[0.0].max() > 0.5 * 1.2      # without it: 0.95 here (2026-12-17), the bound decides


def test_mass_scaling_beyond_the_smallest_grain_is_refused_and_the_old_key_named():
    from pycrush.config import ConfigError
    with pytest.raises(ConfigError, match=r"\[numerics\]\.mass_scaling_fraction = 2.0: must be a float in \[0, 1\]"):
        config(numerics={"mass_scaling_fraction": 2.0})
    with pytest.raises(ConfigError, match=r"\[numerics\]\.mass_scaling_diameter_mm: no longer a key; use mass_scaling_fraction"):
        config(numerics={"mass_scaling_diameter_mm": 1.0})


def test_a_checkpoint_with_other_per_atom_columns_is_refused_in_one_line(tmp_path):
    """LAMMPS restores fix pc_state only into the same columns: a checkpoint of an older
    pycrush (without true_mass) must be refused, not read as garbage."""
    from pycrush.run.checkpoint import CheckpointError, read_checkpoint
    (tmp_path / "checkpoint.compress.0001.restart").write_bytes(b"")
    (tmp_path / "checkpoint.json").write_text(json.dumps({"restart": "checkpoint.compress.0001.restart",
                                                          "stage": "compress"}))
    with pytest.raises(CheckpointError, match="per-atom values i_generation i_parent d_strength "
                                              "i_growing; this pycrush keeps .* d_true_mass"):
        read_checkpoint(tmp_path)


def test_the_dense_compression_record_agrees_with_the_snapshots(tmp_path):
    """results.h5:/record holds a row every record_interval_mm of displacement and one at
    every snapshot; at the snapshots its values are the compression table's, bit for bit."""
    cfg = config(compression={"plate_speed_m_s": 0.05, "displacement_mm": 0.8,
                              "snapshot_interval_mm": 0.2, "record_interval_mm": 0.01})
    d = placed_driver(cfg, tmp_path, *square_layer(3, R), stiffness=K)
    d.run()
    rec = read_table(tmp_path / "results.h5", "record")
    comp = read_table(tmp_path / "results.h5", "compression")
    at = rec["snapshot"] >= 0
    assert np.array_equal(rec["snapshot"][at], comp["index"])
    for key in ("step", "displacement", "height", "stress_vertical", "stress_side", "void_ratio"):
        assert np.array_equal(rec[key][at], comp[key]), key
    between = rec["displacement"][~at]
    assert len(between) >= 0.8 / 0.01 - 1                      # one row per 0.01 mm at least
    assert np.all(np.diff(rec["displacement"]) >= 0)
    assert np.max(np.diff(rec["displacement"])) < 2 * 0.01e-3   # no gap beyond one chunk


def test_checkpoint_rows_are_stored_by_column_and_old_lists_still_load():
    from pycrush.breakage.hook import _columns, _rows
    rows = [dict(step=1, force=0.5, in_hold=0), dict(step=7, force=1e-300, in_hold=1)]
    packed = _columns(rows)
    assert packed == {"columns": {"step": [1, 7], "force": [0.5, 1e-300], "in_hold": [0, 1]}}
    assert _rows(json.loads(json.dumps(packed))) == rows          # exact through JSON
    assert _rows(rows) == rows and _rows(_columns([])) == []      # a former checkpoint: lists
    mixed = [dict(a=1), dict(b=2)]
    assert _columns(mixed) == mixed and _rows(_columns(mixed)) == mixed


def test_growth_work_per_batch_is_radius_gained_times_contact_force():
    """Each batch's growth work since the last check: sum over its fragments of the radius
    gained times the sum of the normal forces on that fragment's contact ends (this rank's
    ends only); computed for all batches at once, checked against the per-fragment sum."""
    from types import SimpleNamespace
    from pycrush.breakage.batches import GrowingBatches
    rng = np.random.default_rng(5)
    batches = []
    for n, first in enumerate((10, 20, 40)):
        ids = np.arange(first, first + 4 + n)
        r0 = rng.uniform(1e-4, 2e-4, len(ids))
        batches.append(dict(ids=ids, r0=r0, r_done=r0 + 1e-6, r_set=r0 + 5e-6 * (n + 1)))
    pid = rng.choice(np.arange(5, 50), 300)
    ends = SimpleNamespace(pid=pid, force=rng.uniform(0, 10, 300), owned=rng.random(300) < 0.8)
    expected = []
    for b in batches:
        dr = b["r_set"] - b["r_done"]
        f = [ends.force[ends.owned & (ends.pid == i)].sum() for i in b["ids"]]
        expected.append(float(np.dot(dr, f)))
    book = GrowingBatches(SimpleNamespace())
    book.growing, book.ended = batches[:2], batches[2:]
    work = book.growth_increment(ends)
    assert work == pytest.approx(expected, rel=1e-12) and min(expected) > 0
    assert all(np.array_equal(b["r_done"], b["r_set"]) for b in batches)   # booked once
    assert np.all(book.growth_increment(ends) == 0)


def test_a_quiet_run_still_says_how_far_it_is_in_progress_json(tmp_path):
    """progress.json (what a study shows of its running runs): written with the display off,
    at the first update and at the end of the stage, where it says 100 %."""
    cfg = config(compression={"plate_speed_m_s": 0.05})
    centres, radii = square_layer(2, R)
    d = placed_driver(cfg, tmp_path, centres, radii)
    assert not d.progress_enabled
    d.run()
    p = json.loads((tmp_path / "progress.json").read_text())
    assert p["stage"] == "compress" and p["fraction"] == pytest.approx(1.0, abs=1e-9)
    assert p["run"] == cfg.run.name
    assert p["fields"]["strain"].endswith("%") and p["fields"]["particles"] == 4
    assert p["elapsed_s"] >= 0


def test_progress_feeds_its_sink_every_interval_shown_or_not():
    from pycrush.progress import Progress
    now = [0.0]
    got = []
    prog = Progress("compress", enabled=False, clock=lambda: now[0], sink=got.append, sink_every_s=30)
    for t in range(0, 100, 5):           # fraction 0.01 per second: 100 s to the end
        now[0] = float(t)
        prog.update(t / 100, strain=f"{t / 4:.1f}%")
    assert [g["elapsed_s"] for g in got] == [0.0, 30.0, 60.0, 90.0]
    assert got[-1]["fraction"] == 0.9 and got[-1]["fields"] == {"strain": "22.5%"}
    assert got[-1]["eta_s"] == pytest.approx(10.0)
    assert got[0]["eta_s"] is None        # no rate yet
    prog.report(0.95, strain="23.8%")
    assert len(got) == 5 and got[-1]["fraction"] == 0.95
    assert Progress("x", enabled=False).report(1.0) is None     # no sink: nothing


def test_a_heartbeat_repeats_the_last_fields_between_updates_and_the_study_shows_its_note(tmp_path):
    """While the plates are held (a cascade of breakage can hold them for minutes) no update
    comes; the heartbeat after each run rewrites the sink every interval, with the last
    fields and a note, so a study does not show the run as hanging."""
    from pycrush.progress import Progress
    from pycrush.study import run_progress
    now, got = [0.0], []
    prog = Progress("compress", enabled=False, clock=lambda: now[0], sink=got.append, sink_every_s=30)
    prog.heartbeat("starting", force=True)
    assert got[-1]["note"] == "starting" and got[-1]["fields"] == {}
    now[0] = 31.0
    prog.update(0.5, strain="12.0%")
    assert len(got) == 2 and "note" not in got[-1]
    for t in (40.0, 55.0):                       # runs in a hold: under the interval
        now[0] = t
        prog.heartbeat("plates held")
    assert len(got) == 2
    now[0] = 62.0
    prog.heartbeat("plates held")
    assert len(got) == 3 and got[-1]["fields"] == {"strain": "12.0%"}
    assert got[-1]["note"] == "plates held" and got[-1]["elapsed_s"] == 62.0
    (tmp_path / "progress.json").write_text(json.dumps(dict(got[-1], updated=time.time())))
    assert "strain 12.0%; plates held" in run_progress(tmp_path)
    now[0] = 70.0
    prog.update(0.6, strain="14.0%")             # the plates move again: updates come
    now[0] = 95.0                                # 33 s since the sink, 25 s since the update
    prog.heartbeat("plates held")
    assert len(got) == 3                          # no note while updates keep coming


def test_a_run_leaves_only_its_own_after_run_callbacks_and_starts_progress_json_at_once(tmp_path):
    cfg = config(compression={"plate_speed_m_s": 0.05})
    centres, radii = square_layer(2, R)

    class FirstChunk(Hook):    # progress.json as the first chunk of the stage ends
        name = "first_chunk"

        def __init__(self):
            self.seen, self.engine = [], None

        def after_chunk(self, ctx, steps):
            if not self.seen:
                self.seen.append(json.loads((tmp_path / "progress.json").read_text()))
                self.seen.append(len(ctx.engine.after_run))
                self.engine = ctx.engine
    hook = FirstChunk()
    d = placed_driver(cfg, tmp_path, centres, radii, hooks=[hook])
    d.run()
    (first, callbacks) = hook.seen
    assert first["stage"] == "compress" and first["note"] == "starting"
    assert callbacks == 2                      # the containment guard and the heartbeat
    assert len(hook.engine.after_run) == 1     # the heartbeat is gone with its stage


def test_a_stop_file_ends_the_run_at_its_next_checkpoint_and_resume_ends_like_an_uninterrupted_run(tmp_path):
    """STOP in the run folder (a user, or pycrush study --stop): the run ends right after its
    next checkpoint - here one between snapshots - with the file removed; --resume then ends
    exactly where the uninterrupted run ends."""
    from pycrush.run.checkpoint import StoppedAtCheckpoint
    cfg = _grain_cfg()
    cfg = dataclasses.replace(cfg, compression=dataclasses.replace(cfg.compression,
                                                                    checkpoint_interval_mm=0.05))
    top = 2 * R
    full, cut = tmp_path / "full", tmp_path / "cut"
    full.mkdir(), cut.mkdir()
    placed_driver(cfg, full, [[0, 0, R]], [R], stiffness=K).run()

    class AskToStop(Hook):        # STOP appears between the 1st and 2nd checkpoint after snapshot 1
        name = "ask_to_stop"

        def at_snapshot(self, ctx, snap):
            self.snapshot = snap.index

        def after_chunk(self, ctx, steps):
            if getattr(self, "snapshot", 0) == 1 and ctx.loading_state()["displacement"] > 0.26e-3:
                (cut / "STOP").write_text("")
    with pytest.raises(StoppedAtCheckpoint, match=r"snapshot 1 \+ checkpoint 2"):
        placed_driver(cfg, cut, [[0, 0, R]], [R], stiffness=K, hooks=[AskToStop()]).run()
    state = json.loads((cut / "checkpoint.json").read_text())
    assert (state["snapshot"], state["part"]) == (1, 2) and not (cut / "STOP").exists()
    _resume_and_compare(cfg, cut, full, top)


def test_a_holds_runs_keep_the_growth_within_the_skin_bound_with_as_many_runs_as_linear():
    """The runs of a hold's ramp are cut so that no radius grows by more than
    hold_growth_per_run (an eighth by default) of the neighbour skin in one run (growing
    radii never trigger a neighbour rebuild). Along
    ease_out (twice the linear rate at its start, none at its end) the cut follows the
    profile: every run stays within the bound, and the ramp takes about as many runs as a
    linear one (not the twice as many its peak rate alone would give)."""
    from types import SimpleNamespace
    from pycrush.breakage.hold import StaticHold
    from pycrush.breakage.hook import BreakageHook
    from pycrush.mechanics import ramp_fraction
    dt, ramp_steps, check_steps = 1e-7, 1000, 10_000     # the interval never limits here

    def runs_of_a_ramp(profile, **growth):
        cfg = _grain_cfg(expansion="static_solve", hold_ramp_profile=profile, **growth)
        hold = StaticHold(BreakageHook(cfg))
        bound = cfg.breakage.hold_growth_per_run * hold.hook.neighbor_skin
        dr = 40 * 0.125 * hold.hook.neighbor_skin        # 40 runs' worth at the default
        batch = {"ids": np.array([7]), "r0": np.array([1e-3]), "r1": np.array([1e-3 + dr])}
        engine = SimpleNamespace(start_growth=lambda *a, **k: None)
        hold._start(SimpleNamespace(time=0.0, engine=engine), batch, ramp_steps * dt)
        ctx, runs, step = SimpleNamespace(time=0.0), 0, 0
        while step < ramp_steps:
            n = hold._chunk(ctx, dt, check_steps, [batch])
            u0, u1 = step / ramp_steps, min(1.0, (step + n) / ramp_steps)
            growth = dr * (ramp_fraction(u1, profile) - ramp_fraction(u0, profile))
            assert growth <= bound * (1 + 1e-9)
            step += n
            runs += 1
            ctx.time = step * dt
        assert hold._chunk(ctx, dt, check_steps, [batch]) == check_steps   # grown
        return runs

    linear, ease_out = runs_of_a_ramp("linear"), runs_of_a_ramp("ease_out")
    assert 40 <= linear <= 42                  # 40 runs' worth, whole steps a run
    assert 80 <= runs_of_a_ramp("linear", hold_growth_per_run=0.0625) <= 84   # the key decides
    # within 10 % of linear's (whole steps cut each run a little short); runs cut at
    # ease_out's peak rate, twice linear's, would be about 84
    assert linear <= ease_out <= 1.1 * linear


def test_a_grain_pressed_into_a_large_one_breaks_into_fragments_started_in_its_free_room(tmp_path):
    """A 1 mm grain placed 1.08 of its radius deep into a 6 mm grain and touching the top
    plate (the paper-scale case of a small parent engulfed by an original grain) breaks at
    the first check (F / F_lim 1.7). Its fragments start in the largest sphere inside it
    clear of the large grain and the plate: 0.49 of its radius here; contracting its
    pattern about its centre (the rule before) gave 0.24 in this scene and the 1e-3 floor
    in the paper-scale one, where the centre lay inside the large grain."""
    Rs, Rb = 1.0e-3, 6.0e-3
    zb = Rb + 1e-5
    cfg = config(breakage={"enabled": True, "configuration": 4},
                 compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.01,
                              "snapshot_interval_mm": 0.01})
    placed_driver(cfg, tmp_path, [[0, 0, zb], [0, 0, zb + Rb - 0.08 * Rs]], [Rb, Rs]).run()
    checks, events = read_table(tmp_path / "results.h5", "checks"), read_table(tmp_path / "results.h5", "events")
    first = np.flatnonzero(checks["broken"] > 0)[0]
    assert events["parent_id"][0] == 2 and events["ratio"][0] > 1.3
    assert 0.45 < checks["contraction_min"][first] < 0.55
