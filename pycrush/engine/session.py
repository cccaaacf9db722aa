"""LammpsSession: one LAMMPS instance, driven in chunks, seen through numpy arrays.

This module is the boundary to LAMMPS: nothing else in pycrush imports ``lammps``.
Every command sent is also appended to ``lammps_input.lmp`` in the run folder, so the
user sees exactly what LAMMPS ran; LAMMPS' own log goes to ``log.lammps`` there.

Arrays returned by the query methods are *global* (gathered over MPI ranks) copies,
sorted by atom id, so callers never see per-rank views into LAMMPS memory.
"""
from __future__ import annotations

import ctypes
import os
import sys
import time
from pathlib import Path
from typing import Iterable

import numpy as np

from ..state import WALL_CODES, ContactTable, ParticleState

WALL_FIXES = {"bottom": "pc_wall_bottom", "top": "pc_wall_top", "side": "pc_wall_side"}
REQUIRED_STYLES = [("pair", "granular"), ("fix", "wall/gran/region"), ("fix", "property/atom"),
                   ("compute", "pair/local"), ("compute", "property/local"), ("fix", "nve/sphere")]


class EngineError(RuntimeError):
    """LAMMPS refused a command or the simulation failed (message from LAMMPS)."""


class LostAtomsError(EngineError):
    """A particle left the simulation box (escaped the walls)."""


class NonFiniteError(EngineError):
    """LAMMPS found NaN or infinite coordinates (the integration blew up)."""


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
    """The mpich wheel puts libmpi.so.12 in <venv>/lib, off the loader path (docs/lammps-pitfalls.md)."""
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


