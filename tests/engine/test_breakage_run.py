"""Breakage on a tiny specimen: conservation, bookkeeping, generations, ramps."""
import numpy as np
import pytest

from pycrush.io.store import read_attrs, read_table

pytestmark = pytest.mark.lammps


def _dump(path):
    lines = open(path).read().splitlines()
    n = int(lines[lines.index("ITEM: NUMBER OF ATOMS") + 1])
    i = next(k for k, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    cols = lines[i].split()[2:]
    data = np.array([l.split() for l in lines[i + 1:i + 1 + n]], float)
    return {c: data[:, k] for k, c in enumerate(cols)}


def test_enough_events_and_mass_conserved_to_round_off(breakage_run):
    comp, ev = breakage_run["comp"], breakage_run["events"]
    assert len(ev["step"]) >= 20
    m0 = breakage_run["attrs"]["mass_initial"]
    assert np.all(np.abs(comp["mass_total"] - m0) / m0 < 1e-12)
    last = _dump(sorted((breakage_run["run_dir"] / "snapshots").glob("atoms.*"))[-1])
    assert abs(last["mass"].sum() - m0) / m0 < 1e-9   # dump keeps 10 significant digits


def test_particle_count_follows_events(breakage_run):
    comp, ev = breakage_run["comp"], breakage_run["events"]
    n0 = comp["particles"][0]
    for row in range(len(comp["index"])):
        happened = ev["step"] <= comp["step"][row]
        assert comp["particles"][row] == n0 + np.sum(ev["fragments"][happened] - 1)


def test_generations_and_parents_match_the_event_log(breakage_run):
    ev = breakage_run["events"]
    last = _dump(sorted((breakage_run["run_dir"] / "snapshots").glob("atoms.*"))[-1])
    gen, parent, ids = (last["i_generation"].astype(int), last["i_parent"].astype(int),
                        last["id"].astype(int))
    broken = set(ev["parent_id"].tolist())
    assert not broken & set(ids.tolist())               # broken particles are gone
    assert set(parent[gen > 0].tolist()) <= broken      # every fragment's parent broke
    # a fragment's generation is its parent's generation + 1
    parent_gen = dict(zip(ev["parent_id"].tolist(), ev["generation"].tolist()))
    for g, p in zip(gen[gen > 0], parent[gen > 0]):
        assert g == parent_gen[p] + 1
    # fragment counts per parent: the configuration's 9 minus those that broke again
    for p in broken:
        alive = np.sum(parent == p)
        rebroken = len(set(ev["parent_id"].tolist()) & set(range(
            int(ev["first_fragment_id"][ev["parent_id"] == p][0]),
            int(ev["first_fragment_id"][ev["parent_id"] == p][0]) + 4)))
        assert alive + rebroken == 4


def test_no_fragment_breaks_while_growing(breakage_run):
    ev = breakage_run["events"]
    ramp = breakage_run["cfg"].breakage.ramp_steps
    birth = {}
    for step, first, m in zip(ev["step"], ev["first_fragment_id"], ev["fragments"]):
        for i in range(first, first + m):
            birth[int(i)] = int(step)
    for pid, step in zip(ev["parent_id"], ev["step"]):
        if int(pid) in birth:
            assert step - birth[int(pid)] >= ramp


def test_kinetic_energy_after_each_ramp_below_bound(breakage_run):
    ch = breakage_run["checks"]
    done = np.isfinite(ch["ke_after_ramp"])
    assert done.sum() >= 3
    assert np.all(ch["ke_after_ramp"][done] <= ch["ke_bound"][done])
    assert not breakage_run["test"].breakage.warnings


def test_time_step_adapts_to_the_smallest_fragment(breakage_run):
    dt = breakage_run["comp"]["timestep"]
    assert dt[-1] < dt[0]


@pytest.mark.mpi
def test_two_ranks_decide_like_one_and_conserve_mass(tmp_path, breakage_run):
    """Under mpiexec -n 2, every check also assesses the gathered contacts (what one rank
    decides) and the run stops if the distributed decision differs."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    src = Path(__file__).parent.parent / "data" / "tiny_breakage.toml"
    cfg = tmp_path / "verify.toml"
    cfg.write_text(src.read_text().replace("[breakage]", "[breakage]\nverify_decisions = true"))
    bin_ = Path(sys.executable).parent
    res = subprocess.run([str(bin_ / "mpiexec"), "-n", "2", str(bin_ / "pycrush"), "run", str(cfg),
                          "-o", str(tmp_path / "run"), "-q"], capture_output=True, text=True,
                         env=dict(os.environ, OMP_NUM_THREADS="1"), timeout=600)
    assert res.returncode == 0, res.stderr
    h5 = tmp_path / "run" / "results.h5"
    comp, ev = read_table(h5, "compression"), read_table(h5, "events")
    m0 = read_attrs(h5, "run")["mass_initial"]
    assert read_attrs(h5, "run")["mpi_ranks"] == 2
    assert len(ev["step"]) >= 10
    assert np.all(np.abs(comp["mass_total"] - m0) / m0 < 1e-12)
    # the curves agree within 10 % until breakage starts; afterwards the timing of single
    # events in a 95-grain specimen is chaotic (floating-point order differs across ranks)
    one = breakage_run["comp"]
    first = min(ev["step"].min(), breakage_run["events"]["step"].min())
    before = (comp["step"] < first) & (one["step"] < first)
    assert before.sum() >= 2
    assert np.allclose(comp["stress_vertical"][before], one["stress_vertical"][before], rtol=0.10)


def test_prescreen_makes_the_same_decisions(breakage_run, tmp_path):
    """The pre-screen ends a check early only when no contact can break: the run with full
    checks everywhere follows exactly the same path (same events, same final state)."""
    import dataclasses
    from pycrush.io.store import read_table
    from pycrush.protocol.oedometer import OedometerTest
    cfg = breakage_run["cfg"]
    full = dataclasses.replace(cfg, breakage=dataclasses.replace(cfg.breakage, prescreen=False))
    OedometerTest(full, tmp_path, progress=False).run()
    screened = breakage_run["checks"]["screened"]
    assert screened.sum() > 0.3 * len(screened)          # most checks before the onset
    ev_full = read_table(tmp_path / "results.h5", "events")
    for key in ("step", "parent_id", "force", "other_id"):
        np.testing.assert_array_equal(ev_full[key], breakage_run["events"][key])
    comp_full = read_table(tmp_path / "results.h5", "compression")
    np.testing.assert_array_equal(comp_full["stress_vertical"], breakage_run["comp"]["stress_vertical"])
    # where a check was screened, the full check found nothing either, and its true ratio is
    # below the screen's upper bound
    full_checks = read_table(tmp_path / "results.h5", "checks")
    s = screened == 1
    assert np.all(full_checks["broken"][s] == 0)
    assert np.all(full_checks["ratio_max"][s] <= breakage_run["checks"]["ratio_max"][s] * (1 + 1e-12))
