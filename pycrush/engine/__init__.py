"""The mechanics behind one contract (:mod:`.api`): LAMMPS (:mod:`.lammps`, the only code in
pycrush that imports ``lammps``, loaded lazily) and a numpy fake for logic tests (:mod:`.fake`)."""
from .api import Engine, EngineError, LostAtomsError, NonFiniteError

__all__ = ["Engine", "EngineError", "LostAtomsError", "NonFiniteError", "mpi_world"]


def mpi_world():
    """``mpi4py.MPI.COMM_WORLD`` under mpiexec, else None (see :func:`.lammps.mpi_world`)."""
    from .lammps import mpi_world as world
    return world()
