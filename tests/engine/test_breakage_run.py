"""Breakage on LAMMPS in a scene whose outcome is certain: seven 3 mm grains in a hexagonal
layer, confined by the side wall (radius 3 r) and crushed by the plates. All seven carry
the same plate force when they reach their limit, so all break at the first check that
sees it (perturbed: within a few um of plate travel); their fragments are confined, so the loading goes on crushing fragments
(generations 1 and 2; d_limit = 1.12 mm stops generation 3). Measured: 136 events on one
x86_64 CPU and 40 on another (the cascade after the first batch is a trajectory), the
kinetic energy after every ramp at most 0.04 of the energy fed in.

Every assertion holds for any trajectory: conservation, bookkeeping and the first batch
are certain by construction; the perturbed reruns (-m slow) show it."""
import numpy as np
import pytest

from pycrush.io.dumps import read_atom_dump
from pycrush.io.store import read_attrs, read_table
from scenes import HEX_R as R
from scenes import hex_config, hex_layer, jitter, placed_driver

PERTURBED = [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)]


@pytest.fixture(scope="module", params=PERTURBED, ids=lambda s: f"jitter{s}")
def hex_run(request, tmp_path_factory):
    cfg = hex_config()
    run_dir = tmp_path_factory.mktemp("hex")
    driver = placed_driver(cfg, run_dir, *jitter(*hex_layer(R), request.param), engine="lammps")
    driver.run()
    h5 = run_dir / "results.h5"
    return dict(cfg=cfg, driver=driver, run_dir=run_dir, perturbed=bool(request.param),
                comp=read_table(h5, "compression"),
                events=read_table(h5, "events"), checks=read_table(h5, "checks"),
                attrs=read_attrs(h5, "run"))


def _last(run):
    return read_atom_dump(sorted((run["run_dir"] / "snapshots").glob("atoms.*"))[-1])


def test_all_seven_break_together_then_their_fragments(hex_run):
    ev = hex_run["events"]
    originals = ev["generation"] == 0
    assert sorted(ev["parent_id"][originals].tolist()) == list(range(1, 8))
    if hex_run["perturbed"]:
        # radii up to 3 um smaller: the plates reach each grain's limit within a few um
        assert np.ptp(ev["displacement"][originals]) < 20e-6
    else:                # identical grains carry the same plate force: one check breaks all
        assert np.all(ev["step"][originals] == ev["step"].min())
    assert set(ev["generation"].tolist()) == {0, 1, 2}          # fragments broke again
    assert ev["parent_diameter"][ev["generation"] == 2].min() >= 0.51 * 2.2e-3


def test_mass_conserved_to_round_off_and_counts_follow_the_events(hex_run):
    comp, ev = hex_run["comp"], hex_run["events"]
    m0 = hex_run["attrs"]["mass_initial"]
    assert np.all(np.abs(comp["mass_total"] - m0) / m0 < 1e-12)
    # the physical masses (loading mass scaling, on by default, raises the inertial ones)
    assert abs(_last(hex_run).physical_mass.sum() - m0) / m0 < 1e-9     # the dump keeps 10 digits
    for row in range(len(comp["index"])):
        happened = ev["step"] <= comp["step"][row]
        assert comp["particles"][row] == 7 + np.sum(ev["fragments"][happened] - 1)


def test_generations_and_parents_match_the_event_log(hex_run):
    ev = hex_run["events"]
    last = _last(hex_run)
    broken = set(ev["parent_id"].tolist())
    assert not broken & set(last.id.tolist())                  # broken particles are gone
    parent_gen = dict(zip(ev["parent_id"].tolist(), ev["generation"].tolist()))
    for g, p in zip(last.generation[last.generation > 0], last.parent[last.generation > 0]):
        assert g == parent_gen[int(p)] + 1
    for p in broken:                                            # 4 fragments each, or re-broken
        first = int(ev["first_fragment_id"][ev["parent_id"] == p][0])
        alive = int(np.sum(last.parent == p))
        assert alive + len(broken & set(range(first, first + 4))) == 4


