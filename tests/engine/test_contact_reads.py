"""Contacts read from a copy of the pair style's neighbour list (``[numerics].contact_reads =
"pair_list"``, pycrush's plugin computes) against LAMMPS' own pair/local, property/local and
contact/atom ("builtin", which build a list of their own after every re-neighbouring): the
same contact tables and the same trajectory, bit for bit, with the halt rule of a static
hold (which reads a contact count and a pair table every few steps) deciding when runs end;
on one rank and on two. The scene: SETUP's contact law with the templates' 'newton off', a
loaded cubic lattice of 216 spheres kicked by seeded velocities, so that contacts slide
(a read of the pair forces writes a sliding contact's history: docs/lammps-pitfalls.md 25,
so the two ways must read the same pairs in the same order for the runs to agree)."""
import shutil

import numpy as np
import pytest

from pycrush.engine.lammps import LammpsEngine
from scenes import SETUP, loaded_lattice, run_on_two_ranks

pytestmark = pytest.mark.skipif(shutil.which("g++") is None,
                                reason="the plugin needs a C++ compiler (g++)")

NEWTON_OFF = "newton off\n" + SETUP      # as templates/system.lmp
SIDE, R, SPACING = 6, 1e-3, 1.98e-3


def _table(engine):
    c = engine.contacts()
    return [c.id1.copy(), c.id2.copy(), c.normal_force.copy(), c.normal.copy(), c.point.copy()]


def _run(reads: str, comm=None, run_dir=None):
    """300 steps with the contacts read every 50, then a halt rule on the middle third of the
    particles ended by it (at most 2,000 steps), then 100 steps without it."""
    with LammpsEngine(run_dir, comm=comm, contact_reads=reads) as e:
        e.commands(NEWTON_OFF)
        ids, pos = loaded_lattice(e, SIDE, R, SPACING)
        tables = []
        for _ in range(6):
            e.run(50)
            tables.append(_table(e))
        middle = ids[np.abs(pos[:, 2]) < SPACING]
        e.set_halt(middle, 0.05, 1e-3, 10)
        held = e.run(2000)
        ratio = e.halt_measure()
        e.clear_halt()
        e.run(100)
        p = e.particles()
        return dict(styles=e.contact_styles(), tables=tables, held=held, ratio=ratio,
                    end=[p.position.copy(), p.velocity.copy(), p.omega.copy()],
                    last=_table(e))


@pytest.fixture(scope="module")
def runs():
    return {k: _run(k) for k in ("pair_list", "builtin")}


def test_the_plugin_reads_the_same_contacts_and_run_bit_for_bit(runs):
    p, b = runs["pair_list"], runs["builtin"]
    assert p["styles"][0] == "contacts/local/pairlist" and b["styles"][0] == "pair/local"
    for tp, tb in zip(p["tables"] + [p["last"]], b["tables"] + [b["last"]]):
        for x, y in zip(tp, tb):
            assert np.array_equal(x, y)
    assert p["held"] == b["held"] and p["ratio"] == b["ratio"]
    for x, y in zip(p["end"], b["end"]):
        assert np.array_equal(x, y)
    # and the scene tests it: many loaded contacts, and the halt rule ended its run on the
    # tolerance before the cap, so its contact count and pair table decided a step count
    assert len(p["last"][0]) > 400
    assert 10 <= p["held"] < 2000 and p["ratio"][0] < 0.05


def test_the_plugin_list_is_a_copy_of_the_pair_list(tmp_path):
    """What makes it cheap: LAMMPS copies the pair style's list for the plugin's computes
    (its neighbour summary at setup says so) instead of building one for each."""
    with LammpsEngine(tmp_path, contact_reads="pair_list") as e:
        e.commands(NEWTON_OFF)
        ids, _ = loaded_lattice(e, 3, R, SPACING)
        e.set_halt(ids, 0.05, 1e-3, 10)
        e.contacts()
        e.run(10)
    log = (tmp_path / "log.lammps").read_text()
    assert "compute contacts/local/pairlist, occasional, copy from (1)" in log
    assert "compute contact/atom/pairlist, occasional, copy from (1)" in log
    assert "compute pair/local, occasional" not in log
    assert "plugin load" in (tmp_path / "lammps_input.lmp").read_text()


def test_without_a_compiler_the_builtin_computes_are_used_with_one_warning(tmp_path, monkeypatch,
                                                                          capsys):
    """A plugin not built yet and no compiler: LAMMPS' own computes (the same contacts,
    slower at paper scale) and one line on stderr saying why, once per process."""
    import pycrush.engine.lammps_plugins as plugins
    import pycrush.engine.lammps_read as reading
    monkeypatch.setenv("PYCRUSH_PLUGIN_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("CXX", "no-such-compiler-pycrush")
    monkeypatch.setattr(reading, "_WARNED", set())
    monkeypatch.setattr(plugins, "_LOADED", {})   # as in a process that never loaded it
    for _ in range(2):
        with LammpsEngine(None, contact_reads="pair_list") as e:
            e.commands(NEWTON_OFF)
            loaded_lattice(e, 3, R, SPACING)
            e.run(10)
            assert e.contact_styles()[0] == "pair/local" and len(e.contacts().id1) > 20
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "warning" in err[0] and "compiler" in err[0]


TWO_RANKS = """
import numpy as np
from pycrush.engine.lammps import mpi_world
from test_contact_reads import _run
comm = mpi_world()
runs = {k: _run(k, comm) for k in ("pair_list", "builtin")}
p, b = runs["pair_list"], runs["builtin"]
same = all(np.array_equal(x, y) for tp, tb in zip(p["tables"] + [p["last"]], b["tables"] + [b["last"]])
           for x, y in zip(tp, tb))
same = same and p["held"] == b["held"] and p["ratio"] == b["ratio"]
same = same and all(np.array_equal(x, y) for x, y in zip(p["end"], b["end"]))
if comm.Get_rank() == 0:
    print("RESULT", int(same), p["styles"][0], p["held"], len(p["last"][0]))
"""


def test_on_two_ranks_the_plugin_reads_the_same_contacts_and_run(tmp_path):
    """Under MPI with 'newton off' a pair with a ghost partner is listed on both ranks and
    kept on one by the tag rule of pair/local: 2 ranks, plugin against LAMMPS' computes."""
    same, style, held, contacts = run_on_two_ranks(TWO_RANKS, tmp_path)
    assert same == "1" and style == "contacts/local/pairlist"
    assert 10 <= int(held) < 2000 and int(contacts) > 400
