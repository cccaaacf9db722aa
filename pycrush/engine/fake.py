"""FakeEngine: a small numpy implementation of the engine contract, for logic tests.

Good enough to test what pycrush decides (the driver's chunks and time-step landing,
checkpoints, the servo, the breakage bookkeeping, the guards) in milliseconds, without
LAMMPS; not a DEM code. Particles are frictionless spheres without rotation; contacts are
linear springs F = k delta with viscous damping on the normal relative velocity,
particle-particle and particle-wall; walls are kinematic (their position follows the
velocity pycrush sets). Integration is velocity Verlet.

Input text (rendered templates) is recorded, and the few commands whose effect a logic test
needs are understood: ``timestep``, ``velocity all set 0 0 0``, ``read_restart FILE``.

Walls are declared by geometry: ``Plane(normal=+1 or -1)`` (a plate at height z facing up
or down) or ``CylinderWall()`` (the inside of a cylinder about z); pycrush then names them
through ``define_walls`` as with LAMMPS.
"""
from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np

from ..state import PARTICLE_PROPERTIES, ParticleState
from .api import EngineError, LostAtomsError
from .fake_contacts import CylinderWall, FakeContacts, FakeSolve, Plane

__all__ = ["FakeEngine", "Plane", "CylinderWall"]


@dataclass
class _Atoms:
    id: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    omega: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mass: np.ndarray = field(default_factory=lambda: np.zeros(0))
    force: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    props: dict = field(default_factory=dict)


