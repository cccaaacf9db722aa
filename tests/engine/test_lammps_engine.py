"""LammpsEngine: the contract on LAMMPS, errors, and the LAMMPS pitfalls pycrush handles."""
import numpy as np
import pytest

from pycrush.engine import EngineError, LostAtomsError
from pycrush.engine.lammps import LammpsEngine
from pycrush.templates import render
from scenes import SETUP, config, hex_layer, placed_driver


def test_engine_creates_particles_and_reads_them_back(tmp_path):
    with LammpsEngine(tmp_path) as s:
        s.check_styles()
        s.commands(SETUP)
        s.create_particles([7, 3], [[0, 0, 0.001], [0, 0, -0.001]], radius=[0.0011, 0.0010],
                           mass=[1e-5, 2e-5], generation=[2, 1], parent=[4, 0])
        p = s.particles()
        assert list(p.id) == [3, 7]
        assert np.allclose(p.radius, [0.0010, 0.0011]) and np.allclose(p.mass, [2e-5, 1e-5])
        assert list(p.generation) == [1, 2] and list(p.parent) == [0, 4]
        s.run(1)
        c = s.contacts()
        assert len(c) == 1 and c.normal_force[0] > 0
        # contacts read after a deletion (no run since) must not show the deleted particle:
        # LAMMPS' computes keep the last step's table until something recomputes it
        s.create_particles([9], [[0, 0.00205, 0.001]], radius=[0.0011], mass=[1e-5])
        s.delete_particles([3])
        assert s.natoms == 2
        c = s.contacts()
        assert 3 not in c.id1 and 3 not in c.id2
        assert len(c) == 1 and {int(c.id1[0]), int(c.id2[0])} == {7, 9}
    assert (tmp_path / "lammps_input.lmp").read_text().count("pair_style granular") == 1


def test_a_read_is_shared_until_the_state_changes_and_cannot_be_changed_in_place():
    """particles() and contacts() are read once per state (the breakage check, the loading's
    mass stabilisation and the containment guard read the same step): the same read-only
    arrays until a run, a per-atom write, a creation, a deletion or a command."""
    with LammpsEngine(None) as s:
        s.commands(SETUP)
        s.create_particles([1, 2], [[0, 0, 0.001], [0, 0, -0.00095]], radius=[0.001, 0.001],
                           mass=[1e-5, 1e-5])
        s.run(1)
        c = s.contacts()         # (the first defines its computes: commands)
        p = s.particles()
        assert s.particles() is p and s.contacts() is c and len(c) == 1
        with pytest.raises(ValueError, match="read-only"):
            p.radius[0] = 0.0
        with pytest.raises(ValueError, match="read-only"):
            c.normal_force[0] = 0.0
        s.set_per_atom([2], velocity=[[0, 0, -0.5]])           # a write: read again
        assert s.particles() is not p and s.particles().velocity[1, 2] == -0.5
        z = s.particles().position[1, 2]
        s.run(10)                                                # a run: read again
        assert s.particles().position[1, 2] < z
        assert s.contacts() is not c
        s.create_particles([3], [[0.005, 0, 0]], radius=[0.001], mass=[1e-5])
        assert list(s.particles().id) == [1, 2, 3]
        s.delete_particles([1])
        assert list(s.particles().id) == [2, 3] and len(s.contacts()) == 0
        s.command("set atom 2 diameter 0.0015")                  # any command: read again
        assert s.particles().radius[0] == 0.00075


@pytest.mark.parametrize("profile, at_half", [("linear", 0.5), ("ease_out", 0.75)])
def test_a_growth_ramp_follows_its_profile_across_runs_and_ends_on_its_radius(profile, at_half):
    """A lone sphere grows 10 % over 100 steps, in runs of 25: at each run's end its radius
    is the profile's (each run is a linear segment inside LAMMPS, planned to the profile's
    radius at its end); after the ramp, exactly the final radius, mass unchanged."""
    with LammpsEngine(None) as s:
        s.commands(SETUP)
        s.create_particles([1], [[0, 0, 0]], radius=[0.001], mass=[1e-5])
        dt = s.timestep
        s.start_growth([1], [0.0011], 100 * dt, profile=profile)
        s.run(25)
        s.run(25)
        assert s.particles().radius[0] == pytest.approx(0.001 + 0.0001 * at_half, rel=1e-9)
        s.run(25)
        s.run(40)
        assert s.particles().radius[0] == 0.0011 and s.particles().mass[0] == 1e-5
        assert not s.ramp.active


