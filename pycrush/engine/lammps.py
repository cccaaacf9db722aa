"""LammpsEngine: one LAMMPS instance, driven in chunks, seen through numpy arrays.

This module is the boundary to LAMMPS: nothing else in pycrush imports ``lammps``. It
implements :class:`pycrush.engine.api.Engine` and knows no test protocol and no breakage.
Every command sent is appended to ``lammps_input.lmp`` in the run folder, so the user sees
exactly what LAMMPS ran; LAMMPS' own log goes to ``log.lammps`` there.

Conventions the templates follow (documented in each template's header):

- a wall named W is the fix ``wall_W`` (``fix wall/gran/region ... contacts``) and the
  internal variables ``W_x0``, ``W_v``, ``W_t0`` with ``W_x = W_x0 + W_v (time - W_t0)``,
  its position (a plate's height, a cylinder's radius);
- the per-atom values of :data:`pycrush.state.PARTICLE_PROPERTIES` are the columns of
  ``fix pc_state`` (property/atom, ``ghost yes``).
"""
from __future__ import annotations

import ctypes
import os
import sys
import time
from pathlib import Path
from typing import Mapping

import numpy as np

from ..state import PARTICLE_PROPERTIES
from .api import EngineError, LostAtomsError, NonFiniteError, one_line_error
from .lammps_atoms import LammpsAtoms
from .lammps_freeze import Freeze, LammpsFreeze
from .lammps_plugins import LammpsPlugins
from .lammps_read import LammpsReading
from .lammps_record import InputRecord
from .lammps_solve import GrowthRamp, Halt, LammpsSolve
from .lammps_walls import LammpsWalls

REQUIRED_STYLES = [("pair", "granular"), ("fix", "wall/gran/region"), ("fix", "property/atom"),
                   ("compute", "pair/local"), ("compute", "property/local"), ("fix", "nve/sphere")]

# Commands LAMMPS' input parser handles itself (src/input.cpp); every other command is a
# "command style" that the library lists. Used to find typos before anything runs.
PARSER_COMMANDS = {
    "clear", "echo", "if", "include", "jump", "label", "log", "next", "partition", "print",
    "python", "quit", "shell", "variable", "angle_coeff", "angle_style", "atom_modify",
    "atom_style", "bond_coeff", "bond_style", "bond_write", "boundary", "comm_modify",
    "comm_style", "compute", "compute_modify", "dielectric", "dihedral_coeff", "dihedral_style",
    "dimension", "dump", "dump_modify", "fix", "fix_modify", "group", "improper_coeff",
    "improper_style", "kspace_modify", "kspace_style", "labelmap", "lattice", "mass",
    "min_modify", "min_style", "molecule", "neigh_modify", "neighbor", "newton", "package",
    "pair_coeff", "pair_modify", "pair_style", "pair_write", "processors", "region",
    "reset_timestep", "restart", "run_style", "special_bonds", "suffix", "thermo",
    "thermo_modify", "thermo_style", "timestep", "timer", "uncompute", "undump", "unfix",
    "units",
}
# command -> (style category, position of the style word)
STYLED = {"fix": ("fix", 3), "compute": ("compute", 3), "pair_style": ("pair", 1),
          "region": ("region", 2), "dump": ("dump", 3), "atom_style": ("atom", 1)}
NOT_STYLES = {"region": {"delete"}, "pair_style": set()}

_MPI_ENV = ("PMI_RANK", "PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS", "HYDI_CONTROL_FD")


def launched_by_mpiexec() -> bool:
    return any(k in os.environ for k in _MPI_ENV)


def mpi_world():
    """``mpi4py.MPI.COMM_WORLD`` when started by mpiexec, else None (no mpi4py import)."""
    if not launched_by_mpiexec():
        return None
    from mpi4py import MPI  # the mpi4py wheel finds the mpich library itself
    return MPI.COMM_WORLD


def _preload_libmpi() -> None:
    """The mpich wheel puts libmpi.so.12 in <venv>/lib, off the loader path
    (docs/lammps-pitfalls.md): load it globally before the first LAMMPS instance."""
    candidates = [Path(sys.prefix) / "lib" / "libmpi.so.12"]
    try:
        from importlib.metadata import files
        candidates += [Path(f.locate()) for f in (files("mpich") or []) if f.name == "libmpi.so.12"]
    except Exception:  # noqa: BLE001 - metadata is only a second place to look
        pass
    for path in candidates:
        if path.is_file():
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
            return