def test_no_fragment_breaks_while_growing(hex_run):
    ev = hex_run["events"]
    ramp = hex_run["cfg"].breakage.ramp_duration_s
    birth = {int(f): t for t, f0, m in zip(ev["time"], ev["first_fragment_id"], ev["fragments"])
             for f in range(f0, f0 + m)}
    ages = [t - birth[int(p)] for p, t in zip(ev["parent_id"], ev["time"]) if int(p) in birth]
    assert ages and min(ages) >= ramp * (1 - 1e-9)


def test_the_original_grains_break_at_their_limit(hex_run):
    ev = hex_run["events"]
    first = ev["generation"] == 0
    # checked every 20 steps: the force is at its limit, at most a few per cent above
    assert np.all(ev["ratio"][first] >= 1.0) and np.all(ev["ratio"][first] < 1.05)


def test_kinetic_energy_after_each_ramp_below_the_bound(hex_run):
    ch, cfg = hex_run["checks"], hex_run["cfg"]
    done = np.isfinite(ch["ke_after_ramp"])
    # every batch whose ramp ended (seen at the next ramp update) a check interval before
    # the end was evaluated, and only batches were (the first, all seven grains, is
    # certain; how many follow depends on the trajectory: 136 events on one x86_64 CPU, 40
    # on another)
    b = cfg.breakage
    due = (ch["broken"] > 0) & (ch["check_time"] + b.ramp_duration_s + b.ramp_update_interval_s
                                + b.check_interval_s <= hex_run["comp"]["time"][-1])
    assert due[np.flatnonzero(ch["broken"] > 0)[0]]
    assert np.all(done[due]) and np.all(ch["broken"][done] > 0)
    # stated bound 1 (ramp_energy_factor); measured at most 0.04 here: a 25x margin
    assert np.all(ch["ke_after_ramp"][done] <= 0.5 * ch["ke_bound"][done])
    assert not hex_run["driver"].warnings


def test_fragments_pressed_into_the_walls_are_moved_inside(hex_run):
    # the six outer grains touch the side wall and all seven the plates
    assert hex_run["checks"]["fragments_moved_inside"][hex_run["checks"]["broken"] > 0][0] > 0
    last = _last(hex_run)
    comp = hex_run["comp"]
    rho = np.hypot(last.position[:, 0], last.position[:, 1])
    assert rho.max() < hex_run["cfg"].specimen.radius
    z0 = comp["displacement"][-1] / 2
    assert last.position[:, 2].min() > z0 and last.position[:, 2].max() < z0 + comp["height"][-1]


def test_the_time_step_follows_the_smallest_fragment(tmp_path):
    """Adaptive step with true masses (loading mass scaling off): after the break, the step is
    that of the lightest fragment; with mass scaling (the default) it stops at the step of a
    grain of d_s = d_min; adaptive step off: it stays the grain's (every run lands its
    snapshots, so only a fragment can lower the step below the grain's)."""
    runs = {}
    centres, radii = hex_layer(R)
    for case, adaptive, fraction in (("true", True, 0.0), ("scaled", True, 1.0), ("off", False, 0.0)):
        out = tmp_path / case
        out.mkdir()
        cfg = hex_config(adaptive_timestep=adaptive)
        cfg = cfg.__class__(**{**cfg.__dict__, "compression": cfg.compression.__class__(
            plate_speed_m_s=0.01, displacement_mm=0.4, snapshot_interval_mm=0.2),
            "numerics": cfg.numerics.__class__(**{**cfg.numerics.__dict__,
                                                  "mass_scaling_fraction": fraction})})
        d = placed_driver(cfg, out, centres, radii, engine="lammps")
        d.run()
        runs[case] = read_table(out / "results.h5", "compression")["timestep"]
        if case == "true":
            last = _last(dict(run_dir=out))
            r_light = (3 * last.mass.min() / (4 * np.pi * cfg.simulation_density)) ** (1 / 3)
            assert runs[case][-1] <= d.timestep_for(r_light) * (1 + 1e-12)
        if case == "scaled":
            # no fragment sets a smaller step than a grain of d_s (2.2 mm here, below the
            # 3 mm grains: the step falls by 1.1 / 1.5 at the first break, then no further;
            # landing on the snapshots shortens a step by less than 1e-4 here: 14,000 steps
            # between snapshots)
            d_s = cfg.specimen.d_min
            assert runs[case][-1] >= d.timestep_for(0.5 * d_s) * (1 - 1e-4)
    grain_dt = runs["off"]
    assert np.all(grain_dt <= grain_dt[0] * (1 + 1e-9))
    # the fragments of a 4-piece break are 0.63 of the grain: the step drops by that factor
    assert runs["true"][-1] < 0.7 * runs["off"][-1]
    assert runs["true"][-1] < runs["scaled"][-1] < runs["off"][-1]


