"""LammpsSession: creation inside a venv, arrays, errors."""
import numpy as np
import pytest

from pycrush.engine import LammpsSession
from pycrush.engine.session import EngineError, LostAtomsError

pytestmark = pytest.mark.lammps

SETUP = """
units si
atom_style sphere 1
atom_modify map array
boundary f f f
comm_modify vel yes
region box block -0.01 0.01 -0.01 0.01 -0.01 0.01 units box
create_box 1 box
fix pc_state all property/atom i_generation i_parent d_strength i_growing ghost yes
pair_style granular
pair_coeff * * hertz/material 7.8e9 0.5 0.3 tangential mindlin NULL 1.0 0.5 damping tsuji
fix nve all nve/sphere
timestep 1e-7
thermo_modify lost error
"""


def test_session_creates_particles_and_reads_them_back(tmp_path):
    with LammpsSession(tmp_path) as s:
        s.check_styles()
        s.commands(SETUP)
        ids = np.array([7, 3])
        s.create_particles(ids, [[0, 0, 0.001], [0, 0, -0.001]], radius=[0.0011, 0.0010],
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
        assert s.contacts(refresh=False).id1.size == 1   # already recomputed: nothing stale
    assert (tmp_path / "lammps_input.lmp").read_text().count("pair_style granular") == 1


def test_lost_atom_and_bad_command_raise(tmp_path):
    with LammpsSession(None) as s:
        s.commands(SETUP)
        s.create_particles([1], [[0, 0, 0.0]], radius=[0.001], mass=[1e-5],
                           velocity=[[0, 0, 1000.0]])
        with pytest.raises(LostAtomsError, match="escaped"):
            s.run(1000)
        with pytest.raises(EngineError, match="Unknown command"):
            s.command("no_such_command 1")
