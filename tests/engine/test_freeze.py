"""A hold that moves only a neighbourhood, on LAMMPS: ``freeze_except`` with the pycrush plugin
that skips the pairs of two frozen particles, and the integrator on the moving particles
only, gives, bit for bit, the trajectory of the same freeze with every pair computed and
every particle integrated (the reference is built here from plain LAMMPS commands),
during the freeze and after it: a skipped pair's tangential history is exactly what the
full computation leaves. The scene: 125 spheres on a cubic lattice, 1 % overlap with their
neighbours and plane walls, kicked by seeded random velocities so that the frictional
contacts carry tangential history before the freeze; two middle layers move, the rest is
frozen."""
import shutil

import numpy as np
import pytest

from pycrush.engine.lammps import LammpsEngine
from scenes import SETUP, loaded_lattice, run_on_two_ranks

pytestmark = pytest.mark.skipif(shutil.which("g++") is None,
                                reason="the plugin needs a C++ compiler (g++)")

R, SPACING, N = 1e-3, 1.98e-3, 5


def _state(engine):
    p, c = engine.particles(), engine.contacts()
    return p.position.copy(), p.velocity.copy(), p.omega.copy(), c.normal_force.copy(), \
        np.column_stack([c.id1, c.id2])


def _run(freeze: str, comm=None):
    """200 steps, then 300 with all but two middle layers frozen (``freeze``: "plugin",
    "reference" or "none"), then 300 with everything moving again."""
    with LammpsEngine(None, comm=comm) as e:
        e.commands(SETUP)
        ids, pos = loaded_lattice(e, N, R, SPACING)
        e.run(200)
        # two middle layers move: a pair with the layer below is listed under the frozen
        # particle (LAMMPS lists a pair under its lower index), one with the layer above
        # under the moving one, so both kinds of row are tested
        moving = ids[np.isin(np.round(pos[:, 2] / SPACING), [-1.0, 0.0])]
        before = _state(e)
        kept, given = None, []
        if freeze == "plugin":
            command = e.command
            e.command = lambda cmd, *a, **k: (given.append(cmd), command(cmd, *a, **k))[1]
            e.freeze_except(moving)
            e.command = command
        elif freeze == "reference":          # the same freeze, every pair computed
            frozen = np.setdiff1d(ids, moving)
            e.command("group ref_frozen id " + " ".join(map(str, frozen)))
            e.command("velocity ref_frozen set 0.0 0.0 0.0")
            e.command("set group ref_frozen omega 0.0 0.0 0.0")
            e.command("fix ref_freeze ref_frozen freeze")
            e.mark_dirty()
        e.run(300)
        if freeze == "plugin":
            kept = e.frozen_pairs_kept()
        during = _state(e)
        if freeze == "plugin":
            e.unfreeze()
        elif freeze == "reference":
            e.command("unfix ref_freeze")
            e.command("group ref_frozen delete")
            e.mark_dirty()
        e.run(300)
        return dict(moving=moving, ids=ids, before=before, during=during, after=_state(e),
                    kept=kept, given=given)


@pytest.fixture(scope="module")
def runs():
    return {k: _run(k) for k in ("plugin", "reference", "none")}


def test_frozen_particles_do_not_move_and_the_moving_ones_do(runs):
    r = runs["plugin"]
    frozen = ~np.isin(r["ids"], r["moving"])
    x0, x1 = r["before"][0], r["during"][0]
    assert np.array_equal(x1[frozen], x0[frozen])
    assert np.all(r["during"][1][frozen] == 0.0) and np.all(r["during"][2][frozen] == 0.0)
    assert np.all(np.linalg.norm(x1[~frozen] - x0[~frozen], axis=1) > 0)
    # the rows of the two moving layers and of the frozen one below them are computed
    assert 0.2 < r["kept"] < 0.8
    # and the integrator was given again on the moving particles only (SETUP's fix pc_nve)
    assert "fix pc_nve pc_move nve/sphere" in r["given"]


def test_skipping_frozen_pairs_changes_nothing_bit_for_bit(runs):
    p, ref = runs["plugin"], runs["reference"]
    assert np.array_equal(p["before"][0], ref["before"][0])
    for phase in ("during", "after"):        # after: the skipped pairs' history was intact
        for a, b in zip(p[phase], ref[phase]):
            assert np.array_equal(a, b), phase
    # and the scene is a test of it: the freeze changes the trajectory, the contacts are
    # frictional and loaded
    assert not np.array_equal(p["after"][0], runs["none"]["after"][0])
    assert len(p["during"][3]) > 200


def test_a_second_freeze_replaces_the_first_and_unfreeze_ends_it(tmp_path):
    with LammpsEngine(tmp_path) as e:
        e.commands(SETUP)
        ids, pos = loaded_lattice(e, N, R, SPACING)
        e.run(10)
        e.freeze_except(ids[:10])
        e.run(10)
        small = e.frozen_pairs_kept()
        e.freeze_except(ids[:60])
        e.run(10)
        assert e.frozen_pairs_kept() > small
        e.unfreeze()
        assert e.frozen_pairs_kept() == 1.0
        e.run(10)
    record = (tmp_path / "lammps_input.lmp").read_text()
    assert "plugin load" in record and "skip/frozen/pairs" in record


TWO_RANKS = """
import numpy as np
from pycrush.engine.lammps import mpi_world
from test_freeze import _run
comm = mpi_world()
runs = {k: _run(k, comm) for k in ("plugin", "reference")}
same = all(np.array_equal(a, b) for phase in ("during", "after")
           for a, b in zip(runs["plugin"][phase], runs["reference"][phase]))
if comm.Get_rank() == 0:
    print("RESULT", int(same), runs["plugin"]["kept"], len(runs["plugin"]["during"][3]))
"""


def test_on_two_ranks_the_plugin_gives_the_same_run_bit_for_bit(tmp_path):
    """Under MPI a row's neighbours may be ghost atoms, whose group the plugin reads from
    their communicated mask: 2 ranks, plugin against the reference freeze."""
    same, kept, contacts = run_on_two_ranks(TWO_RANKS, tmp_path)
    assert same == "1"
    assert 0.0 < float(kept) < 1.0 and int(contacts) > 200


def test_without_a_compiler_the_freeze_is_a_one_line_error(tmp_path, monkeypatch):
    """A plugin not built yet and no compiler: EngineError naming the plugin and the fix."""
    from pycrush.engine import EngineError
    from pycrush.engine.lammps_plugins import plugin_path
    monkeypatch.setenv("PYCRUSH_PLUGIN_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("CXX", "no-such-compiler-pycrush")
    with pytest.raises(EngineError) as err:
        plugin_path("skip/frozen/pairs", "0")
    message = str(err.value)
    assert "\n" not in message and "skip/frozen/pairs" in message and "compiler" in message



def test_without_a_compiler_holds_move_everything_with_one_warning(no_compiler, capsys):
    """The region hold's plugin not built yet and no compiler: can_freeze() is False (the
    hold then moves the whole specimen) and one line on stderr says why, once per process."""
    for _ in range(2):
        with LammpsEngine(None) as e:
            assert e.can_freeze() is False and e.can_freeze() is False
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "warning" in err[0] and "hold_region_radii" in err[0]
