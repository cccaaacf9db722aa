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
import shutil
import sys
import time
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from ..state import PARTICLE_PROPERTIES, ContactTable, ParticleState
from .api import EngineError, LostAtomsError, NonFiniteError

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


def _one_line(exc: Exception) -> str:
    # LAMMPS raises a bare Exception carrying its message, plus a "For more information" line
    lines = [x.strip() for x in str(exc).strip().splitlines() if x.strip()]
    return "; ".join(x for x in lines if not x.startswith("For more information")) or "error"


class LammpsEngine:
    """A LAMMPS instance for one run. Use as a context manager.

    Parameters
    ----------
    run_dir : folder receiving ``log.lammps`` and ``lammps_input.lmp``; None for no files.
    comm : an mpi4py communicator for MPI runs (None: serial, or ``mpi_world()``).
    append_log : continue the log files of a resumed run.
    properties : per-atom values the engine reads and writes (default: pycrush's).
    threads : OpenMP threads per rank (> 1: LAMMPS' OPENMP package and its /omp styles, where
              they exist: gran/hertz/history and nve/sphere have them, pair granular not).
    """

    def __init__(self, run_dir: str | Path | None = None, comm=None, append_log: bool = False,
                 properties: Mapping[str, tuple[str, type]] = PARTICLE_PROPERTIES, threads: int = 1):
        lm = _import_lammps()
        self._lm = lm
        self.comm = comm
        self.rank = comm.Get_rank() if comm is not None else 0
        self.nprocs = comm.Get_size() if comm is not None else 1
        self.properties = dict(properties)
        args = ["-screen", "none", "-nocite"]
        self._input = None
        if run_dir is not None:
            run_dir = Path(run_dir)
            # -log has no append form: a resumed run opens its log with the 'log' command
            args += ["-log", "none" if append_log else str(run_dir / "log.lammps")]
            if self.rank == 0:
                self._input = open(run_dir / "lammps_input.lmp", "a" if append_log else "w")
        else:
            args += ["-log", "none"]
        kw = {"cmdargs": args}
        if comm is not None:
            kw["comm"] = comm
        self.lmp = lm.lammps(**kw)
        if run_dir is not None and append_log:
            self.lmp.command(f"log {run_dir / 'log.lammps'} append")
        self._dirty = True            # atoms/radii changed: the next run needs 'pre yes'
        self._topology_changed = False  # atoms created/deleted since the last force computation
        self._needs_setup = False     # computes defined since the last run
        self._measurements = False
        self._walls: dict[str, int] = {}
        self.step_offset = 0
        self.run_seconds = 0.0        # wall time inside LAMMPS 'run' (overhead benchmarks)
        self.run_calls = 0
        self.atom_steps = 0
        self.threads = threads
        self._accelerate()

    def _accelerate(self) -> None:
        if self.threads > 1:     # before the box, and again after 'clear'
            self.command(f"package omp {self.threads}")
            self.command("suffix omp")

    # ---------------------------------------------------------------- lifecycle
    def __enter__(self) -> "LammpsEngine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None
        if self._input is not None:
            self._input.close()
            self._input = None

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

    # ---------------------------------------------------------------- commands
    def command(self, cmd: str, where: str = "") -> None:
        if self._input is not None:
            self._input.write(cmd + "\n")
            self._input.flush()
        try:
            self.lmp.command(cmd)
        except Exception as exc:  # noqa: BLE001 - LAMMPS raises a bare Exception
            msg = _one_line(exc)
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
                if self._input is not None:
                    self._input.write(line + "\n")
                continue
            self.command(line, where=f"{path}:{n}" if path else "")

    def log_note(self, text: str) -> None:
        """A line in log.lammps (LAMMPS 'print'), e.g. a pycrush warning next to the thermo."""
        safe = text.replace('"', "'").replace("$", "").replace("\n", " ")
        self.command(f'print "{safe}" screen no')

    # ---------------------------------------------------------------- clock
    def run(self, steps: int) -> None:
        """Advance ``steps`` time steps; with 'pre yes' after any change of atoms or radii
        (with 'pre no' a grown sphere's new contacts produced no force)."""
        if steps <= 0:
            return
        self.atom_steps += self.natoms * int(steps)
        t0 = time.perf_counter()
        self.command(f"run {int(steps)} pre {'yes' if self._dirty else 'no'} post no")
        self.run_seconds += time.perf_counter() - t0
        self.run_calls += 1
        self._dirty = self._topology_changed = self._needs_setup = False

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

    @property
    def time(self) -> float:
        return float(self.lmp.get_thermo("time"))

    @property
    def natoms(self) -> int:
        return int(self.lmp.get_natoms())

    # ---------------------------------------------------------------- measurements
    def define_walls(self, codes: Mapping[str, int]) -> None:
        """Walls to measure, by name (fix ``wall_<name>``), with the contact code of each."""
        missing = [w for w in codes if not self.lmp.has_id("fix", f"wall_{w}")]
        if missing:
            raise EngineError(f"no fix wall_{missing[0]}: the wall templates must define a "
                              f"fix wall_<name> for every wall of the container ({', '.join(codes)})")
        self._walls = dict(codes)
        self._define_measurements()

    def _define_measurements(self) -> None:
        """Computes pycrush reads (ids prefixed pc_); their cost is paid only when read."""
        cmds = []
        if not self._measurements:
            cmds += ["compute pc_pair all pair/local force dx dy dz cutoff radius",
                     "compute pc_pairid all property/local patom1 patom2 cutoff radius",
                     "compute pc_ke all ke", "compute pc_erot all erotate/sphere",
                     # the largest contact force, reduced inside LAMMPS (breakage pre-screen)
                     "compute pc_fmax_pair all reduce max c_pc_pair[1] inputs local"]
        for w in self._walls:
            f = f"f_wall_{w}"
            # normal force of each contact: the wall's force projected on the normal from the
            # contact point to the centre (0 where there is no contact)
            arm = f"(x-{f}[5])", f"(y-{f}[6])", f"(z-{f}[7])"
            cmds += [f"variable pc_fn_{w} atom ({f}[2]*{arm[0]}+{f}[3]*{arm[1]}+{f}[4]*{arm[2]})"
                     f"/sqrt({arm[0]}^2+{arm[1]}^2+{arm[2]}^2+1e-300)",
                     f"compute pc_wall_{w} all reduce sum {f}[2] {f}[3] {f}[4] v_pc_fn_{w}"]
        if self._walls:
            cmds.append("compute pc_fmax_wall all reduce max " +
                        " ".join(f"v_pc_fn_{w}" for w in self._walls))
        for c in cmds:
            self.command(c)
        self._measurements = True
        self._needs_setup = True   # local computes need an initialised neighbour list

    def _ensure_setup(self) -> None:
        """Computes defined since the last run are not initialised (compute ke read
        3.8e234 J right after a reload): set up with 'run 0' first."""
        if not self._measurements:
            self._define_measurements()
        if self._needs_setup:
            self.command("run 0 post no")
            self._needs_setup = False

    def _global(self, cid: str, vector: bool = False):
        self._ensure_setup()
        lm = self._lm
        kind = lm.LMP_TYPE_VECTOR if vector else lm.LMP_TYPE_SCALAR
        out = self.lmp.numpy.extract_compute(cid, lm.LMP_STYLE_GLOBAL, kind)
        return np.array(out, float) if vector else float(out)

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy of all particles [J]."""
        return self._global("pc_ke") + self._global("pc_erot")

    def max_contact_force(self) -> float:
        """Largest normal force of any contact, particle or wall [N] (a LAMMPS-side
        reduction: one number crosses into Python, not the contact table)."""
        f = self._global("pc_fmax_pair") if self.natoms else 0.0
        if self._walls:
            f = max(f, float(np.max(self._global("pc_fmax_wall", vector=True))))
        return float(f)

    def forces(self, ids: np.ndarray) -> np.ndarray:
        """Net force on the particles ``ids`` (sorted by id) from the last step [N], (n, 3)."""
        n = self._nlocal()
        local_ids = self._atom("id", n, dtype=np.int64)
        keep = np.isin(local_ids, np.asarray(ids, np.int64))
        ids_kept, f = self._gather(local_ids[keep]), self._gather(self._atom("f", n, 3)[keep])
        return f[np.argsort(ids_kept)]

    def wall_force(self, name: str) -> np.ndarray:
        return self._global(f"pc_wall_{name}", vector=True)[:3]

    def wall_normal_force(self, name: str) -> float:
        return float(self._global(f"pc_wall_{name}", vector=True)[3])

    # ---------------------------------------------------------------- wall motion
    def _variable(self, name: str) -> float:
        return float(self.lmp.extract_variable(name))

    def _set_variable(self, name: str, value: float) -> None:
        if self._input is not None:
            self._input.write(f"# pycrush: variable {name} = {value!r}\n")
        self.lmp.set_internal_variable(name, float(value))

    def wall_position(self, name: str) -> float:
        return self._variable(f"{name}_x")

    def wall_velocity(self, name: str) -> float:
        return self._variable(f"{name}_v")

    def set_wall_velocity(self, name: str, velocity: float) -> None:
        """Continue the wall from where it is now at ``velocity`` (no position jump)."""
        x, t = self.wall_position(name), self.time
        self._set_variable(f"{name}_x0", x)
        self._set_variable(f"{name}_t0", t)
        self._set_variable(f"{name}_v", velocity)

    def wall_state(self) -> dict:
        return {w: {k: self._variable(f"{w}_{k}") for k in ("x0", "v", "t0")} for w in self._walls}

    def set_wall_state(self, state: dict) -> None:
        for w, values in state.items():
            for k, v in values.items():
                self._set_variable(f"{w}_{k}", v)

    # ---------------------------------------------------------------- gathering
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

    def _nlocal(self) -> int:
        return int(self.lmp.extract_setting("nlocal"))

    def _atom(self, name: str, n: int, width: int = 1, dtype=np.float64) -> np.ndarray:
        a = self.lmp.numpy.extract_atom(name, nelem=n) if n else None
        if a is None or n == 0:
            return np.zeros((n, width) if width > 1 else n, dtype)
        return np.array(a[:n], dtype=dtype, copy=True)

    def _fields(self, n: int) -> dict[str, np.ndarray]:
        out = dict(id=self._atom("id", n, dtype=np.int64), position=self._atom("x", n, 3),
                   velocity=self._atom("v", n, 3), omega=self._atom("omega", n, 3),
                   radius=self._atom("radius", n), mass=self._atom("rmass", n))
        for name, (lammps_name, dtype) in self.properties.items():
            out[name] = self._atom(lammps_name, n, dtype=dtype)
        return out

    def particles(self, ids: np.ndarray | None = None) -> ParticleState:
        """All particles, or those ``ids`` (gathered from the ranks that own them), by id."""
        local = self._fields(self._nlocal())
        if ids is not None:
            keep = np.isin(local["id"], np.asarray(ids, np.int64))
            local = {k: v[keep] for k, v in local.items()}
        if self.comm is not None:
            local = {k: self._gather(v) for k, v in local.items()}
        return ParticleState(**local).sorted()

    def _pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """This rank's touching pairs: (force, dx, dy, dz) and (id1, id2), compressive only."""
        lm = self._lm
        try:
            data = self.lmp.numpy.extract_compute("pc_pair", lm.LMP_STYLE_LOCAL, lm.LMP_TYPE_ARRAY)
            ids = self.lmp.numpy.extract_compute("pc_pairid", lm.LMP_STYLE_LOCAL, lm.LMP_TYPE_ARRAY)
        except Exception as exc:  # noqa: BLE001 - LAMMPS' bare Exception
            raise EngineError(f"LAMMPS: {_one_line(exc)} (reading contacts)") from None
        if data is None or ids is None or len(data) == 0:
            return np.zeros((0, 4)), np.zeros((0, 2), np.int64)
        data, ids = np.array(data, copy=True), np.array(ids, dtype=np.int64, copy=True)
        keep = data[:, 0] > 0.0
        return data[keep], ids[keep]

    def _wall_contacts(self, name: str) -> np.ndarray:
        """This rank's contacts with wall ``name``: rows (id, fx, fy, fz, px, py, pz)."""
        lm = self._lm
        n = self._nlocal()
        arr = self.lmp.numpy.extract_fix(f"wall_{name}", lm.LMP_STYLE_ATOM, lm.LMP_TYPE_ARRAY)
        if arr is None or n == 0:
            return np.zeros((0, 7))
        arr = np.array(arr[:n], copy=True)
        touching = arr[:, 0] > 0
        ids = self._atom("id", n, dtype=np.float64)
        return np.column_stack([ids[touching], arr[touching, 1:7]])

    def _contact_table(self, positions: ParticleState, pairs, walls) -> ContactTable:
        """Contacts from raw pair rows and wall rows; ``positions`` knows every id's centre
        and radius."""
        p = positions
        try:
            return self._contact_rows(p, pairs, walls)
        except KeyError as exc:
            raise EngineError(f"contact with an unknown particle id ({exc.args[0]})") from None

    def _contact_rows(self, p: ParticleState, pairs, walls) -> ContactTable:
        data, ids = pairs
        tables = []
        if len(data):
            fn, d = data[:, 0], data[:, 1:4]
            dist = np.linalg.norm(d, axis=1)
            n = d / dist[:, None]                              # from particle 2 to particle 1
            k1, k2 = p.rows(ids[:, 0]), p.rows(ids[:, 1])
            overlap = p.radius[k1] + p.radius[k2] - dist
            point = p.position[k1] - n * (p.radius[k1] - 0.5 * overlap)[:, None]
            tables.append(ContactTable(ids[:, 0], ids[:, 1], fn, n, point))
        for name, w in walls.items():
            if not len(w):
                continue
            pid = w[:, 0].astype(np.int64)
            force, point = w[:, 1:4], w[:, 4:7]
            arm = p.position[p.rows(pid)] - point
            n = arm / np.linalg.norm(arm, axis=1)[:, None]     # from the wall to the particle
            fn = np.einsum("ij,ij->i", force, n)
            keep = fn > 0.0
            tables.append(ContactTable(pid[keep], np.full(keep.sum(), self._walls[name], np.int64),
                                       fn[keep], n[keep], point[keep]))
        return ContactTable.concatenate(tables)

    def _refresh(self) -> None:
        """After atoms were created or deleted, LAMMPS' contact computes still hold the last
        step's table, with deleted ids: recompute the forces first. Only then - a force
        computation also advances the tangential contact history, so it is not free."""
        self._ensure_setup()
        if self._topology_changed:
            self.command("run 0 pre yes post no")
            self._dirty = self._topology_changed = False

    def contacts(self) -> ContactTable:
        """All compressive contacts, particle-particle and particle-wall (gathered)."""
        self._refresh()
        particles = self.particles()
        pairs = tuple(self._gather(a) for a in self._pairs())
        walls = {w: self._gather(self._wall_contacts(w)) for w in self._walls}
        return self._contact_table(particles, pairs, walls)

    def local_view(self) -> tuple[ParticleState, np.ndarray, ContactTable]:
        """This rank's contacts (pair partners may be ghost atoms, whose radius and
        per-atom values LAMMPS keeps here: fix pc_state has 'ghost yes'), the particles
        they involve (own and ghost, sorted by id) and the mask of the own ones."""
        self._refresh()
        nlocal = self._nlocal()
        nall = nlocal + int(self.lmp.extract_setting("nghost"))
        f = self._fields(nall)
        f["position"] = f["position"].reshape(-1, 3)
        owned = np.arange(nall) < nlocal
        order = np.argsort(f["id"], kind="stable")
        particles = ParticleState(**{k: v[order] for k, v in f.items()})
        walls = {w: self._wall_contacts(w) for w in self._walls}
        return particles, owned[order], self._contact_table(particles, self._pairs(), walls)

    # ---------------------------------------------------------------- changing atoms
    def create_particles(self, ids: np.ndarray, position: np.ndarray, radius: np.ndarray,
                         mass: np.ndarray, velocity: np.ndarray | None = None,
                         atom_type: int = 1, **values) -> None:
        """Create particles in bulk with explicit ids (every rank passes the same arrays);
        ``values``: per-atom properties (generation=..., strength=..., omega=...)."""
        ids = np.asarray(ids, np.int64)
        n = len(ids)
        if n == 0:
            return
        position = np.asarray(position, float).reshape(n, 3)
        if np.any(~np.isfinite(position)):
            raise EngineError("create_particles: non-finite position")
        before = self.natoms
        self.lmp.create_atoms(n, ids.tolist(), [atom_type] * n, position.ravel().tolist(),
                              None if velocity is None else np.asarray(velocity, float).ravel().tolist())
        if self._input is not None:
            self._input.write(f"# pycrush: created {n} particles (ids {ids.min()}..{ids.max()})\n")
        if self.natoms != before + n:
            raise EngineError(f"create_particles: asked for {n} particles, LAMMPS created "
                              f"{self.natoms - before} (positions outside the box?)")
        self.set_per_atom(ids, radius=radius, mass=mass, **values)
        self._topology_changed = True

    def set_per_atom(self, ids: np.ndarray, **values) -> None:
        """Set per-atom values of the particles ``ids`` (those owned by this rank): radius,
        mass, position, velocity, omega and the properties. A position moved across a
        sub-domain boundary is migrated at the next run's setup."""
        ids = np.asarray(ids, np.int64)
        nlocal = self._nlocal()
        local_ids = self._atom("id", nlocal, dtype=np.int64)
        local_index = np.full(len(ids), -1)
        if nlocal:
            order = np.argsort(local_ids)
            cand = order[np.clip(np.searchsorted(local_ids[order], ids), 0, nlocal - 1)]
            local_index = np.where(local_ids[cand] == ids, cand, -1)
        mine = local_index >= 0
        li = local_index[mine]
        names = dict(radius="radius", mass="rmass", position="x", velocity="v", omega="omega",
                     **{k: v[0] for k, v in self.properties.items()})
        for key, value in values.items():
            if value is None:
                continue
            if key not in names:
                raise EngineError(f"set_per_atom: unknown per-atom value {key!r}")
            if not len(li):
                continue
            arr = self.lmp.numpy.extract_atom(names[key])
            if key in ("position", "velocity", "omega"):
                arr[li] = np.asarray(value, float).reshape(len(ids), 3)[mine]
            else:
                arr[li] = np.broadcast_to(np.asarray(value), ids.shape)[mine]
        self._dirty = True

    def delete_particles(self, ids: Iterable[int]) -> None:
        ids = [int(i) for i in ids]
        if not ids:
            return
        for k in range(0, len(ids), 500):     # chunks keep each command line short
            self.command(f"group pc_delete id {' '.join(map(str, ids[k:k + 500]))}")
        self.command("delete_atoms group pc_delete compress no")
        self.command("group pc_delete delete")
        self._dirty = self._topology_changed = True

    # ---------------------------------------------------------------- files
    def write_atom_dump(self, path: str | Path, step: int) -> None:
        """One LAMMPS custom dump of every particle (id, type, x y z, radius, mass, v, omega
        and the properties by their plain names), sorted by id, in SI units, with
        ``step`` (the run's global step) as its TIMESTEP: LAMMPS' own counter restarts at
        every reload, and OVITO orders frames by it."""
        path = Path(path)
        cols = [name for name, _ in self.properties.values()]
        rename = " ".join(f"colname {lammps_name} {name}"
                          for name, (lammps_name, _) in self.properties.items())
        tmp = path.with_name(f".{path.name}.lammps")
        colnames = f" {rename}" if rename else ""
        self.command(f"write_dump all custom {tmp} id type x y z radius mass vx vy vz "
                     f"omegax omegay omegaz {' '.join(cols)} modify sort id format float %.10g"
                     f"{colnames}")
        if self.rank == 0:
            with open(tmp) as src, open(path.with_name(f".{path.name}.tmp"), "w") as dst:
                first = src.readline()
                dst.write(first)
                if first.startswith("ITEM: TIMESTEP"):
                    src.readline()
                    dst.write(f"{int(step)}\n")
                shutil.copyfileobj(src, dst)
            os.replace(path.with_name(f".{path.name}.tmp"), path)
            tmp.unlink()
        self.barrier()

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
        self._accelerate()
        self._measurements = False
        self._walls = {}
        self._needs_setup = True
        self._dirty = True