@pytest.mark.mpi
@pytest.mark.parametrize("expansion,region,skin", [("concurrent", 0.0, 1.0),
                                                   ("static_solve", 0.0, 1.0),
                                                   ("static_solve", 1.0, 1.0),
                                                   ("static_solve", 1.0, 4.0)])
def test_two_ranks_decide_like_one_and_conserve_mass(tmp_path, expansion, region, skin):
    """The hexagonal layer on 2 MPI ranks with verify_decisions: at every check the ranks'
    distributed decision is compared with the assessment of the gathered contacts (what one
    rank decides); a difference stops the run (DecisionMismatch). With the static solve the
    ramps, the halt rule and the hold masses run on both ranks too, and with holds that
    move a region (1 parent radius) the freeze, its integrator and its kept wall contacts
    (each rank adds those of the particles it owns) across rebalances, also with a
    neighbour skin of 4 loading skins during those holds."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    script = tmp_path / "hex.py"
    script.write_text(
        "import sys\nsys.path.insert(0, %r)\nsys.path.insert(0, %r)\n" % (
            str(Path(__file__).parent.parent), str(Path(__file__).parent)) +
        "from scenes import HEX_R as R, hex_config, hex_layer, placed_driver\n"
        "from pycrush.engine.lammps import mpi_world\n"
        f"cfg = hex_config(verify_decisions=True, expansion={expansion!r}, "
        f"hold_region_radii={region!r})\n"
        "import dataclasses\n"
        "cfg = dataclasses.replace(cfg, numerics=dataclasses.replace(cfg.numerics, "
        f"region_hold_skin_factor={skin!r}))\n"
        "d = placed_driver(cfg, sys.argv[1], *hex_layer(R), engine='lammps')\n"
        "d.comm = mpi_world(); d.rank = d.comm.Get_rank()\n"
        # threshold 1: the sub-domains are re-cut after every change of atoms that leaves
        # the ranks unequal, so the decisions and the mass are checked across rebalances
        "from functools import partial\nfrom pycrush.engine.lammps import LammpsEngine\n"
        "d._factory = partial(LammpsEngine, balance=1.0)\n"
        "d.run()\n")
    out = tmp_path / "run"
    out.mkdir()
    bin_ = Path(sys.executable).parent
    res = subprocess.run([str(bin_ / "mpiexec"), "-n", "2", sys.executable, str(script), str(out)],
                         capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"),
                         timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    h5 = out / "results.h5"
    comp, ev = read_table(h5, "compression"), read_table(h5, "events")
    assert read_attrs(h5, "run")["mpi_ranks"] == 2
    assert read_attrs(h5, "stages/compress")["rebalances"] >= 1
    ev_first = ev["step"] == ev["step"].min()
    assert sorted(ev["parent_id"][ev_first].tolist()) == list(range(1, 8))
    m0 = read_attrs(h5, "run")["mass_initial"]
    assert np.all(np.abs(comp["mass_total"] - m0) / m0 < 1e-12)
    if expansion == "static_solve":
        ch = read_table(h5, "checks")
        holds = ch["hold_steps"] > 0
        assert holds.any() and np.all(ch["hold_end"][holds] == 1)
        assert (ch["hold_moving"][holds] > 0).any() == (region > 0)