class FakeEngine(FakeSolve, FakeContacts):
    """Parameters
    ----------
    walls : name -> Plane | CylinderWall (positions at time 0).
    stiffness : normal spring constant k [N/m]; damping : viscous coefficient c [N s/m].
    box : half-size of the cubic simulation box [m] (a particle leaving it is lost).
    """

    def __init__(self, walls: Mapping[str, Plane | CylinderWall] | None = None,
                 stiffness: float = 1e6, damping: float = 0.0, box: float = 1.0,
                 run_dir=None, comm=None, append_log: bool = False,
                 properties=PARTICLE_PROPERTIES, threads: int = 1):
        self.rank, self.nprocs = 0, 1
        self.version = 0
        self.k, self.c, self.box = stiffness, damping, box
        self.properties = dict(properties)
        self._wall_geometry = {n: w for n, w in (walls or {}).items()}
        self._codes: dict[str, int] = {}
        self.inputs: list[str] = []
        self.run_seconds, self.run_calls, self.atom_steps = 0.0, 0, 0
        self.after_run: list = []     # callables run after every run (the driver's containment)
        self.rebalances = 0
        self._step, self._time, self._dt = 0, 0.0, 1e-7
        self._step_offset = 0
        self.a = self._empty()
        self._pair_contacts = (np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros((0, 3)))
        self._wall_contacts: dict = {}
        self._stale = True       # particles changed since the last force computation
        self._growth = {k: np.zeros(0, np.int64 if k == "ids" else float)
                        for k in ("ids", "r0", "r1", "t0", "t1")}
        self._profile = "linear"  # the growth ramps' profile (pycrush.mechanics.RAMP_PROFILES)
        self._halt: dict | None = None
        self._moving: np.ndarray | None = None   # freeze_except: the only ids that move

    def _empty(self) -> _Atoms:
        return _Atoms(props={k: np.zeros(0, dt) for k, (_, dt) in self.properties.items()})

    # ---- lifecycle and input
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        pass

    def check_styles(self) -> None:
        pass

    def check_input(self, rendered) -> list[str]:
        return []

    def commands(self, text, source: str = "") -> None:
        lines = [t for _, _, t in text.lines] if hasattr(text, "lines") else str(text).splitlines()
        for line in lines:
            words = line.split()
            if not words or words[0].startswith("#"):
                continue
            self.inputs.append(line.strip())
            if words[0] == "timestep":
                self._dt = float(words[1])
            elif words[:3] == ["velocity", "all", "set"]:
                self.a.velocity[:] = 0.0
            elif words[0] == "read_restart":
                self._read_restart(words[1])

    def log_note(self, text: str) -> None:
        self.inputs.append(f"# note: {text}")

    def quiet_log(self, quiet: bool) -> None:
        pass

    # ---- clock
    @property
    def step(self) -> int:
        return self._step + self._step_offset

    @property
    def time(self) -> float:
        return self._time

    @property
    def timestep(self) -> float:
        return self._dt

    def set_timestep(self, dt: float) -> None:
        self._dt = float(dt)

    def restart_clock(self, step: int, time: float) -> None:
        self._step, self._step_offset, self._time = 0, int(step), float(time)

    def run(self, steps: int) -> int:
        a, dt = self.a, self._dt
        ran = 0
        if self._halt is not None:       # as LAMMPS: particles in flight brought to rest
            i, j, fn, _ = self._pair_contacts
            free = np.isin(a.id, self._halt["ids"])
            free[i[fn > 0]] = free[j[fn > 0]] = False
            a.velocity[free] = 0.0
        for _ in range(int(steps)):
            self._grow()
            self._zero_frozen()
            if len(a.id):
                a.velocity += 0.5 * dt * a.force / a.mass[:, None]
                a.position += dt * a.velocity
            self._time += dt
            self._step += 1
            ran += 1
            a.force = self._forces()
            self._zero_frozen()
            self._stale = False
            if len(a.id):
                a.velocity += 0.5 * dt * a.force / a.mass[:, None]
                if np.any(np.abs(a.position) > self.box):
                    raise LostAtomsError(f"a particle escaped the container and left the "
                                         f"simulation box at step {self.step}")
            if self._halt is not None and self._step % self._halt["every"] == 0 and self._static():
                break
        self.atom_steps += len(a.id) * ran
        self.run_calls += 1
        for callback in self.after_run:
            callback()
        return ran

    # ---- particles
    @property
    def natoms(self) -> int:
        return len(self.a.id)

    def particles(self, ids=None) -> ParticleState:
        a = self.a
        rows = np.arange(len(a.id)) if ids is None else np.flatnonzero(np.isin(a.id, np.asarray(ids)))
        p = ParticleState(id=a.id[rows].copy(), position=a.position[rows].copy(),
                          velocity=a.velocity[rows].copy(), omega=a.omega[rows].copy(),
                          radius=a.radius[rows].copy(), mass=a.mass[rows].copy(),
                          **{k: v[rows].copy() for k, v in a.props.items()})
        return p.sorted()

    def create_particles(self, ids, position, radius, mass, velocity=None, atom_type: int = 1,
                         **values) -> None:
        ids = np.asarray(ids, np.int64)
        n = len(ids)
        if np.intersect1d(ids, self.a.id).size:
            raise EngineError("create_particles: an id exists already")
        a = self.a
        a.id = np.concatenate([a.id, ids])
        a.position = np.concatenate([a.position, np.asarray(position, float).reshape(n, 3)])
        v = np.zeros((n, 3)) if velocity is None else np.asarray(velocity, float).reshape(n, 3)
        a.velocity = np.concatenate([a.velocity, v])
        a.omega = np.concatenate([a.omega, np.zeros((n, 3))])
        a.force = np.concatenate([a.force, np.zeros((n, 3))])
        a.radius = np.concatenate([a.radius, np.broadcast_to(np.asarray(radius, float), (n,))])
        a.mass = np.concatenate([a.mass, np.broadcast_to(np.asarray(mass, float), (n,))])
        for k, arr in a.props.items():
            a.props[k] = np.concatenate([arr, np.zeros(n, arr.dtype)])
        self.set_per_atom(ids, **values)
        self._stale = True

    def set_per_atom(self, ids, **values) -> None:
        a = self.a
        ids = np.asarray(ids, np.int64)
        if not len(a.id):
            return
        order = np.argsort(a.id)
        rows = order[np.clip(np.searchsorted(a.id[order], ids), 0, len(order) - 1)]
        mine = a.id[rows] == ids
        rows = rows[mine]
        for key, value in values.items():
            if value is None:
                continue
            if key in ("position", "velocity", "omega"):
                getattr(a, key)[rows] = np.asarray(value, float).reshape(len(ids), 3)[mine]
            elif key in ("radius", "mass"):
                getattr(a, key)[rows] = np.broadcast_to(np.asarray(value, float), ids.shape)[mine]
            elif key in a.props:
                a.props[key][rows] = np.broadcast_to(np.asarray(value), ids.shape)[mine]
            else:
                raise EngineError(f"set_per_atom: unknown per-atom value {key!r}")

    def delete_particles(self, ids: Iterable[int]) -> None:
        keep = ~np.isin(self.a.id, np.asarray(list(ids), np.int64))
        a = self.a
        for name in ("id", "position", "velocity", "omega", "radius", "mass", "force"):
            setattr(a, name, getattr(a, name)[keep])
        a.props = {k: v[keep] for k, v in a.props.items()}
        self._stale = True

    # ---- files and communication
    def write_atom_dump(self, path, step: int) -> None:
        p = self.particles()
        cols = ["id", "type", "x", "y", "z", "radius", "mass", "vx", "vy", "vz",
                "omegax", "omegay", "omegaz", *self.properties]
        data = np.column_stack([p.id, np.ones(len(p)), p.position, p.radius, p.mass, p.velocity,
                                p.omega, *[getattr(p, k) for k in self.properties]])
        b = self.box
        with open(path, "w") as fh:
            fh.write(f"ITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ATOMS\n{len(p)}\n"
                     f"ITEM: BOX BOUNDS ff ff ff\n" + f"{-b} {b}\n" * 3 + f"ITEM: ATOMS {' '.join(cols)}\n")
            np.savetxt(fh, data, fmt="%.10g")

    def write_restart(self, path) -> None:
        with open(path, "wb") as fh:
            pickle.dump(dict(atoms=self.a, step=self.step, time=self._time, dt=self._dt), fh)

    def _read_restart(self, path) -> None:
        with open(path, "rb") as fh:
            state = pickle.load(fh)
        self.a = state["atoms"]
        self._stale = True
        self._step, self._step_offset, self._time, self._dt = state["step"], 0, state["time"], state["dt"]

    def clear(self) -> None:
        self.a = self._empty()
        self._codes = {}
        self._stale = True

    def allgather(self, obj) -> list:
        return [obj]

    def barrier(self) -> None:
        pass