def _import_lammps():
    _preload_libmpi()
    import lammps  # noqa: PLC0415 - imported lazily so pure modules never need LAMMPS
    return lammps


class LammpsEngine(LammpsReading, LammpsWalls, LammpsAtoms, LammpsSolve, LammpsFreeze,
                   LammpsPlugins):
    """A LAMMPS instance for one run. Use as a context manager.

    Split by job: this class holds the instance, its commands and errors and the clock;
    reading particles and contacts is :class:`LammpsReading`, the walls :class:`LammpsWalls`,
    creating and changing particles :class:`LammpsAtoms`, the static-solve mechanisms (growth
    ramp, halt rule) :class:`LammpsSolve`, a hold that moves only a neighbourhood
    :class:`LammpsFreeze`, with the plugin it loads :class:`LammpsPlugins`.

    Parameters
    ----------
    run_dir : folder receiving ``log.lammps`` and ``lammps_input.lmp``; None for no files.
    comm : an mpi4py communicator for MPI runs (None: serial, or ``mpi_world()``).
    append_log : continue the log files of a resumed run.
    properties : per-atom values the engine reads and writes (default: pycrush's).
    threads : OpenMP threads per rank (> 1: LAMMPS' OPENMP package and its /omp styles, where
              they exist: gran/hertz/history and nve/sphere have them, pair granular not).
    balance : on more than one rank, the imbalance (largest rank's particles / the mean)
              above which the first run after particles were created or deleted begins with
              LAMMPS' ``balance`` (sub-domain cuts shifted to equal counts); 0: never.
    """

    def __init__(self, run_dir: str | Path | None = None, comm=None, append_log: bool = False,
                 properties: Mapping[str, tuple[str, type]] = PARTICLE_PROPERTIES, threads: int = 1,
                 balance: float = 0.0, contact_reads: str = "pair_list"):
        lm = _import_lammps()
        self._lm = lm
        self.comm = comm
        self.rank = comm.Get_rank() if comm is not None else 0
        self.nprocs = comm.Get_size() if comm is not None else 1
        self.properties = dict(properties)
        args = ["-screen", "none", "-nocite"]
        self._log = Path(run_dir) / "log.lammps" if run_dir is not None else None
        self._quiet = False           # chunk runs kept out of log.lammps (see quiet_log)
        self._input = InputRecord(Path(run_dir) / "lammps_input.lmp"
                                  if run_dir is not None and self.rank == 0 else None, append_log)
        # -log has no append form: a resumed run opens its log with the 'log' command
        args += ["-log", "none" if append_log or self._log is None else str(self._log)]
        kw = {"cmdargs": args}
        if comm is not None:
            kw["comm"] = comm
        self.lmp = lm.lammps(**kw)
        if run_dir is not None and append_log:
            self.lmp.command(f"log {run_dir / 'log.lammps'} append")
        self._dirty = True            # atoms/radii changed: the next run needs 'pre yes'
        self._topology_changed = False  # atoms created/deleted since the last force computation
        self._needs_setup = False     # computes defined since the last run
        self._running = False         # (inside run(): its own 'run' command)
        self._measurements = False
        self._walls: dict[str, int] = {}
        self.step_offset = 0
        self.run_seconds = 0.0        # wall time inside LAMMPS 'run' (overhead benchmarks)
        self.run_calls = 0
        self.atom_steps = 0
        self.after_run: list = []     # callables run after every run (the driver's containment)
        self.threads = threads
        self.balance = balance
        self.contact_reads = contact_reads   # "pair_list" (plugin) or "builtin" computes
        self._rebalance_due = False   # particles created or deleted since the last balance check
        self.rebalances = 0           # balance commands issued (benchmarks, tests)
        self.ramp = GrowthRamp(self)   # radii grown inside LAMMPS (a held expansion)
        self.halt = Halt(self)         # runs ended inside LAMMPS when a group is static
        self.freeze = Freeze(self)     # a hold that moves only a neighbourhood
        self._accelerate()

    def _accelerate(self) -> None:
        if self.threads > 1:     # before the box, and again after 'clear'
            self.command(f"package omp {self.threads}")
            self.command("suffix omp")

    def __enter__(self) -> "LammpsEngine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None
        self._input.close()

    @property
    def version(self) -> int:
        return self.lmp.version()

    def check_styles(self) -> None:
        """Fail early, with the style's name, if this LAMMPS build lacks one pycrush needs."""
        for category, style in REQUIRED_STYLES:
            if not self.lmp.has_style(category, style):
                raise EngineError(f"this LAMMPS build has no {category} style '{style}' "
                                  f"(install the lammps wheel named in pyproject.toml)")

    def check_input(self, rendered) -> list[str]:
        """Problems LAMMPS would only find when it reaches a line: unknown commands and
        styles (fix, compute, pair, region, dump, atom), as 'template:line: message'."""
        known = PARSER_COMMANDS | set(self.lmp.available_styles("command"))
        problems = []
        for where, cmd in rendered.commands():
            words = cmd.split()
            if words[0] not in known:
                problems.append(f"{where}: unknown LAMMPS command {words[0]!r}")
                continue
            if words[0] in STYLED:
                category, k = STYLED[words[0]]
                if len(words) > k and words[k] not in NOT_STYLES.get(words[0], set()) and \
                        not words[k].startswith(("v_", "$")) and \
                        not self.lmp.has_style(category, words[k]):
                    problems.append(f"{where}: this LAMMPS has no {category} style {words[k]!r}")
        return problems

    def command(self, cmd: str, where: str = "", record: bool = True) -> None:
        """One LAMMPS command; ``record=False`` keeps it out of lammps_input.lmp (bookkeeping
        the caller describes there itself)."""
        if cmd.startswith("run") and not self._running:
            # a setup other than a run's own (a reload's 'run 0', a restart's) would take
            # the radii of now as a lasting ramp's reference again: its growth would compound
            self.ramp.drop()
        if record:
            self._input.write(cmd)
        self.freeze.note(cmd)           # (a region hold gives some lines again)
        self._version += 1              # cached reads are stale from here (lammps_read)
        try:
            self.lmp.command(cmd)
            self.freeze.walls.after_command(cmd)
        except Exception as exc:  # noqa: BLE001 - LAMMPS raises a bare Exception
            msg = one_line_error(exc)
            if self._quiet:            # the error belongs in the log even between snapshots
                self.quiet_log(False)
                self.log_note(f"ERROR at step {self.step}: {msg}")
            if "Lost atoms" in msg or "lost atoms" in msg:
                raise LostAtomsError(
                    f"a particle escaped the container and left the simulation box at step "
                    f"{self.step} (LAMMPS: {msg}): numerical blow-up or a too fast loading; "
                    f"reduce [numerics].timestep_safety or the plate speed") from None
            if "Non-numeric" in msg:
                raise NonFiniteError(
                    f"NaN or infinite atom coordinates at step {self.step} (LAMMPS: {msg}): "
                    f"numerical blow-up; reduce [numerics].timestep_safety or the plate speed"
                ) from None
            if "exceeds interval cutoffs" in msg:
                raise EngineError(
                    f"a particle is larger than the largest size class of the multi neighbour "
                    f"lists at step {self.step} (LAMMPS: {msg}): [numerics].neighbor_style = "
                    f"\"multi\" sizes its classes up to 1.1 x [specimen].particle_diameter_max_mm; "
                    f"raise that to the largest diameter, or use \"bin\"") from None
            at = f"{where}: " if where else ""
            raise EngineError(f"{at}LAMMPS: {msg} (command: {cmd.strip()[:200]})") from None

    def commands(self, text, source: str = "") -> None:
        """Send an input: a :class:`pycrush.templates.RenderedInput` (errors name the
        template and line) or a plain text (``source`` names it)."""
        lines = text.lines if hasattr(text, "lines") else \
            [(source, k, line) for k, line in enumerate(str(text).splitlines(), 1)]
        # an input may change the pair style, its coefficients or fixes: LAMMPS applies them
        # only at the next setup. With 'run N pre no' a re-issued pair style ran with a
        # tangential force 46x too small (docs/lammps-pitfalls.md 12)
        self._dirty = True
        for path, n, line in lines:
            stripped = line.strip()
            if not stripped or stripped.startswith("#"):
                self._input.write(line)
                continue
            self.command(line, where=f"{path}:{n}" if path else "")

    def log_note(self, text: str) -> None:
        """A line in log.lammps (LAMMPS 'print'), e.g. a pycrush warning next to the thermo."""
        safe = text.replace('"', "'").replace("$", "").replace("\n", " ")
        if self._quiet:
            self.lmp.command(f"log {self._log} append")
        self.command(f'print "{safe}" screen no')
        if self._quiet:
            self.lmp.command("log none")

    def quiet_log(self, quiet: bool) -> None:
        """Keep LAMMPS' output of each run (a header, thermo lines, the loop time) out of
        log.lammps while ``quiet``: a breaking run makes tens of thousands of runs, and its
        log reached 20 MB at paper scale. Notes (:meth:`log_note`) and errors still go there."""
        if self._log is None or quiet == self._quiet:
            return
        self.lmp.command("log none" if quiet else f"log {self._log} append")
        self._quiet = quiet

    def record(self, text: str) -> None:
        """A comment in lammps_input.lmp."""
        self._input.write(f"# pycrush: {text}")

    def run(self, steps: int) -> int:
        """Advance ``steps`` time steps (fewer if a halt condition ends the run); returns
        the steps run. 'pre yes' after any change of atoms or radii (with 'pre no' a grown
        sphere's new contacts produced no force) and while a growth ramp is defined."""
        if steps <= 0:
            return 0
        self._rebalance()
        steps = self.halt.align(steps)     # while a halt rule is set: end on one of its steps
        self.ramp.before_run(steps)
        self.halt.before_run()
        first = self.lmp.get_thermo("step")
        t0 = time.perf_counter()
        try:
            line = f"run {int(steps)} pre {'yes' if self._dirty else 'no'} post no"
            self._input.run(line)
            self._running = True
            try:
                self.command(line, record=False)
            finally:
                self._running = False
            self._dirty = self._topology_changed = self._needs_setup = False
        finally:
            # (after the reset: the ramp's unfix needs the next run to set up, which its
            # mark_dirty asks for; reset after it, a run 'pre no' followed a ramp that had
            # ended at a run's end and crashed LAMMPS)
            self.ramp.after_run()
        self.run_seconds += time.perf_counter() - t0
        self.freeze.walls.after_run()     # (a region hold's first run: its frozen walls)
        self.run_calls += 1
        ran = int(round(self.lmp.get_thermo("step") - first))
        self.atom_steps += self.natoms * ran
        for callback in self.after_run:
            callback()
        return ran

    def mark_dirty(self) -> None:
        """The next run must set up again ('pre yes')."""
        self._dirty = True

    @property
    def timestep(self) -> float:
        return float(self.lmp.extract_global("dt"))

    def set_timestep(self, dt: float) -> None:
        self.command(f"timestep {dt!r}")

    @property
    def step(self) -> int:
        """Steps since the run began (LAMMPS' counter plus the offset of a reload)."""
        return int(self.lmp.get_thermo("step")) + self.step_offset

    def restart_clock(self, step: int, time: float) -> None:
        """After read_restart: LAMMPS' counter to 0 (time kept), pycrush's step to ``step``.

        A moving region derives its velocity from its previous displacement, which LAMMPS
        leaves unset in a re-created region except at step 0 (docs/lammps-pitfalls.md 1).
        """
        self.command(f"reset_timestep 0 time {time!r}")
        self.step_offset = int(step)
        self._rebalance_due = True    # a restart is read into even cuts, whatever it holds

    @property
    def time(self) -> float:
        return float(self.lmp.get_thermo("time"))

    @property
    def natoms(self) -> int:
        return int(self.lmp.get_natoms())

    def _gather(self, arr: np.ndarray) -> np.ndarray:
        if self.comm is None:
            return arr
        return np.concatenate(self.comm.allgather(arr))

    def allgather(self, obj) -> list:
        """Every rank's ``obj`` as a list (a one-element list in serial runs)."""
        return [obj] if self.comm is None else self.comm.allgather(obj)

    def barrier(self) -> None:
        if self.comm is not None:
            self.comm.Barrier()

    def write_restart(self, path: str | Path) -> None:
        # A full setup first: on 2 ranks a restart written straight after a chunk carried
        # inconsistent contact history, and the run blew up about 30k steps later
        # (docs/lammps-pitfalls.md 3). write_restart also migrates atoms (exchange,
        # borders), so the neighbour lists are stale afterwards: set up again.
        self.command("run 0 pre yes post no")
        self.command(f"write_restart {path}")
        self._dirty = True

    def clear(self) -> None:
        """Delete all atoms and settings (LAMMPS 'clear'), e.g. before read_restart."""
        self.command("clear")
        self.ramp, self.halt, self.freeze = GrowthRamp(self), Halt(self), Freeze(self)
        self._accelerate()
        self._measurements = False
        self._walls = {}
        self._needs_setup = True
        self._dirty = True