def test_a_run_after_a_ramp_that_ended_at_a_runs_end_sets_up_again():
    """A ramp that ends exactly at the end of a run has its fix adapt removed after that run;
    the next run must set up ('pre yes'): with 'pre no' LAMMPS still held the removed fix in
    its per-stage lists and segfaulted (before 2026-12-24, when nothing else changed between
    the two runs; the hold always set the final radii in between, which hid it)."""
    with LammpsEngine(None) as s:
        s.commands(SETUP)
        s.create_particles([1], [[0, 0, 0]], radius=[0.001], mass=[1e-5])
        s.start_growth([1], [0.0011], 100 * s.timestep)
        s.run(50)
        s.run(50)                                   # the ramp ends with this run
        assert not s.ramp.active and s._dirty
        assert s.run(10) == 10
        assert s.particles().radius[0] == 0.0011


def _run_lines(s, steps):
    """Run ``steps`` and return the run command LAMMPS got."""
    sent = []
    orig = s.lmp.command
    s.lmp.command = lambda cmd: (sent.append(cmd) if cmd.startswith("run") else None, orig(cmd))
    try:
        s.run(steps)
    finally:
        s.lmp.command = orig
    return sent


def test_only_radii_positions_and_atoms_make_the_next_run_set_up():
    """Masses, velocities, spins and properties are read by LAMMPS at every step: a run after
    them goes on 'pre no' (a hold writes them after every run); a radius, a position, a new
    or deleted atom and any input need 'pre yes'."""
    with LammpsEngine(None) as s:
        s.commands(SETUP)
        s.create_particles([1, 2], [[0, 0, 0.001], [0, 0, -0.00099]], radius=[0.001, 0.001],
                           mass=[1e-5, 1e-5])
        assert _run_lines(s, 5) == ["run 5 pre yes post no"]
        s.set_per_atom([1], mass=[2e-5], velocity=[[0, 0, 0.1]], omega=[[1.0, 0, 0]],
                       generation=[3], strength=[1e6])
        assert _run_lines(s, 5) == ["run 5 pre no post no"]
        for change in (dict(radius=[0.0011]), dict(position=[[0, 0, 0.0011]])):
            s.set_per_atom([1], **change)
            assert _run_lines(s, 5) == ["run 5 pre yes post no"]
            assert _run_lines(s, 5) == ["run 5 pre no post no"]
        s.create_particles([3], [[0.005, 0, 0]], radius=[0.001], mass=[1e-5])
        assert _run_lines(s, 5) == ["run 5 pre yes post no"]
        s.delete_particles([3])
        assert _run_lines(s, 5) == ["run 5 pre yes post no"]
        s.commands("timestep 1e-7")
        assert _run_lines(s, 5) == ["run 5 pre yes post no"]


def test_a_lasting_ramp_runs_without_setups_and_stays_on_its_line(tmp_path):
    """With a rebuild bound, a linear ramp's plan lasts over its runs: after the first, they
    go on 'pre no' (no setup), the radius at each run's end is on the line from start to end
    as with a plan per run, and a setup that something else asks for in between (a restart
    written, a particle created) makes a new plan from the radius reached, not a growth that
    compounds (fix adapt takes the radius of every setup as its reference)."""
    with LammpsEngine(None) as s:
        s.commands(SETUP)
        s.command("neighbor 1e-5 bin")
        s.create_particles([1], [[0, 0, 0]], radius=[0.001], mass=[1e-5])
        dt = s.timestep
        s.start_growth([1], [0.0011], 100 * dt, rebuild_after=1e-5)
        lines = [_run_lines(s, 10) for _ in range(3)]
        assert lines[0] == ["run 10 pre yes post no"]
        assert lines[1] == lines[2] == ["run 10 pre no post no"]
        assert s.particles().radius[0] == pytest.approx(0.00103, rel=1e-9)
        s.write_restart(tmp_path / "mid.restart")       # a 'run 0' setup of its own
        s.run(20)
        assert s.particles().radius[0] == pytest.approx(0.00105, rel=1e-9)
        s.create_particles([2], [[0.005, 0, 0]], radius=[0.001], mass=[1e-5])
        assert _run_lines(s, 20) == ["run 20 pre yes post no"]
        assert s.particles().radius[0] == pytest.approx(0.00107, rel=1e-9)
        s.run(40)
        assert s.particles().radius[0] == 0.0011 and not s.ramp.active
        # 1 um of growth a step, half the skin 5 um: a build at the step whose growth would
        # pass 5 um since the last one, every 5 steps of the 100, the count starting again
        # at each setup (the bound of 10 um is never the first to be reached)
        assert 19 <= s.ramp.rebuilds_asked() <= 22
        assert _run_lines(s, 5) == ["run 5 pre yes post no"]     # (the ramp's fixes removed)


