"""LAMMPS id arguments for ``group NAME id ...``: runs of consecutive ids as ``A:B`` (LAMMPS
compares every argument with every local atom, so fewer arguments are a cheaper command) must
name exactly the given ids, in lines of at most 500 arguments."""
import numpy as np

from pycrush.engine.lammps_solve import id_group_commands, id_ranges


def _expand(args):
    out = []
    for a in args:
        lo, _, hi = a.partition(":")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def test_runs_become_ranges_and_single_ids_stay():
    assert id_ranges([7, 3, 4, 5, 9, 10, 12, 4]) == ["3:5", "7", "9:10", "12"]
    assert id_ranges([]) == []
    assert id_ranges(np.array([42])) == ["42"]


def test_ranges_name_exactly_the_ids_given():
    rng = np.random.default_rng(3)
    for _ in range(200):
        ids = np.r_[rng.choice(5000, rng.integers(1, 400), replace=False) + 1,
                    np.arange(s := int(rng.integers(1, 4000)), s + int(rng.integers(0, 60)))]
        rng.shuffle(ids)
        args = id_ranges(ids)
        expanded = _expand(args)
        assert expanded == sorted(set(ids.tolist()))       # each id once, in order
        assert len(args) == 1 + int(np.sum(np.diff(np.unique(ids)) != 1))


def test_commands_split_at_500_arguments_and_cover_every_id():
    ids = np.arange(1, 3001, 2)                        # 1,500 ids, none consecutive
    cmds = id_group_commands("g", ids)
    assert [len(c.split()) - 3 for c in cmds] == [500, 500, 500]
    assert all(c.startswith("group g id ") for c in cmds)
    assert _expand(sum((c.split()[3:] for c in cmds), [])) == ids.tolist()
    assert id_group_commands("g", np.arange(1, 100001)) == ["group g id 1:100000"]
    assert id_group_commands("g", []) == []