class LammpsSession:
    """A LAMMPS instance for one run. Use as a context manager.

    Parameters
    ----------
    run_dir : folder receiving ``log.lammps`` and ``lammps_input.lmp``; None for no files.
    comm : an mpi4py communicator for MPI runs (None: serial, or ``mpi_world()``).
    """

    def __init__(self, run_dir: str | Path | None = None, comm=None, append_log: bool = False):
        lm = _import_lammps()
        self._lm = lm
        self.comm = comm
        self.rank = comm.Get_rank() if comm is not None else 0
        self.nprocs = comm.Get_size() if comm is not None else 1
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
        self._dirty = True  # atoms/radii changed since the last run: the next run needs 'pre yes'
        self.step_offset = 0
        self.run_seconds = 0.0   # wall time spent inside LAMMPS 'run' (for overhead benchmarks)
        self.run_calls = 0
        self._computes_defined = False

    # ---------------------------------------------------------------- lifecycle
    def __enter__(self) -> "LammpsSession":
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

    # ---------------------------------------------------------------- commands
    def command(self, cmd: str) -> None:
        if self._input is not None:
            self._input.write(cmd + "\n")
            self._input.flush()
        try:
            self.lmp.command(cmd)
        except Exception as exc:  # LAMMPS raises a bare Exception carrying its message
            # one line: LAMMPS appends a "For more information see ..." line
            lines = [x.strip() for x in str(exc).strip().splitlines() if x.strip()]
            msg = "; ".join(x for x in lines if not x.startswith("For more information")) or "error"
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
            raise EngineError(f"LAMMPS: {msg} (command: {cmd.strip()[:200]})") from None

    def log_note(self, text: str) -> None:
        """A line in log.lammps (LAMMPS 'print'), e.g. a pycrush warning next to the thermo output."""
        safe = text.replace('"', "'").replace("$", "").replace("\n", " ")
        self.command(f'print "{safe}" screen no')

    def commands(self, text: str) -> None:
        """Send a multi-line input text; comments and blank lines only go to the input file."""
        for line in text.splitlines():
            stripped = line.strip()
            if not stripped or stripped.startswith("#"):
                if self._input is not None:
                    self._input.write(line + "\n")
                continue
            self.command(line)

    def run(self, steps: int, pre: bool | None = None) -> None:
        """Advance ``steps`` time steps. ``pre`` defaults to yes after any change of atoms or
        radii (with ``pre no`` a grown sphere's new contacts produced no force: docs/lammps-pitfalls.md)."""
        if steps <= 0:
            return
        if pre is None:
            pre = self._dirty
        t0 = time.perf_counter()
        self.command(f"run {int(steps)} pre {'yes' if pre else 'no'} post no")
        self.run_seconds += time.perf_counter() - t0
        self.run_calls += 1
        self._dirty = False
        self._topology_changed = False
        self._needs_setup = False

    def set_variable(self, name: str, value: float) -> None:
        """Change an internal-style LAMMPS variable (no command echo needed: exact value)."""
        if self._input is not None:
            self._input.write(f"# pycrush: variable {name} = {value!r}\n")
        self.lmp.set_internal_variable(name, float(value))

    def set_timestep(self, dt: float) -> None:
        self.command(f"timestep {dt!r}")

    # ---------------------------------------------------------------- scalars
    @property
    def step(self) -> int:
        """Time steps since the run began (LAMMPS' counter plus the offset of a reload)."""
        return int(self.lmp.get_thermo("step")) + self.step_offset

    def restart_clock(self, step: int, time: float) -> None:
        """After read_restart: LAMMPS' counter to 0 (time kept), pycrush's step to ``step``.

        A moving region derives its velocity from its previous displacement, which LAMMPS
        leaves unset in a re-created region except at step 0; without this the first step
        after a reload saw an arbitrary wall velocity (lost atoms, non-reproducible runs).
        """
        self.command(f"reset_timestep 0 time {time!r}")
        self.step_offset = int(step)

    @property
    def time(self) -> float:
        return float(self.lmp.get_thermo("time"))

    @property
    def natoms(self) -> int:
        return int(self.lmp.get_natoms())

    def variable(self, name: str) -> float:
        return float(self.lmp.extract_variable(name))

    def define_measurements(self) -> None:
        """Computes pycrush reads (IDs prefixed pc_). Their cost is paid only when read."""
        if self._computes_defined:
            return
        # walls are optional (e.g. a test of two free spheres); those defined are measured
        self._walls = {w: f for w, f in WALL_FIXES.items() if self.lmp.has_id("fix", f)}
        cmds = ["compute pc_pair all pair/local force dx dy dz cutoff radius",
                "compute pc_pairid all property/local patom1 patom2 cutoff radius",
                "compute pc_ke all ke",
                "compute pc_erot all erotate/sphere"]
        cmds += [f"compute pc_fz_{w} all reduce sum f_{self._walls[w]}[4]"
                 for w in ("top", "bottom") if w in self._walls]
        # the largest contact force, reduced inside LAMMPS (the breakage pre-screen):
        # pair normal forces, and the magnitude of each wall's force on a particle
        cmds.append("compute pc_fmax_pair all reduce max c_pc_pair[1] inputs local")
        for w, fix in self._walls.items():
            cmds.append(f"variable pc_fn_{w} atom sqrt(f_{fix}[2]^2+f_{fix}[3]^2+f_{fix}[4]^2)")
        if self._walls:
            cmds.append("compute pc_fmax_wall all reduce max " +
                        " ".join(f"v_pc_fn_{w}" for w in self._walls))
        for c in cmds:
            self.command(c)
        self._computes_defined = True
        self._needs_setup = True  # local computes need an initialised neighbour list

    def _ensure_setup(self) -> None:
        """Computes defined since the last run are not initialised (compute ke's prefactor is
        set in init(): it read 3.8e234 J right after a reload): set up with 'run 0' first."""
        self.define_measurements()
        if getattr(self, "_needs_setup", False):
            self.command("run 0 post no")
            self._needs_setup = False

    def _global_scalar(self, cid: str) -> float:
        self._ensure_setup()
        lm = self._lm
        return float(self.lmp.numpy.extract_compute(cid, lm.LMP_STYLE_GLOBAL, lm.LMP_TYPE_SCALAR))

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy of all particles [J]."""
        return self._global_scalar("pc_ke") + self._global_scalar("pc_erot")

    def max_contact_force(self) -> float:
        """Largest normal force of any contact, particle or wall [N] (a global LAMMPS reduction:
        one number crosses into Python, not the contact table). Wall forces are the magnitude
        of the wall's force vector, an upper bound of its normal part (equal on smooth walls)."""
        self._ensure_setup()
        lm = self._lm
        f = self._global_scalar("pc_fmax_pair") if self.natoms else 0.0
        if self._walls:
            v = self.lmp.numpy.extract_compute("pc_fmax_wall", lm.LMP_STYLE_GLOBAL, lm.LMP_TYPE_VECTOR)
            f = max(f, float(np.max(v)))
        return float(f)

    def plate_forces(self) -> tuple[float, float]:
        """Compressive vertical force on (bottom, top) plate [N], from the last step."""
        f_bottom = self._global_scalar("pc_fz_bottom")   # wall pushes particles up: > 0
        f_top = -self._global_scalar("pc_fz_top")       # wall pushes particles down
        return f_bottom, f_top

    # ---------------------------------------------------------------- gathering
    def _gather(self, arr: np.ndarray) -> np.ndarray:
        if self.comm is None:
            return arr
        parts = self.comm.allgather(arr)
        return np.concatenate(parts) if parts else arr

    def _nlocal(self) -> int:
        return int(self.lmp.extract_setting("nlocal"))

    def _atom(self, name: str, n: int, width: int = 1, dtype=np.float64) -> np.ndarray:
        a = self.lmp.numpy.extract_atom(name)
        if a is None or n == 0:
            return np.zeros((n, width) if width > 1 else n, dtype)
        return np.array(a[:n], dtype=dtype, copy=True)

    def _lookup(self, ids_sorted_order, ids_table: np.ndarray, wanted: np.ndarray) -> np.ndarray:
        """Row in ``ids_table`` of every id in ``wanted`` (-1 if absent), vectorised."""
        order = ids_sorted_order
        pos = np.searchsorted(ids_table[order], wanted)
        pos = np.clip(pos, 0, max(len(order) - 1, 0))
        if len(order) == 0:
            return np.full(len(wanted), -1, np.int64)
        rows = order[pos]
        return np.where(ids_table[rows] == wanted, rows, -1)

    def particles(self) -> ParticleState:
        """All particles (gathered, sorted by id)."""
        n = self._nlocal()
        local = ParticleState(
            id=self._atom("id", n, dtype=np.int64),
            position=self._atom("x", n, 3), velocity=self._atom("v", n, 3),
            omega=self._atom("omega", n, 3), radius=self._atom("radius", n),
            mass=self._atom("rmass", n),
            generation=self._atom("i_generation", n, dtype=np.int64),
            parent=self._atom("i_parent", n, dtype=np.int64),
            strength=self._atom("d_strength", n),
            growing=self._atom("i_growing", n, dtype=np.int64),
        )
        if self.comm is None:
            return local.sorted()
        return ParticleState(**{k: self._gather(v) for k, v in local.__dict__.items()}).sorted()

    def _local_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        lm = self._lm
        try:
            data = self.lmp.numpy.extract_compute("pc_pair", lm.LMP_STYLE_LOCAL, lm.LMP_TYPE_ARRAY)
            ids = self.lmp.numpy.extract_compute("pc_pairid", lm.LMP_STYLE_LOCAL, lm.LMP_TYPE_ARRAY)
        except Exception as exc:  # noqa: BLE001 - LAMMPS' bare Exception
            raise EngineError(f"LAMMPS: {str(exc).strip()} (reading contacts)") from None
        if data is None or ids is None or len(data) == 0:
            return np.zeros((0, 4)), np.zeros((0, 2), np.int64)
        return np.array(data, copy=True), np.array(ids, dtype=np.int64, copy=True)

    def _local_wall(self, fix_id: str) -> np.ndarray:
        lm = self._lm
        n = self._nlocal()
        arr = self.lmp.numpy.extract_fix(fix_id, lm.LMP_STYLE_ATOM, lm.LMP_TYPE_ARRAY)
        if arr is None or n == 0:
            return np.zeros((0, 8))
        arr = np.array(arr[:n], copy=True)
        ids = self._atom("id", n, dtype=np.float64)
        touching = arr[:, 0] > 0
        # replace column 0 (flag) by the particle id for gathering
        return np.column_stack([ids[touching], arr[touching, 1:]])

    def contacts(self, particles: ParticleState | None = None, refresh: bool = True) -> ContactTable:
        """All compressive contacts, particle-particle and particle-wall (gathered).

        Reads the state of the last completed step. ``refresh``: if particles were created or
        deleted since, first recompute the forces ('run 0'): LAMMPS' contact computes would
        otherwise return the last step's table, with deleted ids (seen when a snapshot fell
        right after a breakage). Only then: a force computation also advances the tangential
        contact history, so a 'run 0' is not free (radius changes keep the last step's table,
        whose ids are all valid). ``refresh=False`` reads the last step as it is.
        """
        self._ensure_setup()
        if refresh and getattr(self, "_topology_changed", False):
            self.command("run 0 pre yes post no")
            self._dirty = False
            self._topology_changed = False
            particles = None
        if particles is None:
            particles = self.particles()
        data, ids = self._local_pairs()
        data, ids = self._gather(data), self._gather(ids)
        # particles.id is sorted: rows by binary search
        def rows(ids):
            k = np.searchsorted(particles.id, ids)
            if np.any(k >= len(particles.id)) or np.any(particles.id[np.minimum(k, len(particles.id) - 1)] != ids):
                raise EngineError("contact with an unknown particle id")
            return k
        tables = []
        if len(data):
            fn, d = data[:, 0], data[:, 1:4]
            keep = fn > 0.0
            fn, d, ids = fn[keep], d[keep], ids[keep]
            dist = np.linalg.norm(d, axis=1)
            n = d / dist[:, None]                              # from particle 2 to particle 1
            k1, k2 = rows(ids[:, 0]), rows(ids[:, 1])
            r1, r2 = particles.radius[k1], particles.radius[k2]
            overlap = r1 + r2 - dist
            point = particles.position[k1] - n * (r1 - 0.5 * overlap)[:, None]
            tables.append(ContactTable(ids[:, 0], ids[:, 1], fn, n, point))
        for wall, fix_id in self._walls.items():
            w = self._gather(self._local_wall(fix_id))
            if not len(w):
                continue
            pid = w[:, 0].astype(np.int64)
            force, point = w[:, 1:4], w[:, 4:7]
            k = rows(pid)
            arm = particles.position[k] - point
            n = arm / np.linalg.norm(arm, axis=1)[:, None]      # from wall to particle
            fn = np.einsum("ij,ij->i", force, n)
            keep = fn > 0.0
            tables.append(ContactTable(pid[keep], np.full(keep.sum(), WALL_CODES[wall], np.int64),
                                       fn[keep], n[keep], point[keep]))
        return ContactTable.concatenate(tables)

    def allgather(self, obj):
        """Every rank's ``obj`` as a list (a one-element list in serial runs)."""
        return [obj] if self.comm is None else self.comm.allgather(obj)

    def particles_by_id(self, ids: np.ndarray) -> ParticleState:
        """The particles ``ids`` (gathered from the ranks that own them), sorted by id."""
        ids = np.asarray(ids, np.int64)
        n = self._nlocal()
        local_ids = self._atom("id", n, dtype=np.int64)
        keep = np.isin(local_ids, ids)
        fields = dict(id=("id", 1, np.int64), position=("x", 3, float), velocity=("v", 3, float),
                      omega=("omega", 3, float), radius=("radius", 1, float),
                      mass=("rmass", 1, float), generation=("i_generation", 1, np.int64),
                      parent=("i_parent", 1, np.int64), strength=("d_strength", 1, float),
                      growing=("i_growing", 1, np.int64))
        local = {k: self._atom(name, n, w, dt)[keep] for k, (name, w, dt) in fields.items()}
        if self.comm is not None:
            local = {k: self._gather(v) for k, v in local.items()}
        return ParticleState(**local).sorted()

    def local_contact_ends(self) -> dict[str, np.ndarray]:
        """This rank's contact ends for the breakage criterion (no communication).

        One row per (particle, contact): a pair contact gives two rows (one per particle),
        a wall contact one. Partners may be ghost atoms, whose radius, strength and growing
        flag LAMMPS keeps on this rank (fix pc_state has 'ghost yes').
        Keys: pid, other (id or wall code), force [N], r_particle, r_other [m], strength [Pa],
        growing, local (pid is owned by this rank, not a ghost: sum over ranks with it).
        """
        self._ensure_setup()
        nlocal = self._nlocal()
        nall = nlocal + int(self.lmp.extract_setting("nghost"))
        def per_atom(name, dtype=float):
            a = self.lmp.numpy.extract_atom(name, nelem=nall)
            return np.zeros(0, dtype) if a is None else np.asarray(a[:nall], dtype)
        ids_all = per_atom("id", np.int64)
        order = np.argsort(ids_all)
        radius, strength = per_atom("radius"), per_atom("d_strength")
        growing = per_atom("i_growing", np.int64)
        data, pids = self._local_pairs()
        parts = []
        if len(data):
            fn = data[:, 0]
            keep = fn > 0.0
            fn, pids = fn[keep], pids[keep]
            k1 = self._lookup(order, ids_all, pids[:, 0])
            k2 = self._lookup(order, ids_all, pids[:, 1])
            for a, b, ka, kb in ((pids[:, 0], pids[:, 1], k1, k2), (pids[:, 1], pids[:, 0], k2, k1)):
                parts.append(dict(pid=a, other=b, force=fn, r_particle=radius[ka],
                                  r_other=radius[kb], strength=strength[ka], growing=growing[ka],
                                  local=(ka >= 0) & (ka < nlocal)))
        x = per_atom("x").reshape(-1, 3) if nall else np.zeros((0, 3))
        for wall, fix_id in self._walls.items():
            w = self._local_wall(fix_id)
            if not len(w):
                continue
            pid = w[:, 0].astype(np.int64)
            k = self._lookup(order, ids_all, pid)
            arm = x[k] - w[:, 4:7]
            fn = np.einsum("ij,ij->i", w[:, 1:4], arm / np.linalg.norm(arm, axis=1)[:, None])
            keep = fn > 0
            parts.append(dict(pid=pid[keep], other=np.full(keep.sum(), WALL_CODES[wall], np.int64),
                              force=fn[keep], r_particle=radius[k][keep],
                              r_other=np.zeros(keep.sum()), strength=strength[k][keep],
                              growing=growing[k][keep], local=np.ones(keep.sum(), bool)))
        keys = ("pid", "other", "force", "r_particle", "r_other", "strength", "growing", "local")
        kinds = dict(pid=np.int64, other=np.int64, growing=np.int64, local=bool)
        if not parts:
            return {k: np.zeros(0, kinds.get(k, float)) for k in keys}
        return {k: np.concatenate([p[k] for p in parts]) for k in keys}

    # ---------------------------------------------------------------- changing atoms
    def create_particles(self, ids: np.ndarray, position: np.ndarray, radius: np.ndarray,
                         mass: np.ndarray, velocity: np.ndarray | None = None,
                         generation: np.ndarray | None = None, parent: np.ndarray | None = None,
                         strength: np.ndarray | None = None, growing: np.ndarray | None = None,
                         atom_type: int = 1) -> None:
        """Create particles in bulk with explicit ids (every rank passes the same arrays)."""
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
        self.set_per_atom(ids, radius=radius, mass=mass, generation=generation, parent=parent,
                          strength=strength, growing=growing)
        self._topology_changed = True

    def set_per_atom(self, ids: np.ndarray, radius=None, mass=None, generation=None,
                     parent=None, strength=None, growing=None, omega=None, velocity=None,
                     position=None) -> None:
        """Set per-atom values of the particles ``ids`` (those owned by this rank).

        A position moved across a sub-domain boundary is migrated at the next run's setup."""
        ids = np.asarray(ids, np.int64)
        nlocal = self._nlocal()
        local_ids = self._atom("id", nlocal, dtype=np.int64)
        local_index = self._lookup(np.argsort(local_ids), local_ids, ids)
        mine = local_index >= 0
        li = local_index[mine]
        for name, values in (("radius", radius), ("rmass", mass), ("i_generation", generation),
                             ("i_parent", parent), ("d_strength", strength), ("i_growing", growing)):
            if values is None:
                continue
            values = np.broadcast_to(np.asarray(values), ids.shape)[mine]
            if len(li):
                arr = self.lmp.numpy.extract_atom(name)
                arr[li] = values
        for name, values in (("omega", omega), ("v", velocity), ("x", position)):
            if values is not None and len(li):
                arr = self.lmp.numpy.extract_atom(name)
                arr[li] = np.asarray(values, float).reshape(len(ids), 3)[mine]
        self._dirty = True

    def delete_particles(self, ids: Iterable[int]) -> None:
        ids = [int(i) for i in ids]
        if not ids:
            return
        # chunks keep each command line short
        for k in range(0, len(ids), 500):
            part = " ".join(map(str, ids[k:k + 500]))
            self.command(f"group pc_delete id {part}")
        self.command("delete_atoms group pc_delete compress no")
        self.command("group pc_delete delete")
        self._dirty = True
        self._topology_changed = True

    def zero_velocities(self) -> None:
        self.command("velocity all set 0.0 0.0 0.0")
        self.command("set group all omega 0.0 0.0 0.0")

    def write_atom_dump(self, path: str | Path) -> None:
        """One LAMMPS custom dump of every particle (id, type, x y z, radius, mass, v, omega,
        generation, parent, strength, growing), sorted by id, in SI units."""
        self.command(f"write_dump all custom {path} id type x y z radius mass vx vy vz "
                     f"omegax omegay omegaz i_generation i_parent d_strength i_growing "
                     f"modify sort id format float %.10g")

    def write_restart(self, path: str | Path) -> None:
        # A full setup first: on 2 ranks a restart written straight after a chunk carried
        # inconsistent contact history, and the run blew up about 30k steps later (KE x 1e6),
        # whether it continued in memory or from the file. write_restart also migrates atoms
        # (exchange, borders), so the neighbour lists are stale afterwards: set up again.
        self.command("run 0 pre yes post no")
        self.command(f"write_restart {path}")
        self._dirty = True

    def clear(self) -> None:
        """Delete all atoms and settings (LAMMPS 'clear'), e.g. before read_restart."""
        self.command("clear")
        self._computes_defined = False
        self._needs_setup = True
        self._dirty = True
