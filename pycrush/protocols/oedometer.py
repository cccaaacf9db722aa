"""The oedometer test: prepare (radius expansion) -> consolidate (servo) -> compress (1D).

Only what is the oedometer's lives here: the specimen's preparation, the servo
consolidation, the plates' motion during compression and the measurements of each
snapshot. The loop, checkpoints, breakage, guards and output are the driver's and the
hooks' (pycrush.run, pycrush.breakage).

Consolidation: ``[consolidation].mode = "isotropic"`` (default, the paper's): both plates and
the side wall's radius are servo-controlled to the target stress; the radius is frozen when
loading starts (the side wall is rigid from then on). ``"k0"``: only the plates are servoed,
the side wall stays where the preparation left it, and the radial stress that results is
reported (its ratio to the vertical stress is K0).
"""
from __future__ import annotations

import math

import numpy as np

from ..mechanics import cylinder_volume, sphere_volume, void_ratio
from ..progress import Progress
from ..run.driver import Loading, stable_timestep
from ..run.guards import RunFailed
from .base import Protocol, finite, servo_speed
from .container import Cylinder
from .packing import place_in_cylinder, sample_diameters

# a target void ratio that locks in more than this x the consolidation stress is beyond the
# packing's jamming point (the paper specimen: 3.3 MPa = 33 x at e = 0.63; 10 kPa at e = 0.73)
LOCKED_IN_WARNING = 10.0

SNAPSHOT_UNITS = {
    "index": "", "step": "", "time": "s", "displacement": "m", "strain": "",
    "height": "m", "radius": "m (the side wall's)", "stress_top": "Pa", "stress_bottom": "Pa", "stress_vertical": "Pa",
    "stress_side": "Pa", "void_ratio": "", "particles": "", "kinetic_energy": "J",
    "timestep": "s", "wall_time": "s", "mass_total": "kg", "events": "",
}


