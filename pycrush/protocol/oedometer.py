"""The oedometer test: prepare (radius expansion) -> consolidate (servo) -> compress (1D).

The driver owns decisions (servo speeds, snapshot schedule, when to call the breakage hook);
LAMMPS owns the mechanics. All LAMMPS access goes through a session object made by
``session_factory`` (default :class:`pycrush.engine.LammpsSession`), so tests may inject
another one.

"Isotropic" consolidation is impossible in a rigid cylinder: the side wall cannot move, so
pycrush consolidates one-dimensionally (K0 conditions): both plates are servo-controlled to
the target vertical stress while the side wall stays rigid; the radial stress that results
is reported (its ratio to the vertical stress is K0).
"""
from __future__ import annotations

import json
import math
import sys
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from .. import __version__
from ..config import Config, to_toml
from ..io.atomic import write_text
from ..io.contacts import write_contacts
from ..io.store import write_results
from ..mechanics import (cylinder_volume, hertz_elastic_energy, hertz_history_coefficients,
                         rayleigh_timestep, sphere_volume, void_ratio)
from ..progress import Progress
from ..state import WALL_SIDE, ContactTable, ParticleState
from ..templates import render
from .packing import place_in_cylinder, sample_diameters


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    raise TypeError(f"cannot store {type(obj)} in a checkpoint")


class CheckpointError(ValueError):
    """No usable checkpoint where one was asked for."""


def read_checkpoint(folder: str | Path) -> dict:
    path = Path(folder) / "checkpoint.json"
    if not path.is_file():
        raise CheckpointError(f"{folder}: no checkpoint.json (nothing to resume or compress from)")
    state = json.loads(path.read_text())
    if not (Path(folder) / state["restart"]).is_file():
        raise CheckpointError(f"{folder}: checkpoint restart file {state['restart']} is missing")
    return state

STAGES = ("prepare", "consolidate", "compress")

SNAPSHOT_UNITS = {
    "index": "", "step": "", "time": "s", "displacement": "m", "strain": "",
    "height": "m", "stress_top": "Pa", "stress_bottom": "Pa", "stress_vertical": "Pa",
    "stress_side": "Pa", "void_ratio": "", "particles": "", "kinetic_energy": "J",
    "timestep": "s", "wall_time": "s", "mass_total": "kg", "events": "",
}


class BreakageHook(Protocol):
    """What the compression loop calls between chunks (see pycrush.breakage)."""

    def setup(self, test: "OedometerTest") -> None: ...

    def chunk_steps(self) -> int: ...

    def after_chunk(self, test: "OedometerTest", steps: int) -> int: ...

    def radius_min(self, test: "OedometerTest") -> float: ...

    def tables(self) -> dict[str, dict[str, np.ndarray]]: ...


class RunFailed(RuntimeError):
    """The simulation went wrong physically (NaN, blow-up) - the files so far are kept."""


@dataclass
class StageReport:
    values: dict = field(default_factory=dict)