def _two_spheres_50um_apart(s, off_axis: float = 0.0) -> None:
    """Spheres 1 and 2 (radius 1 mm) with a 50 um gap along x (sphere 2 shifted by
    ``off_axis`` in z), a 10 um skin checked every step."""
    s.commands(SETUP)
    s.command("neighbor 1e-5 bin")
    s.command("neigh_modify delay 0 every 1 check yes")
    s.create_particles([1, 2], [[-0.001025, 0, 0], [0.001025, 0, off_axis]],
                       radius=[0.001, 0.001], mass=[1e-5, 1e-5])


@pytest.mark.parametrize("bound, runs, touching", [(1e-5 / 8, 4, True), (0.0, 1, False)])
def test_a_lasting_ramp_finds_the_contacts_its_growth_makes(bound, runs, touching):
    """Two spheres 50 um apart, the skin 10 um: the pair is not in the neighbour list, and a
    radius grown by fix adapt never makes LAMMPS build it again (docs/lammps-pitfalls.md 15).
    The first grows by 100 um in 200 steps. With the plugin (a bound given), in four runs
    that do not set up, the lists are built as it grows, the contact is found and pushes the
    other sphere away (by 20 um, 125 to 200 steps in); without it, in one run (one build, at
    its start), the other stays where it was, untouched: the plugin is what finds it."""
    with LammpsEngine(None) as s:
        _two_spheres_50um_apart(s)
        s.start_growth([1], [0.0011], 200 * s.timestep, rebuild_after=bound)
        for _ in range(runs):
            s.run(200 // runs)
        p = s.particles()
        assert p.radius[0] == 0.0011
        assert bool(p.position[1, 0] > 0.001025 + 10e-6 and p.velocity[1, 0] > 0.0) is touching
        assert bool(p.position[1, 0] == 0.001025) is not touching


def test_without_a_compiler_a_ramp_sets_up_every_run_with_one_warning(no_compiler, capsys):
    """The rebuild plugin not built yet and no compiler: the ramp plans every run again
    (each 'pre yes', its build bounding the growth as before the plugin), on the same line,
    and one line on stderr says so, once per process."""
    for _ in range(2):
        with LammpsEngine(None) as s:
            s.commands(SETUP)
            s.create_particles([1], [[0, 0, 0]], radius=[0.001], mass=[1e-5])
            s.start_growth([1], [0.0011], 100 * s.timestep, rebuild_after=1e-5)
            assert [_run_lines(s, 25) for _ in range(2)] == [["run 25 pre yes post no"]] * 2
            assert s.particles().radius[0] == pytest.approx(0.00105, rel=1e-9)
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "warning" in err[0] and "sets up" in err[0]


def test_runs_without_setups_are_one_run_to_the_bit_and_a_setup_is_not():
    """What the holds' runs rely on: runs that do not set up continue exactly as one run
    (a lasting ramp growing a sphere into its neighbour, its lists rebuilt by the plugin,
    mass and spin writes between the runs that leave the values as they are), while a
    setup between them changes the trajectory (it evaluates the forces again, with the
    velocities of the full step: docs/lammps-pitfalls.md 30)."""
    def trial(runs, setups=False):
        with LammpsEngine(None) as s:
            _two_spheres_50um_apart(s, off_axis=0.0002)
            s.set_per_atom([2], velocity=[[-0.3, 0.1, 0]])
            s.start_growth([1], [0.0011], 200 * s.timestep, rebuild_after=1.25e-6)
            for _ in range(runs):
                s.run(200 // runs)          # (the ramp ends with the last run: it then
                p = s.particles()               # sets the exact final radius, a setup)
                s.set_per_atom(p.id, mass=p.mass, omega=p.omega)
                if setups:
                    s.mark_dirty()
            p = s.particles()
            return np.concatenate([p.position.ravel(), p.velocity.ravel(), p.omega.ravel()])
    one = trial(1)
    assert np.abs(one[6:9]).max() > 0.1                     # (they met: sphere 2 bounced)
    assert np.array_equal(trial(4), one) and np.array_equal(trial(10), one)
    assert not np.array_equal(trial(4, setups=True), one)


def test_lost_atom_and_bad_command_raise_one_line_naming_the_template(tmp_path):
    (tmp_path / "bad.lmp").write_text("# a template with a typo on line 2\nfix_typo 1 2\n")
    with LammpsEngine(None) as s:
        s.commands(SETUP)
        s.create_particles([1], [[0, 0, 0.0]], radius=[0.001], mass=[1e-5],
                           velocity=[[0, 0, 1000.0]])
        with pytest.raises(LostAtomsError, match="escaped"):
            s.run(1000)
        with pytest.raises(EngineError, match=r"bad\.lmp:2: LAMMPS: .*Unknown command") as exc:
            s.commands(render(["bad"], {}, tmp_path))
        assert "\n" not in str(exc.value)


def test_check_input_finds_unknown_commands_and_styles_before_a_run(tmp_path):
    (tmp_path / "late.lmp").write_text("thermo 100\nfix f1 all no_such_fix 1\nmystery_command 3\n"
                                       "pair_style granular\n")
    with LammpsEngine(None) as s:
        problems = s.check_input(render(["late"], {}, tmp_path))
    assert problems == [f"{tmp_path / 'late.lmp'}:2: this LAMMPS has no fix style 'no_such_fix'",
                        f"{tmp_path / 'late.lmp'}:3: unknown LAMMPS command 'mystery_command'"]


def test_a_re_issued_pair_style_is_run_with_a_setup(tmp_path):
    """docs/lammps-pitfalls.md 12: after a stage's contact law is sent again, a 'run pre no'
    computes tangential forces from stale state (two sheared spheres gave 4.2e-4 N instead
    of 1.9e-2 N, and another value from the next LAMMPS instance in the same process: not
    reproducible, so not asserted here). pycrush follows every input with a 'pre yes' run."""
    # pycrush: every pair_coeff (a stage's contact law) is followed by a 'pre yes' run
    cfg = config(compression={"plate_speed_m_s": 0.02, "displacement_mm": 0.1,
                              "snapshot_interval_mm": 0.1})
    placed_driver(cfg, tmp_path, *hex_layer(1.5e-3), engine="lammps").run()
    lines = [l.strip() for l in (tmp_path / "lammps_input.lmp").read_text().splitlines()
             if l.strip() and not l.startswith("#")]
    sent = [k for k, l in enumerate(lines) if l.startswith("pair_coeff")]
    assert len(sent) >= 2
    runs = [next((l for l in lines[k:] if l.startswith("run ")), None) for k in sent]
    assert sum(r is not None for r in runs) >= 2          # (the last reload may run no more)
    for first_run in filter(None, runs):
        assert "pre yes" in first_run or first_run.startswith("run 0"), first_run


class ReadContacts:
    """A hook that reads the whole contact table after every chunk (a snapshot's work)."""
    name = "reader"

    def __getattr__(self, name):              # every other hook method: nothing
        from pycrush.run.hooks import Hook
        return getattr(Hook(), name)

    def after_chunk(self, ctx, steps):
        ctx.engine.contacts()


def test_reading_contacts_does_not_change_the_trajectory(tmp_path):
    """Measuring is not perturbing: a run that reads every contact after every chunk ends
    bit-identical to one that does not (it did not, while a pair style ran unset up)."""
    cfg = config(compression={"plate_speed_m_s": 0.02, "displacement_mm": 0.2,
                              "snapshot_interval_mm": 0.1, "chunk_steps": 50})
    finals = []
    for hooks in ([], [ReadContacts()]):
        out = tmp_path / f"h{len(hooks)}"
        out.mkdir()
        d = placed_driver(cfg, out, *hex_layer(1.5e-3), engine="lammps", hooks=hooks)
        d.run()
        from pycrush.io.store import read_table
        finals.append(read_table(out / "results.h5", "compression")["stress_vertical"])
    np.testing.assert_array_equal(finals[0], finals[1])


def test_dumps_carry_the_global_step_and_plain_column_names(tmp_path):
    """OVITO orders frames by TIMESTEP: it is the run's step, not LAMMPS' counter (which
    restarts at every reload); per-atom columns are named generation, parent, ..."""
    cfg = config(compression={"plate_speed_m_s": 0.02, "displacement_mm": 0.2,
                              "snapshot_interval_mm": 0.1})
    placed_driver(cfg, tmp_path, *hex_layer(1.5e-3), engine="lammps").run()
    from pycrush.io.store import read_table
    steps = read_table(tmp_path / "results.h5", "compression")["step"]
    for k, step in enumerate(steps):
        lines = (tmp_path / "snapshots" / f"atoms.{k:04d}.lammpstrj").read_text().splitlines()
        assert lines[0] == "ITEM: TIMESTEP" and int(lines[1]) == step
        header = next(l for l in lines if l.startswith("ITEM: ATOMS")).split()[2:]
        assert header[-5:] == ["generation", "parent", "strength", "growing", "true_mass"]
    assert steps[-1] > steps[1] > 0 and len(set(steps)) == len(steps)


BALANCE_SCRIPT = """
import sys
import numpy as np
SETUP = {setup!r}
from pycrush.engine.lammps import LammpsEngine, mpi_world
comm = mpi_world()
with LammpsEngine(None, comm, balance=float(sys.argv[1])) as s:
    s.commands(SETUP)
    # 40 separated spheres in one octant of the box: whichever way LAMMPS cuts the box for
    # 2 ranks, one rank owns all of them
    g = np.stack(np.meshgrid(np.arange(4), np.arange(5), np.arange(2), indexing="ij"), -1)
    pos = -0.009 + 0.0012 * g.reshape(-1, 3)
    n = len(pos)
    s.create_particles(np.arange(1, n + 1), pos, radius=np.full(n, 4e-4), mass=np.full(n, 1e-6))
    s.run(1)
    counts = s.allgather(s._nlocal())
    ids = np.sort(s.particles().id)
    # deleting a few is a change of atoms too; a balanced layout stays as it is
    s.delete_particles([1, 2])
    s.run(1)
    if s.rank == 0:
        print("COUNTS", counts[0], counts[1], s.rebalances, len(ids), s.natoms)
"""


@pytest.mark.mpi
def test_two_ranks_rebalance_after_particles_are_created(tmp_path):
    """All particles created in one corner sit on one of 2 ranks; with a balance threshold
    the first run moves the cut so that each rank owns half (LAMMPS' balance on counts),
    particles are neither lost nor duplicated, and a small deletion that leaves the counts
    within the threshold issues no second balance. Threshold 0: everything stays on one."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    script = tmp_path / "balance.py"
    script.write_text(BALANCE_SCRIPT.format(setup=SETUP))
    bin_ = Path(sys.executable).parent
    out = {}
    for threshold in (1.05, 0.0):
        res = subprocess.run([str(bin_ / "mpiexec"), "-n", "2", sys.executable, str(script),
                              str(threshold)], capture_output=True, text=True, timeout=300,
                             env=dict(os.environ, OMP_NUM_THREADS="1"))
        assert res.returncode == 0, res.stderr[-2000:]
        line = [ln for ln in res.stdout.splitlines() if ln.startswith("COUNTS")][0]
        out[threshold] = [int(v) for v in line.split()[1:]]
    a, b, rebalances, seen, left = out[1.05]
    assert a + b == 40 and seen == 40 and left == 38
    assert max(a, b) <= 21 and rebalances == 1
    a, b, rebalances, seen, left = out[0.0]
    assert sorted((a, b)) == [0, 40] and rebalances == 0 and seen == 40


def test_a_group_from_id_ranges_holds_exactly_the_ids_given():
    """``id_group_commands`` gives runs of ids as ranges: LAMMPS' group of them is the set
    given, no atom more, none less (scattered ids, runs, duplicates, over 500 arguments)."""
    from pycrush.engine.lammps_solve import id_group_commands
    rng = np.random.default_rng(5)
    n = 2000
    with LammpsEngine(None) as e:
        e.commands(SETUP)
        pos = rng.uniform(-0.009, 0.009, (n, 3))
        e.create_particles(np.arange(1, n + 1), pos, radius=np.full(n, 1e-5),
                           mass=np.full(n, 1e-9))
        chosen = np.r_[rng.choice(np.arange(1, n + 1, 2), 700, replace=False),
                       np.arange(1200, 1300), [1200, 5, 5]]
        for cmd in id_group_commands("g_ranges", chosen):
            e.command(cmd)
        e.command("variable g_in atom gmask(g_ranges)")
        lm = e._lm
        inside = np.array(e.lmp.numpy.extract_variable("g_in", "all", lm.LMP_VAR_ATOM)[:n])
        local = np.array(e.lmp.numpy.extract_atom("id")[:n])
        assert sorted(local[inside > 0.5].tolist()) == sorted(set(chosen.tolist()))