class Oedometer(Protocol):
    name = "oedometer"
    stages = ("prepare", "consolidate", "compress")
    loading_stages = ("compress",)
    checkpoint_after = ("consolidate",)
    table = "compression"
    snapshot_units = SNAPSHOT_UNITS

    def __init__(self, cfg):
        super().__init__(cfg)
        s = cfg.specimen
        self.z_bottom0, self.z_top0 = 0.0, s.height   # plates at the start of loading

    # ------------------------------------------------------------------ templates
    def inputs(self, timestep: float | None = None, walls: dict | None = None,
               restart_file: str = "checkpoint.restart", particles: int = 0):
        s, m, n = self.cfg.specimen, self.cfg.material, self.cfg.numerics
        dt = timestep if timestep is not None else stable_timestep(self.cfg, s.d_min / 2 * s.growth_start_fraction)
        walls = walls or Cylinder.template_values(dict(side=s.radius, bottom=0.0, top=s.height))
        grow_t, grow_v, wall_t, wall_v = self.contact_law(s.friction_during_growth)
        load_t, load_v, _, _ = self.contact_law(m.friction)
        margin = s.d_max
        return {
            "system": (["system", "state", "walls", *wall_t, "integrate"],
                       dict(box_xy=s.radius + margin, box_zlo=-margin,
                            box_zhi=1.6 * s.height + margin, **self.neighbor_values(),
                            timestep=dt, thermo_every=n.thermo_every, **walls, **wall_v)),
            "prepare": ([*grow_t, "specimen"], dict(grow_v, density=self.cfg.simulation_density)),
            "consolidate": ([*load_t, "consolidate"], load_v),
            "compress": (["compress"], dict(thermo_every=n.thermo_every)),
            "reload": (["restart", "state", *load_t, "walls", *wall_t, "integrate", "compress"],
                       dict(load_v, restart_file=restart_file, **self.neighbor_values(particles),
                            timestep=dt, thermo_every=n.thermo_every, **walls, **wall_v)),
        }

    # ------------------------------------------------------------------ life cycle
    def setup(self, driver) -> Cylinder:
        self.send(driver, "system")
        self.container = Cylinder(driver.engine)
        self.define_walls(driver.engine)
        return self.container

    def get_state(self) -> dict:
        return dict(super().get_state(), z_bottom0=self.z_bottom0, z_top0=self.z_top0)

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.z_bottom0, self.z_top0 = state["z_bottom0"], state["z_top0"]

    # ------------------------------------------------------------------ measurements
    def displacement(self) -> float:
        c = self.container
        return (self.z_top0 - c.z_top) + (c.z_bottom - self.z_bottom0)

    def hooks(self) -> list:
        """The dense compression record (pycrush/protocols/record.py)."""
        from .record import CompressionRecord
        return [CompressionRecord(self)]

    def loading_state(self) -> dict:
        return dict(displacement=self.displacement(),
                    stress_vertical=float(np.mean(self.container.plate_stresses())))

    def solid_volume(self, particles) -> float:
        # mass / density, not 4/3 pi r^3: a growing fragment already carries its final mass
        return float(particles.physical_mass.sum() / self.cfg.simulation_density)

    def snapshot_row(self, ctx, snap) -> dict:
        c, engine = self.container, ctx.engine
        st = c.stresses()
        h = c.height
        d = self.displacement()
        return dict(index=snap.index, step=ctx.step, time=ctx.time, displacement=d,
                    strain=d / (self.z_top0 - self.z_bottom0), height=h, radius=c.radius,
                    stress_top=st["top"], stress_bottom=st["bottom"], stress_vertical=st["vertical"],
                    stress_side=st["side"],
                    void_ratio=void_ratio(c.volume, self.solid_volume(snap.particles)),
                    particles=len(snap.particles), kinetic_energy=engine.kinetic_energy(),
                    timestep=engine.timestep, wall_time=snap.wall_time,
                    mass_total=float(snap.particles.physical_mass.sum()), events=ctx.counters["events"])

    # ------------------------------------------------------------------ stage 1
    def prepare(self, driver, resume=None) -> None:
        cfg, s = self.cfg, self.cfg.specimen
        engine = driver.engine
        rng = np.random.default_rng(cfg.run.seed)
        v_cyl = cylinder_volume(s.radius, s.height)
        d = sample_diameters(s.d_min, s.d_max, v_cyl / (1.0 + s.void_ratio), rng)
        r_final = d / 2
        f0 = s.growth_start_fraction
        centres = place_in_cylinder(f0 * r_final, s.radius, 0.0, s.height, rng)
        n = len(d)
        ids = np.arange(1, n + 1)
        rho = cfg.simulation_density
        self.mass_initial = float(np.sum(rho * sphere_volume(r_final)))
        engine.create_particles(ids, centres, f0 * r_final, rho * sphere_volume(f0 * r_final),
                                generation=np.zeros(n, np.int64), parent=np.zeros(n, np.int64),
                                strength=np.zeros(n), growing=np.zeros(n, np.int64))
        self.send(driver, "prepare")
        prog = Progress("prepare", driver.progress_enabled)
        total, every, done = s.growth_steps, s.growth_update_every, 0
        while done < total:
            step = min(every, total - done)
            done += step
            frac = f0 + (1.0 - f0) * done / total
            engine.set_per_atom(ids, radius=frac * r_final, mass=rho * sphere_volume(frac * r_final))
            engine.run(step)
            prog.update(done / (total + s.relax_steps), particles=n, radius=f"{frac:.3f} x final")
        relaxed = 0
        chunk = max(1, min(s.relax_steps, 1000))
        while relaxed < s.relax_steps:
            step = min(chunk, s.relax_steps - relaxed)
            engine.run(step)
            relaxed += step
            prog.update((total + relaxed) / (total + s.relax_steps), particles=n, stage="relax")
        particles = engine.particles()
        st = self.container.stresses()
        ke = engine.kinetic_energy()
        if not finite(*st.values(), ke):
            raise RunFailed("prepare: NaN or infinite stress/energy (numerical blow-up); reduce "
                            "[numerics].timestep_safety")
        e = void_ratio(v_cyl, float(np.sum(sphere_volume(particles.radius))))
        self.stage_reports["prepare"] = dict(
            particles=int(len(particles)), void_ratio_target=s.void_ratio,
            void_ratio_after_expansion=e, stress_bottom=st["bottom"], stress_top=st["top"],
            stress_side=st["side"], mean_stress=(st["vertical"] + 2 * st["side"]) / 3,
            kinetic_energy=ke, diameter_min=float(d.min()), diameter_max=float(d.max()),
            steps=engine.step)
        prog.done(f"{n} particles, e = {e:.4f} (target {s.void_ratio:g}); "
                  f"stress after expansion: plates {st['vertical'] / 1e3:.1f} kPa, "
                  f"side {st['side'] / 1e3:.1f} kPa")
        locked = self.stage_reports["prepare"]["mean_stress"] / cfg.consolidation.stress
        if locked > LOCKED_IN_WARNING:
            driver.warn(f"[specimen].void_ratio = {s.void_ratio:g} is denser than this packing "
                        f"reaches without locking in stress: after expansion the mean stress is "
                        f"{self.stage_reports['prepare']['mean_stress'] / 1e6:.3g} MPa, {locked:.0f} x "
                        f"the consolidation stress; consolidation will let it loosen, so loading "
                        f"starts at a larger void ratio (reported at the end of consolidation, in "
                        f"the closing line and in the report)")

    # ------------------------------------------------------------------ stage 2
    def consolidate(self, driver, resume=None) -> None:
        """Servo-controlled walls bring the specimen to the consolidation stress: both plates
        and, isotropic (the paper), the side wall's radius; settled when every servoed wall
        is within the tolerance and the kinetic energy below kinetic_tolerance x sigma V, for
        settle_chunks chunks in a row. All walls then stop: the radius is frozen for loading."""
        c = self.cfg.consolidation
        engine, box = driver.engine, self.container
        self.send(driver, "consolidate")
        driver.set_timestep(driver.timestep_for(float(engine.particles().radius.min())))
        target = c.stress
        isotropic = c.mode == "isotropic"
        prog = Progress("consolidate", driver.progress_enabled)
        steps = settled = 0
        t_begin = engine.time
        sb, st = box.plate_stresses()
        ss = box.side_stress()
        worst0 = None
        speed = lambda s: servo_speed(s, target, c.servo_gain, c.servo_speed_max_m_s)  # noqa: E731
        while steps < c.max_steps:
            engine.set_wall_velocity("bottom", -speed(sb))   # moves down to unload
            engine.set_wall_velocity("top", +speed(st))      # moves up to unload
            if isotropic:
                engine.set_wall_velocity("side", +speed(ss))  # the radius grows to unload
            engine.run(c.chunk_steps)
            steps += c.chunk_steps
            sb, st = box.plate_stresses()
            ss = box.side_stress()
            ke = engine.kinetic_energy()
            if not finite(sb, st, ss, ke):
                raise RunFailed("consolidate: NaN or infinite stress (numerical blow-up); reduce "
                                "[numerics].timestep_safety")
            servoed = (sb, st, ss) if isotropic else (sb, st)
            worst = max(abs(s - target) for s in servoed) / target
            calm = ke <= c.kinetic_tolerance * target * box.volume
            worst0 = worst0 or max(worst, c.tolerance * 1.0001)
            settled = settled + 1 if (worst <= c.tolerance and calm) else 0
            prog.update(consolidation_fraction(worst, worst0, c.tolerance, settled, c.settle_chunks),
                        stress=f"{st / 1e3:.1f}/{sb / 1e3:.1f}/{ss / 1e3:.1f} kPa top/bottom/side "
                               f"(target {target / 1e3:g})",
                        height=f"{box.height * 1e3:.3f} mm", radius=f"{box.radius * 1e3:.3f} mm")
            if settled >= c.settle_chunks:
                break
        for wall in box.walls:
            engine.set_wall_velocity(wall, 0.0)
        if settled < c.settle_chunks:
            walls = "plates and side wall" if isotropic else "plates"
            raise RunFailed(f"consolidation did not settle within [consolidation].max_steps = "
                            f"{c.max_steps} steps ({walls} at {sb / 1e3:.1f}, {st / 1e3:.1f}"
                            f"{f', {ss / 1e3:.1f}' if isotropic else ''} kPa, target "
                            f"{target / 1e3:g} kPa +- {100 * c.tolerance:g} %, kinetic energy "
                            f"{ke:.3g} J); raise max_steps or servo_speed_max_m_s")
        h = box.height
        e = void_ratio(box.volume, self.solid_volume(engine.particles()))
        self.z_bottom0, self.z_top0 = box.z_bottom, box.z_top
        k0 = ss / (0.5 * (sb + st))
        self.stage_reports["consolidate"] = dict(
            mode=c.mode, stress_target=target, stress_bottom=sb, stress_top=st, stress_side=ss,
            k0=k0, void_ratio=e, height=h, radius=box.radius, steps=steps,
            settle_time=engine.time - t_begin, kinetic_energy=engine.kinetic_energy())
        prog.done(f"{c.mode}: plates {st / 1e3:.1f}/{sb / 1e3:.1f} kPa, side {ss / 1e3:.1f} kPa "
                  f"(K0 = {k0:.2f}) after {steps} steps ({(engine.time - t_begin) * 1e3:.2f} ms "
                  f"simulated); e = {e:.4f} (target after expansion "
                  f"{self.cfg.specimen.void_ratio:g}), h = {h * 1e3:.3f} mm, "
                  f"D = {2e3 * box.radius:.3f} mm")

    # ------------------------------------------------------------------ stage 3
    def compress(self, driver, resume=None) -> None:
        c = self.cfg.compression
        engine = driver.engine
        run0, calls0 = engine.run_seconds, engine.run_calls
        v = c.plate_speed
        n_snap = int(round(c.displacement / c.snapshot_interval))
        targets = [min(c.snapshot_interval * k, c.displacement) for k in range(1, n_snap + 1)]
        if targets[-1] < c.displacement * (1 - 1e-9):
            targets.append(c.displacement)
        h0 = self.z_top0 - self.z_bottom0
        loading = Loading(
            name="compress", coordinate=self.displacement, rate=2.0 * v, targets=[0.0] + targets,
            tolerance=1e-12 * self.cfg.specimen.height, chunk_steps=c.chunk_steps,
            checkpoint_every=c.checkpoint_interval,
            progress=lambda: dict(strain=f"{100 * self.displacement() / h0:.2f}%",
                                  stress=f"{self.loading_state()['stress_vertical'] / 1e6:.3f} MPa",
                                  particles=engine.natoms, events=driver.counters["events"]))
        if resume is None:
            self.send(driver, "compress")
            engine.set_wall_velocity("bottom", +v)
            engine.set_wall_velocity("top", -v)
            driver.begin_loading(loading)
            start = 1
        else:
            driver.resume_loading()
            start = resume["snapshot"] + 1
            if driver.progress_enabled:
                part = f" (checkpoint {resume['part']} after it)" if resume.get("part") else ""
                print(f"pycrush: resuming {self.cfg.run.name} from snapshot {resume['snapshot']}{part} "
                      f"(displacement {self.displacement() * 1e3:.3f} mm)", flush=True)
        driver.advance(loading, start)
        engine.set_wall_velocity("bottom", 0.0)
        engine.set_wall_velocity("top", 0.0)
        rows = driver.output.rows
        last, first = rows[-1], rows[0]
        wall = driver.loading_wall_time()
        self.stage_reports["compress"] = dict(
            displacement=last["displacement"], stress_vertical=last["stress_vertical"],
            void_ratio_start=first["void_ratio"], void_ratio=last["void_ratio"],
            particles=last["particles"], events=driver.counters["events"], steps=last["step"],
            snapshots=len(rows), wall_time=wall, atom_steps=driver.atom_steps,
            atom_steps_per_s=driver.atom_steps / max(wall, 1e-9),
            lammps_run_time_since_start=engine.run_seconds - run0,
            run_calls_since_start=engine.run_calls - calls0, rebalances=engine.rebalances,
            # over every process of the run (nan when resumed from an older checkpoint)
            lammps_run_time=driver.lammps_seconds, run_calls=driver.lammps_runs)
        Progress("compress", driver.progress_enabled, label=self.cfg.run.name).done(
            f"displacement {last['displacement'] * 1e3:.3f} mm (strain {100 * last['strain']:.1f} % "
            f"of the consolidated height), stress {last['stress_vertical'] / 1e6:.3f} MPa, "
            f"e = {first['void_ratio']:.4f} at the start of loading -> {last['void_ratio']:.4f}, "
            f"{last['particles']} particles, {driver.counters['events']} breakage events")


def consolidation_fraction(error: float, error0: float, tolerance: float, settled: int,
                           settle_chunks: int) -> float:
    """Progress of a servo: 0.9 of the bar for the stress error falling (log scale) from its
    first value to the tolerance, the last 0.1 for the chunks it must stay there."""
    if error > tolerance:
        return 0.9 * min(max(math.log(error0 / error) / math.log(error0 / tolerance), 0.0), 1.0)
    return 0.9 + 0.1 * settled / settle_chunks
