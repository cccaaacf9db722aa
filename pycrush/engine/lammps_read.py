"""Reading LAMMPS' state into numpy: particles, contacts, global measurements, dumps.

Part of :class:`pycrush.engine.lammps.LammpsEngine` (a mixin: it uses the engine's
``lmp``, ``command``, ``_gather`` and wall codes). Arrays are copies; under MPI the
gathered ones are global and sorted by id, :meth:`local_view` is one rank's.
"""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import numpy as np

from ..state import ContactTable, ParticleState
from .api import EngineError, one_line_error


# compute styles: (touching pairs, contact count per atom)
PAIRLIST_CONTACTS = ("contacts/local/pairlist", "contact/atom/pairlist")
BUILTIN_CONTACTS = ("pair/local", "contact/atom")
_WARNED: set[str] = set()


def _warn_once(message: str, rank: int) -> None:
    """One line on stderr (rank 0), once per process."""
    if message not in _WARNED and rank == 0:
        print(message, file=sys.stderr)
    _WARNED.add(message)


def _read_only(obj):
    """``obj`` (a ParticleState or ContactTable) with its arrays made read-only: a cached
    read is shared by every caller at that state, so one that changed it in place would
    change what the others read (it raises instead)."""
    for value in vars(obj).values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return obj


class LammpsReading:
    # Reads of the whole state are cached until anything may have changed it: a check of
    # the breakage, the loading's mass stabilisation and the containment guard each read
    # the particles and contacts at the same step (three reads in a row cost 16 % of a
    # tiny breaking run). Every command, per-atom write and variable change bumps
    # _version (LammpsEngine); a cached read is kept with the version it was made at.
    _version = 0

    def _cached(self, key: str, read):
        hit = self._read_cache.get(key) if hasattr(self, "_read_cache") else None
        if hit is not None and hit[0] == self._version:
            return hit[1]
        value = _read_only(read())
        self._read_cache = {k: v for k, v in getattr(self, "_read_cache", {}).items()
                            if v[0] == self._version}
        self._read_cache[key] = (self._version, value)
        return value

    def contact_styles(self) -> tuple[str, str]:
        """The compute styles of the touching pairs and of the per-atom contact count:
        pycrush's plugin ones, which read a copy of the pair style's neighbour list, or
        (``contact_reads = "builtin"``, or where the plugin cannot be built) LAMMPS' own
        pair/local + property/local and contact/atom, which build a list of their own after
        every re-neighbouring. Both give the same pairs, in the same order, to the bit
        (tests/engine/test_contact_reads.py); the plugin saves the builds
        (pycrush/engine/plugins/pair_list_contacts.cpp). Decided once per engine."""
        if getattr(self, "_contact_styles", None) is None:
            self._contact_styles = BUILTIN_CONTACTS
            if getattr(self, "contact_reads", "builtin") == "pair_list":
                try:
                    self.load_plugin(PAIRLIST_CONTACTS[0])
                    self._contact_styles = PAIRLIST_CONTACTS
                except EngineError as exc:
                    _warn_once(f"pycrush: warning: contacts are read with LAMMPS' own computes "
                               f"(the same results; docs/lammps-pitfalls.md 26): {exc}", self.rank)
        return self._contact_styles

    def pair_compute_commands(self, cid: str, group: str, columns: str) -> list[str]:
        """Commands defining compute ``cid`` over the touching pairs of ``group``, with the
        normal force in column 1 and, for ``columns="all"``, dx dy dz in 2-4 and the two ids
        in 5-6 (the plugin's one compute; LAMMPS' pair/local + property/local ``cid``id)."""
        if self.contact_styles() is PAIRLIST_CONTACTS:
            return [f"compute {cid} {group} {PAIRLIST_CONTACTS[0]}"]
        if columns == "force":
            return [f"compute {cid} {group} pair/local force cutoff radius"]
        return [f"compute {cid} {group} pair/local force dx dy dz cutoff radius",
                f"compute {cid}id {group} property/local patom1 patom2 cutoff radius"]

    def _define_measurements(self) -> None:
        """Computes pycrush reads (ids prefixed pc_); their cost is paid only when read."""
        cmds = []
        if not self._measurements:
            cmds += self.pair_compute_commands("pc_pair", "all", "all")
            cmds += ["compute pc_ke all ke", "compute pc_erot all erotate/sphere",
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
        reduction: one number crosses into Python, not the contact table; where the table
        has been read at this state already, its maximum, without evaluating the computes
        again)."""
        hit = getattr(self, "_read_cache", {}).get("contacts")
        if hit is not None and hit[0] == self._version and not self._topology_changed:
            force = hit[1].normal_force
            return float(force.max()) if len(force) else 0.0
        f = self._global("pc_fmax_pair") if self.natoms else 0.0
        if self._walls:
            f = max(f, self.freeze.walls.add_max(float(np.max(self._global("pc_fmax_wall",
                                                                           vector=True)))))
        return float(f)

    def forces(self, ids: np.ndarray) -> np.ndarray:
        """Net force on the particles ``ids`` (sorted by id) from the last step [N], (n, 3)."""
        n = self._nlocal()
        local_ids = self._atom("id", n, dtype=np.int64)
        keep = np.isin(local_ids, np.asarray(ids, np.int64))
        ids_kept, f = self._gather(local_ids[keep]), self._gather(self._atom("f", n, 3)[keep])
        return f[np.argsort(ids_kept)]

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
        """All particles, or those ``ids`` (gathered from the ranks that own them), by id.
        All of them: read-only arrays, shared by every caller until the state changes."""
        if ids is None:
            return self._cached("particles", self._read_particles)
        return self._read_particles(ids)

    def _read_particles(self, ids: np.ndarray | None = None) -> ParticleState:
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
        one = self.contact_styles() is PAIRLIST_CONTACTS
        try:
            data = self.lmp.numpy.extract_compute("pc_pair", lm.LMP_STYLE_LOCAL, lm.LMP_TYPE_ARRAY)
            ids = data if one else \
                self.lmp.numpy.extract_compute("pc_pairid", lm.LMP_STYLE_LOCAL, lm.LMP_TYPE_ARRAY)
        except Exception as exc:  # noqa: BLE001 - LAMMPS' bare Exception
            raise EngineError(f"LAMMPS: {one_line_error(exc)} (reading contacts)") from None
        if data is None or ids is None or len(data) == 0:
            return np.zeros((0, 4)), np.zeros((0, 2), np.int64)
        if one:    # ids are exact in doubles up to 2^53
            data, ids = np.array(data[:, :4], copy=True), np.array(data[:, 4:6], dtype=np.int64)
        else:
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
        touching = np.nonzero(arr[:, 0] > 0)[0]
        ids = self._atom("id", n, dtype=np.float64)
        rows = np.column_stack([ids[touching], arr[touching, 1:7]])
        # (during a region hold: the frozen particles' contacts, taken at its start)
        return self.freeze.walls.add_rows(name, rows, ids, touching)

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
        """All compressive contacts, particle-particle and particle-wall (gathered);
        read-only arrays, shared by every caller until the state changes."""
        self._refresh()
        return self._cached("contacts", self._read_contacts)

    def _read_contacts(self) -> ContactTable:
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
        nghost = int(self.lmp.extract_setting("nghost"))
        if self.nprocs == 1 and nghost == 0:
            # one rank, no ghosts: the same arrays as the global reads, so a check, the
            # hold's mass stabilisation and the loading's share one read of the contacts
            # (each read evaluates compute pair/local: 63 ms at 21,000 particles, 2 steps)
            return self.particles(), np.ones(nlocal, bool), self.contacts()
        nall = nlocal + nghost
        f = self._fields(nall)
        f["position"] = f["position"].reshape(-1, 3)
        owned = np.arange(nall) < nlocal
        order = np.argsort(f["id"], kind="stable")
        particles = ParticleState(**{k: v[order] for k, v in f.items()})
        walls = {w: self._wall_contacts(w) for w in self._walls}
        return particles, owned[order], self._contact_table(particles, self._pairs(), walls)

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

