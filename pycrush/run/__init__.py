"""Running a protocol: the driver (stages in chunks, time step landing, checkpoints), the
hook interface, and the guards and output hooks."""
from .checkpoint import CheckpointError, read_checkpoint, run_is_complete
from .driver import Driver, Loading
from .guards import RunFailed
from .hooks import Hook, StageContext

__all__ = ["CheckpointError", "Driver", "Hook", "Loading", "RunFailed", "StageContext",
           "read_checkpoint", "run_is_complete", "make_driver"]


def make_driver(cfg, run_dir, comm=None, progress: bool = True, engine_factory=None):
    """The driver of ``cfg``'s protocol in ``run_dir``."""
    from ..protocols import make_protocol
    return Driver(cfg, run_dir, make_protocol(cfg), engine_factory=engine_factory, comm=comm,
                  progress=progress)
