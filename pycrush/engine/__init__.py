"""The only part of pycrush that talks to LAMMPS (imported lazily, see :mod:`.session`)."""
from .session import EngineError, LammpsSession, mpi_world

__all__ = ["EngineError", "LammpsSession", "mpi_world"]