class OedometerTest:
    """One run of the oedometer test in ``run_dir``.

    Parameters
    ----------
    cfg : validated configuration.
    run_dir : the run folder (created by the caller; must exist).
    session_factory : ``f(run_dir, comm) -> session``.
    breakage : an object with ``setup``, ``after_chunk`` and ``tables`` (None: no breakage).
    """

    def __init__(self, cfg: Config, run_dir: str | Path, session_factory: Callable | None = None,
                 breakage: BreakageHook | None = None, comm=None, progress: bool = True):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.comm = comm
        self.rank = comm.Get_rank() if comm is not None else 0
        self.progress_enabled = progress and self.rank == 0
        if session_factory is None:
            from ..engine import LammpsSession
            session_factory = LammpsSession
        self._factory = session_factory
        if breakage is None and cfg.breakage.enabled:
            from ..breakage.controller import BreakageController
            breakage = BreakageController(cfg)   # a bad pattern file fails here, before any file
        self.breakage = breakage
        self.session = None
        self.stage_reports: dict[str, dict] = {}
        self.warnings: list[str] = []
        self.snapshots: list[dict] = []
        self.events_total = 0
        self.rng = np.random.default_rng(cfg.run.seed)
        self.t_start = wallclock.monotonic()
        s = cfg.specimen
        self.area = math.pi * s.radius ** 2
        self.dt = None
        self.z_bottom0 = 0.0
        self.z_top0 = s.height
        self.mass_initial = None
        self.atom_steps = 0
        self._elapsed_before = 0.0

    # ------------------------------------------------------------------ helpers
    @property
    def is_root(self) -> bool:
        return self.rank == 0

    def template_values(self) -> dict:
        """Values of walls.lmp (plates at their initial heights)."""
        s = self.cfg.specimen
        return dict(cylinder_radius=s.radius, zbot0=0.0, ztop0=s.height)

    def contact_law(self, friction: float) -> tuple[list[str], dict, list[str], dict]:
        """Templates and values of the particle and wall contact law ([numerics].contact_law)."""
        m, s = self.cfg.material, self.cfg.specimen
        if self.cfg.numerics.contact_law == "hertz/material":
            values = dict(youngs_modulus=m.youngs_modulus, poisson_ratio=m.poisson_ratio,
                          restitution=m.restitution)
            return ["contact"], dict(values, friction=friction), ["wall_contact"], \
                dict(values, wall_friction=m.wall_friction)
        # damping matched to Tsuji's at the mean grain's contact force at the consolidation
        # stress, F = sigma d^2 (mechanics.hertz_history_coefficients says why one overlap)
        d = 0.5 * (s.d_min + s.d_max)
        args = (m.shear_modulus, m.poisson_ratio, m.restitution, self.cfg.simulation_density, d,
                self.cfg.consolidation.stress * d * d)
        pair = hertz_history_coefficients(*args)
        wall = hertz_history_coefficients(*args, wall=True)
        pair = {k: pair[k] for k in ("kn", "kt", "gamma_n", "gamma_t")}
        return ["contact_history"], dict(pair, friction=friction), ["wall_contact_history"], \
            dict(kn=wall["kn"], kt=wall["kt"], wall_gamma_n=wall["gamma_n"],
                 wall_gamma_t=wall["gamma_t"], wall_friction=m.wall_friction)

    def apply_accelerator(self) -> None:
        """OpenMP threads ([numerics].omp_threads > 1): LAMMPS' OPENMP package, /omp styles
        where they exist (gran/hertz/history, nve/sphere; pair granular has none)."""
        threads = self.cfg.numerics.omp_threads
        if threads > 1:
            self.session.command(f"package omp {threads}")
            self.session.command("suffix omp")

    def _render(self, names: list[str], values: dict) -> str:
        return render(names, values, self.cfg.run.templates or None)

    def apply_templates(self, stage: str) -> None:
        """Render and send the templates of ``stage`` (system, prepare, consolidate, compress)."""
        names, values = self._stage_templates()[stage]
        self.session.commands(self._render(names, values))

    def render_all(self) -> dict[str, str]:
        """Render every template with this config (used to validate before a run starts)."""
        out = {}
        for stage, (names, values) in self._stage_templates().items():
            out[stage] = self._render(names, values)
        return out

    def _stage_templates(self) -> dict[str, tuple[list[str], dict]]:
        s, m, n = self.cfg.specimen, self.cfg.material, self.cfg.numerics
        dt = self.timestep_for(s.d_min / 2 * s.growth_start_fraction)
        margin = s.d_max
        skin = n.neighbor_skin_fraction * s.d_min
        grow_t, grow_v, wall_t, wall_v = self.contact_law(s.friction_during_growth)
        load_t, load_v, _, _ = self.contact_law(m.friction)
        return {
            "system": (["system", "state", "walls", *wall_t, "integrate"],
                       dict(box_xy=s.radius + margin, box_zlo=-margin,
                            box_zhi=1.6 * s.height + margin, neighbor_skin=skin,
                            timestep=dt, thermo_every=n.thermo_every,
                            **self.template_values(), **wall_v)),
            "prepare": ([*grow_t, "specimen"], dict(grow_v, density=self.cfg.simulation_density)),
            "consolidate": ([*load_t, "consolidate"], load_v),
            "compress": (["compress"], dict(thermo_every=n.thermo_every)),
            "reload": (["restart", "state", *load_t, "walls", *wall_t, "integrate", "compress"],
                       dict(load_v, restart_file="checkpoint.restart", neighbor_skin=skin,
                            timestep=dt, thermo_every=n.thermo_every, **self.template_values(),
                            **wall_v)),
        }

    def timestep_for(self, radius_min: float) -> float:
        m = self.cfg.material
        return float(self.cfg.numerics.timestep_safety *
                     rayleigh_timestep(radius_min, self.cfg.simulation_density, m.shear_modulus,
                                     m.poisson_ratio))

    def plate_z(self, which: str) -> float:
        return self.session.variable("pc_zbot" if which == "bottom" else "pc_ztop")

    def set_plate_velocity(self, which: str, velocity: float) -> None:
        """Continue the plate from where it is now at ``velocity`` [m/s] (no position jump)."""
        key = "bot" if which == "bottom" else "top"
        z = self.plate_z(which)
        t = self.session.time
        self.session.set_variable(f"pc_z{key}0", z)
        self.session.set_variable(f"pc_t{key}", t)
        self.session.set_variable(f"pc_v{key}", velocity)

    def height(self) -> float:
        return self.plate_z("top") - self.plate_z("bottom")

    def plate_stresses(self) -> tuple[float, float]:
        fb, ft = self.session.plate_forces()
        return fb / self.area, ft / self.area

    def set_timestep(self, dt: float) -> None:
        if self.dt is None or abs(dt - self.dt) > 1e-12 * dt:
            self.session.set_timestep(dt)
            self.dt = dt

    def warn(self, message: str) -> None:
        """A warning: on stderr, in log.lammps and in summary.json (the run goes on)."""
        self.warnings.append(message)
        if self.is_root:
            print(f"\npycrush: warning: {message}", file=sys.stderr)
        self.session.log_note(f"pycrush warning: {message}")

    def _check_finite(self, stage: str, *values: float) -> None:
        if not all(math.isfinite(v) for v in values):
            raise RunFailed(f"{stage}: NaN or infinite stress/energy (numerical blow-up); "
                            f"reduce [numerics].timestep_safety or the plate speed")

    # ------------------------------------------------------------------ run
    def run(self, stop_after: str | None = None, start_from: str | Path | None = None) -> dict:
        """Run the stages up to ``stop_after`` (default: all). Returns the summary dict.

        ``start_from``: a folder with a checkpoint (``checkpoint.json``): a run folder to
        resume, or a specimen folder whose consolidated state this run compresses.
        """
        if stop_after is not None and stop_after not in STAGES:
            raise ValueError(f"stop_after must be one of {STAGES}")
        self.render_all()  # template errors surface before any file is written
        state = read_checkpoint(start_from) if start_from is not None else None
        resuming = state is not None and Path(start_from).resolve() == self.run_dir.resolve()
        if self.is_root:
            if not resuming:
                write_text(self.run_dir / "config.toml", to_toml(self.cfg))
            (self.run_dir / "snapshots").mkdir(exist_ok=True)
        with self._factory(self.run_dir, self.comm, append_log=resuming) as session:
            self.session = session
            session.check_styles()
            self.lammps_version = session.version
            try:
                self.apply_accelerator()
                if state is None:
                    names, values = self._stage_templates()["system"]
                    session.commands(self._render(names, values))
                    self.dt = values["timestep"]
                    session.define_measurements()
                    stages = STAGES
                else:
                    self.restore(state, Path(start_from))
                    stages = ("compress",)
                for stage in stages:
                    if stage == "compress" and state is not None and state["stage"] == "compress":
                        self.compress(resume=state)
                    else:
                        getattr(self, stage)()
                    self.write_results()
                    if stage == "consolidate":
                        self.checkpoint("consolidate")
                    if stage == stop_after:
                        break
            finally:
                self.write_results()
                self.session = None
        return self.summary()

    # ------------------------------------------------------------------ checkpoints
    PLATE_VARIABLES = ("pc_zbot0", "pc_vbot", "pc_tbot", "pc_ztop0", "pc_vtop", "pc_ttop")

    def checkpoint(self, stage: str, next_target: int = 0) -> None:
        """Write a restart file and the pycrush state, then continue from that very state.

        Continuing from the reloaded restart (not from the in-memory state) makes an
        uninterrupted run follow exactly the path of a run resumed from this checkpoint.
        """
        session = self.session
        tag = f"{stage}.{len(self.snapshots):04d}"
        restart = f"checkpoint.{tag}.restart"
        session.write_restart(self.run_dir / restart)
        state = dict(stage=stage, next_target=next_target, restart=restart, dt=self.dt,
                     time=session.time, step=session.step,
                     snapshots=self.snapshots, stage_reports=self.stage_reports,
                     events_total=self.events_total, z_bottom0=self.z_bottom0, z_top0=self.z_top0,
                     mass_initial=self.mass_initial, atom_steps=self.atom_steps,
                     simulation_density=self.cfg.simulation_density,
                     energy=[getattr(self, "plate_work", 0.0), getattr(self, "_last_disp", 0.0),
                             getattr(self, "_last_force", 0.0), getattr(self, "_ke0", 0.0),
                             getattr(self, "_u0", 0.0)],
                     compress_elapsed=self._compress_elapsed(),
                     plates={v: session.variable(v) for v in self.PLATE_VARIABLES},
                     breakage=self.breakage.get_state() if (self.breakage is not None and
                                                            stage == "compress") else None)
        if self.is_root:
            write_text(self.run_dir / "checkpoint.json", json.dumps(state, default=_json_default))
            for old in self.run_dir.glob("checkpoint.*.restart"):
                if old.name != restart:
                    old.unlink()
        if self.comm is not None:
            self.comm.Barrier()
        if self.cfg.compression.reload_at_checkpoint:
            self.reload(self.run_dir / restart, state)

    def reload(self, restart: Path, state: dict) -> None:
        session = self.session
        session.clear()
        self.apply_accelerator()
        names, values = self._stage_templates()["reload"]
        plates = state["plates"]
        z_now = {k: plates[f"pc_z{k}0"] + plates[f"pc_v{k}"] * (state["time"] - plates[f"pc_t{k}"])
                 for k in ("bot", "top")}
        values = dict(values, restart_file=str(restart), timestep=state["dt"],
                      zbot0=z_now["bot"], ztop0=z_now["top"])
        session.commands(self._render(names, values))
        session.restart_clock(state["step"], state["time"])
        for name, value in state["plates"].items():
            session.set_variable(name, value)
        session.define_measurements()
        self.dt = state["dt"]

    def restore(self, state: dict, folder: Path) -> None:
        """Take over a checkpoint's state (resume, or compress a consolidated specimen)."""
        self.stage_reports = dict(state["stage_reports"])
        self.z_bottom0, self.z_top0 = state["z_bottom0"], state["z_top0"]
        self.mass_initial = state["mass_initial"]
        if state["stage"] == "compress":
            self.snapshots = [dict(r) for r in state["snapshots"]]
            self.events_total = state["events_total"]
            self.atom_steps = state["atom_steps"]
            self.plate_work, self._last_disp, self._last_force, self._ke0, self._u0 = state["energy"]
            self._elapsed_before = state["compress_elapsed"]
            if self.breakage is not None:
                self.breakage.set_state(state["breakage"])
        self.reload(folder / state["restart"], state)
        # a specimen prepared with another [numerics].density_scaling: rescale every mass
        # (positions, radii and contacts are the specimen's; only inertia changes)
        ratio = self.cfg.simulation_density / state.get("simulation_density",
                                                        self.cfg.material.density_kg_m3)
        if state["stage"] != "compress" and abs(ratio - 1.0) > 1e-12:
            p = self.session.particles()
            self.session.set_per_atom(p.id, mass=p.mass * ratio)
            self.mass_initial *= ratio
        elif abs(ratio - 1.0) > 1e-12:
            raise CheckpointError(f"{folder}: checkpoint written with simulation density "
                                  f"{state['simulation_density']:g} kg/m3; this configuration has "
                                  f"{self.cfg.simulation_density:g} ([numerics].density_scaling "
                                  f"changed during a compression)")
        if self.is_root and folder.resolve() != self.run_dir.resolve():
            write_text(self.run_dir / "specimen.json", json.dumps(
                dict(source=str(folder.resolve()), restart=state["restart"]), indent=2))

    # ------------------------------------------------------------------ stage 1
    def prepare(self) -> None:
        cfg, s = self.cfg, self.cfg.specimen
        session = self.session
        v_cyl = cylinder_volume(s.radius, s.height)
        v_solid = v_cyl / (1.0 + s.void_ratio)
        d = sample_diameters(s.d_min, s.d_max, v_solid, self.rng)
        r_final = d / 2
        f0 = s.growth_start_fraction
        centres = place_in_cylinder(f0 * r_final, s.radius, 0.0, s.height, self.rng)
        n = len(d)
        ids = np.arange(1, n + 1)
        rho = cfg.simulation_density
        self.mass_initial = float(np.sum(rho * sphere_volume(r_final)))
        session.create_particles(ids, centres, f0 * r_final, rho * sphere_volume(f0 * r_final),
                                 generation=np.zeros(n, np.int64), parent=np.zeros(n, np.int64),
                                 strength=np.zeros(n), growing=np.zeros(n, np.int64))
        self.apply_templates("prepare")
        prog = Progress("prepare", self.progress_enabled)
        k_total = s.growth_steps
        every = s.growth_update_every
        done = 0
        while done < k_total:
            step = min(every, k_total - done)
            done += step
            frac = f0 + (1.0 - f0) * done / k_total
            session.set_per_atom(ids, radius=frac * r_final, mass=rho * sphere_volume(frac * r_final))
            session.run(step)
            prog.update(done / (k_total + s.relax_steps), particles=n, radius=f"{frac:.3f} x final")
        relaxed = 0
        chunk = max(1, min(s.relax_steps, 1000))
        while relaxed < s.relax_steps:
            step = min(chunk, s.relax_steps - relaxed)
            session.run(step)
            relaxed += step
            prog.update((k_total + relaxed) / (k_total + s.relax_steps), particles=n, stage="relax")
        particles = session.particles()
        contacts = session.contacts(particles)
        sb, st = self.plate_stresses()
        side = self.side_stress(contacts, s.height)
        ke = session.kinetic_energy()
        self._check_finite("prepare", sb, st, ke)
        e = void_ratio(v_cyl, float(np.sum(sphere_volume(particles.radius))))
        self.stage_reports["prepare"] = dict(
            particles=int(len(particles)), void_ratio_target=s.void_ratio,
            void_ratio_after_expansion=e, stress_bottom=sb, stress_top=st, stress_side=side,
            mean_stress=(0.5 * (sb + st) + 2 * side) / 3, kinetic_energy=ke,
            diameter_min=float(d.min()), diameter_max=float(d.max()), steps=session.step)
        prog.done(f"{n} particles, e = {e:.4f} (target {s.void_ratio:g}); "
                  f"stress after expansion: plates {0.5 * (sb + st) / 1e3:.1f} kPa, "
                  f"side {side / 1e3:.1f} kPa")

    def side_stress(self, contacts: ContactTable, height: float) -> float:
        """Mean normal stress on the side wall [Pa]: sum of normal forces / (2 pi R h)."""
        f = contacts.normal_force[contacts.id2 == WALL_SIDE].sum()
        return float(f / (2 * math.pi * self.cfg.specimen.radius * height))

    # ------------------------------------------------------------------ stage 2
    def consolidate(self) -> None:
        c = self.cfg.consolidation
        session = self.session
        self.apply_templates("consolidate")
        self.set_timestep(self.timestep_for(self._radius_min()))
        target = c.stress
        prog = Progress("consolidate", self.progress_enabled)
        steps = 0
        settled = 0
        t_begin = session.time
        sb, st = self.plate_stresses()
        while steps < c.max_steps:
            vb = -self._servo_speed(sb, target)  # bottom plate moves down to unload
            vt = +self._servo_speed(st, target)  # top plate moves up to unload
            self.set_plate_velocity("bottom", vb)
            self.set_plate_velocity("top", vt)
            session.run(c.chunk_steps)
            steps += c.chunk_steps
            sb, st = self.plate_stresses()
            self._check_finite("consolidate", sb, st)
            worst = max(abs(sb - target), abs(st - target)) / target
            settled = settled + 1 if worst <= c.tolerance else 0
            prog.update(min(steps / c.max_steps, 1.0) if settled == 0 else
                        max(steps / c.max_steps, settled / c.settle_chunks),
                        stress=f"{st / 1e3:.1f}/{sb / 1e3:.1f} kPa (target {target / 1e3:g})",
                        height=f"{self.height() * 1e3:.3f} mm")
            if settled >= c.settle_chunks:
                break
        self.set_plate_velocity("bottom", 0.0)
        self.set_plate_velocity("top", 0.0)
        if settled < c.settle_chunks:
            raise RunFailed(f"consolidation did not settle within [consolidation].max_steps = "
                            f"{c.max_steps} steps (plate stresses {sb / 1e3:.1f} and {st / 1e3:.1f} kPa, "
                            f"target {target / 1e3:g} kPa +- {100 * c.tolerance:g} %); raise max_steps "
                            f"or servo_speed_max_m_s")
        h = self.height()
        particles = session.particles()
        contacts = session.contacts(particles)
        side = self.side_stress(contacts, h)
        e = void_ratio(self.area * h, self._solid_volume(particles))
        self.z_bottom0, self.z_top0 = self.plate_z("bottom"), self.plate_z("top")
        self.stage_reports["consolidate"] = dict(
            stress_target=target, stress_bottom=sb, stress_top=st, stress_side=side,
            k0=side / (0.5 * (sb + st)), void_ratio=e, height=h, steps=steps,
            settle_time=session.time - t_begin, kinetic_energy=session.kinetic_energy())
        prog.done(f"plates {st / 1e3:.1f}/{sb / 1e3:.1f} kPa after {steps} steps "
                  f"({(session.time - t_begin) * 1e3:.2f} ms simulated); e = {e:.4f}, "
                  f"h = {h * 1e3:.3f} mm, K0 = {side / (0.5 * (sb + st)):.2f}")

    def _servo_speed(self, stress: float, target: float) -> float:
        c = self.cfg.consolidation
        v = c.servo_gain * c.servo_speed_max_m_s * (stress - target) / target
        return float(np.clip(v, -c.servo_speed_max_m_s, c.servo_speed_max_m_s))

    def _radius_min(self) -> float:
        return float(self.session.particles().radius.min())

    def _solid_volume(self, particles: ParticleState) -> float:
        # mass / density, not 4/3 pi r^3: a growing fragment already carries its final mass
        return float(particles.mass.sum() / self.cfg.simulation_density)

    # ------------------------------------------------------------------ stage 3
    def displacement(self) -> float:
        return (self.z_top0 - self.plate_z("top")) + (self.plate_z("bottom") - self.z_bottom0)

    def _compress_elapsed(self) -> float:
        t0 = getattr(self, "_t_compress", None)
        return self._elapsed_before + (wallclock.monotonic() - t0 if t0 is not None else 0.0)

    def compress(self, resume: dict | None = None) -> None:
        c = self.cfg.compression
        session = self.session
        self._t_compress = wallclock.monotonic()
        run0, calls0 = session.run_seconds, session.run_calls
        v = c.plate_speed
        closing = 2.0 * v
        n_snap = int(round(c.displacement / c.snapshot_interval))
        targets = [min(c.snapshot_interval * k, c.displacement) for k in range(1, n_snap + 1)]
        if targets[-1] < c.displacement * (1 - 1e-9):
            targets.append(c.displacement)
        self.prog = Progress("compress", self.progress_enabled, label=self.cfg.run.name)
        if resume is None:
            self.apply_templates("compress")
            if self.breakage is not None:
                self.breakage.setup(self)
            self.set_plate_velocity("bottom", +v)
            self.set_plate_velocity("top", -v)
            self.plate_work, self._last_disp = 0.0, 0.0
            self._last_force = float(np.mean(self.plate_stresses())) * self.area
            self._ke0 = session.kinetic_energy()
            self._u0 = self.elastic_energy()
            self.take_snapshot()
            self.checkpoint("compress", next_target=0)
            start = 0
        else:
            start = resume["next_target"]
        since_progress = 0
        for k in range(start, len(targets)):
            target = targets[k]
            while True:
                rem = target - self.displacement()
                if rem <= 1e-12 * self.cfg.specimen.height:
                    break
                dt_max = self.timestep_for(self._radius_min_fast())
                n_steps = max(1, math.ceil(rem / (closing * dt_max) - 1e-9))
                # a time step that lands the plates exactly on the snapshot displacement
                self.set_timestep(rem / (closing * n_steps))
                chunk = self.breakage.chunk_steps() if self.breakage is not None else c.chunk_steps
                steps = min(chunk, n_steps)
                self.atom_steps += session.natoms * steps
                session.run(steps)
                if self.breakage is not None:
                    self.events_total += self.breakage.after_chunk(self, steps)
                since_progress += steps
                if since_progress >= c.chunk_steps:
                    since_progress = 0
                    self._progress_line()
            self.take_snapshot()
            self.checkpoint("compress", next_target=k + 1)
        self.set_plate_velocity("bottom", 0.0)
        self.set_plate_velocity("top", 0.0)
        last = self.snapshots[-1]
        self.stage_reports["compress"] = dict(
            displacement=last["displacement"], stress_vertical=last["stress_vertical"],
            void_ratio=last["void_ratio"], particles=last["particles"], events=self.events_total,
            steps=last["step"], snapshots=len(self.snapshots),
            wall_time=self._compress_elapsed(), atom_steps=self.atom_steps,
            atom_steps_per_s=self.atom_steps / max(self._compress_elapsed(), 1e-9),
            lammps_run_time_since_start=session.run_seconds - run0,
            run_calls_since_start=session.run_calls - calls0)
        self.prog.done(f"displacement {last['displacement'] * 1e3:.3f} mm, "
                       f"stress {last['stress_vertical'] / 1e6:.3f} MPa, e = {last['void_ratio']:.4f}, "
                       f"{last['particles']} particles, {self.events_total} breakage events")

    def _radius_min_fast(self) -> float:
        """Smallest radius present; cached until the breakage hook changes the particles."""
        if self.breakage is None:
            if not hasattr(self, "_rmin_cache"):
                self._rmin_cache = self._radius_min()
            return self._rmin_cache
        return self.breakage.radius_min(self)

    def elastic_energy(self) -> float:
        """Elastic energy stored in all contacts now [J] (Hertz: 2/5 F delta per contact)."""
        p = self.session.particles()
        c = self.session.contacts(p)
        r1 = p.radius[np.searchsorted(p.id, c.id1)]
        pair = c.id2 >= 0
        r2 = np.where(pair, p.radius[np.searchsorted(p.id, np.where(pair, c.id2, p.id[0]))], 1.0)
        r_star = np.where(pair, r1 * r2 / (r1 + r2), r1)
        m = self.cfg.material
        return hertz_elastic_energy(c.normal_force, r_star, m.youngs_modulus, m.poisson_ratio)

    def _check_energy(self, sb: float, st: float) -> None:
        """Kinetic energy cannot exceed the energy available: if it does, the integration
        blew up.

        Available = the plate work since the start of compression (trapezoidal rule between
        checks) + the work of fragment growth (pycrush.breakage) + the kinetic and the elastic
        (contact) energy at that start: breaking grains release stored energy (at 20 MPa it
        exceeded the plate work since), and growing fragments push their neighbours (when most
        grains of a specimen break at once at 100 kPa, that dominates everything else).
        """
        d = self.displacement()
        f = 0.5 * (sb + st) * self.area
        self.plate_work += 0.5 * (f + self._last_force) * (d - self._last_disp)
        self._last_force, self._last_disp = f, d
        ke = self.session.kinetic_energy()
        growth = getattr(self.breakage, "growth_work", 0.0)
        limit = self.cfg.numerics.kinetic_energy_limit * (self.plate_work + growth + self._ke0 +
                                                          self._u0)
        if not ke <= limit:      # NaN too
            raise RunFailed(f"compress: kinetic energy {ke:.3g} J exceeds "
                            f"{self.cfg.numerics.kinetic_energy_limit:g} x the energy available "
                            f"({limit:.3g} J: plate work {self.plate_work:.3g} J, fragment growth "
                            f"work {growth:.3g} J, kinetic and elastic energy at the start of "
                            f"compression {self._ke0 + self._u0:.3g} J): numerical blow-up at displacement "
                            f"{d * 1e3:.4f} mm; reduce [numerics].timestep_safety, the plate speed, or "
                            f"lengthen [breakage].ramp_steps")

    def _check_contained(self, particles: ParticleState) -> None:
        """Every centre inside the container: a region wall pushes only what is inside it, so a
        grain that got past a wall would fly off unseen until it left the box."""
        x = particles.position
        if not np.all(np.isfinite(x)):
            bad = particles.id[~np.all(np.isfinite(x), axis=1)]
            raise RunFailed(f"compress: particle {int(bad[0])} has a NaN or infinite position "
                            f"({len(bad)} particles) at step {self.session.step}: numerical "
                            f"blow-up; reduce [numerics].timestep_safety or the plate speed")
        rho = np.hypot(x[:, 0], x[:, 1])
        zb, zt = self.plate_z("bottom"), self.plate_z("top")
        out = (rho > self.cfg.specimen.radius) | (x[:, 2] < zb) | (x[:, 2] > zt)
        if out.any():
            k = int(np.argmax(out))
            raise RunFailed(
                f"compress: particle {int(particles.id[k])} escaped the container at step "
                f"{self.session.step} (centre at r = {rho[k] * 1e3:.3f} mm, z = {x[k, 2] * 1e3:.3f} "
                f"mm; cylinder radius {self.cfg.specimen.radius * 1e3:g} mm, plates at "
                f"{zb * 1e3:.3f} and {zt * 1e3:.3f} mm; {int(out.sum())} outside): reduce "
                f"[numerics].timestep_safety or the plate speed")

    def _progress_line(self) -> None:
        c = self.cfg.compression
        sb, st = self.plate_stresses()
        self._check_finite("compress", sb, st)
        self._check_energy(sb, st)
        self._check_contained(self.session.particles())
        d = self.displacement()
        self.prog.update(d / c.displacement,
                         strain=f"{100 * d / (self.z_top0 - self.z_bottom0):.2f}%",
                         stress=f"{0.5 * (sb + st) / 1e6:.3f} MPa",
                         particles=self.session.natoms, events=self.events_total)

    def take_snapshot(self) -> dict:
        """Record the global row and write the per-atom and per-contact files."""
        session = self.session
        index = len(self.snapshots)
        particles = session.particles()
        contacts = session.contacts(particles)
        sb, st = self.plate_stresses()
        h = self.height()
        ke = session.kinetic_energy()
        self._check_finite("compress", sb, st, ke)
        self._check_contained(particles)
        h0 = self.z_top0 - self.z_bottom0
        row = dict(index=index, step=session.step, time=session.time,
                   displacement=self.displacement(), strain=self.displacement() / h0, height=h,
                   stress_top=st, stress_bottom=sb, stress_vertical=0.5 * (sb + st),
                   stress_side=self.side_stress(contacts, h),
                   void_ratio=void_ratio(self.area * h, self._solid_volume(particles)),
                   particles=len(particles), kinetic_energy=ke, timestep=self.dt,
                   wall_time=wallclock.monotonic() - self.t_start,
                   mass_total=float(particles.mass.sum()), events=self.events_total)
        self.snapshots.append(row)
        snap = self.run_dir / "snapshots"
        session.write_atom_dump(snap / f"atoms.{index:04d}.lammpstrj")
        if self.is_root:
            write_contacts(snap / f"contacts.{index:04d}.txt", contacts, row["step"], row["time"])
        self.write_results()
        return row

    # ------------------------------------------------------------------ output
    def write_results(self) -> None:
        if not self.is_root:
            return
        tables = {}
        if self.snapshots:
            tables["compression"] = {k: np.array([r[k] for r in self.snapshots])
                                     for k in SNAPSHOT_UNITS}
        if self.breakage is not None:
            tables.update(self.breakage.tables())
        attrs = {f"stages/{k}": v for k, v in self.stage_reports.items()}
        attrs["run"] = dict(pycrush_version=__version__, seed=self.cfg.run.seed,
                            lammps_version=getattr(self, "lammps_version", 0),
                            mpi_ranks=self.comm.Get_size() if self.comm is not None else 1,
                            mass_initial=self.mass_initial or 0.0)
        units = dict(SNAPSHOT_UNITS, **getattr(self.breakage, "units", {}))
        write_results(self.run_dir / "results.h5", tables, units, attrs)
        write_text(self.run_dir / "summary.json", json.dumps(self.summary(), indent=2, default=float))

    def summary(self) -> dict:
        return dict(name=self.cfg.run.name, run_dir=str(self.run_dir), stages=self.stage_reports,
                    snapshots=len(self.snapshots), events=self.events_total,
                    warnings=list(getattr(self.breakage, "warnings", [])) if self.breakage is not None
                    else self.warnings,
                    wall_time=wallclock.monotonic() - self.t_start)
