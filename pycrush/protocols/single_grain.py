"""Single-grain crushing test: grains compressed one at a time between two plates.

The laboratory test behind the Weibull statistics of grain strength (e.g. McDowell & Bolton
1998; Nakata et al. 1999): a grain between two platens is loaded until it splits; the
characteristic stress sigma = F / d^2 of the breaking force F, over many grains, gives the
survival probability P_s(sigma) and its Weibull modulus. Here each of ``[protocol].grains``
grains, diameters uniform in ``[specimen]`` d_min..d_max, is placed alone on the bottom
plate with the top plate touching it; both plates close at ``[compression].plate_speed_m_s``
each until the breakage hook replaces the grain (or the plates have closed by
``max_strain`` of its diameter: an unbroken grain, recorded as such). The breakage hook, the
criterion, the fragments, the guards and the output are the oedometer's, unchanged.

One snapshot per grain (at its break), one checkpoint per grain: a resumed run continues
with the next grain. ``pycrush report RUN`` fits the Weibull modulus and the characteristic
stress with their confidence intervals (pycrush.analysis.weibull; docs/single-grain.md
derives what the table must show for a given strength distribution).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..schema import _spec
from ..mechanics import sphere_volume
from ..progress import Progress
from ..run.driver import Loading, stable_timestep
from ..run.hooks import Hook, StageContext
from .base import Protocol
from .container import Cylinder

GRAIN_UNITS = {
    "index": "", "grain": "", "step": "", "time": "s", "diameter": "m", "strength": "Pa",
    "broken": "1 if the grain broke", "force": "N", "force_limit": "N",
    "characteristic_stress": "Pa (F / d^2)", "displacement": "m", "timestep": "s",
    "wall_time": "s", "particles": "", "events": "",
}


class GrainBroke(Hook):
    """Ends a grain's loading at the first breakage event."""
    name = "single_grain"

    def __init__(self):
        self.events_at_start = 0

    def begin(self, ctx: StageContext) -> None:
        self.events_at_start = ctx.counters["events"]

    def finished(self, ctx: StageContext) -> bool:
        return ctx.counters["events"] > self.events_at_start

    def get_state(self) -> dict:
        return dict(events_at_start=self.events_at_start)

    def set_state(self, state: dict) -> None:
        self.events_at_start = state["events_at_start"]


class SingleGrain(Protocol):
    """Grains crushed one at a time (see the module docstring)."""

    @dataclass(frozen=True)
    class Parameters:
        grains: int = _spec(40, lo=1, hi=100000, doc="number of grains crushed, one at a time")
        max_strain: float = _spec(0.5, lo=0.0, hi=0.9, lo_open=True,
                                  doc="a grain not broken when the plates have closed by this "
                                      "fraction of its diameter is recorded as unbroken")
        chunk_steps: int = _spec(200, lo=1, doc="steps between progress lines while a grain loads")

    name = "single_grain"
    stages = ("crush",)
    loading_stages = ("crush",)
    expands_fragments = False   # a grain's stage ends at its breakage: no hold, no ramp needed
    table = "grains"
    snapshot_units = GRAIN_UNITS

    def __init__(self, cfg):
        super().__init__(cfg)
        if not cfg.breakage.enabled:
            from ..schema import ConfigError
            raise ConfigError("[breakage].enabled = false: the single_grain protocol measures "
                              "breaking forces; set [breakage] enabled = true")
        s = cfg.specimen
        rng = np.random.default_rng(cfg.run.seed)
        self.diameters = rng.uniform(s.d_min, s.d_max, cfg.protocol.params.grains)
        self.grain = 0                 # the grain being loaded (or next)
        self.plate_start = (0.0, 0.0)  # plate heights when the grain's loading began
        self.driver = None
        self._hook = GrainBroke()
        self._strength = float("nan")   # the strength the breakage hook gave the grain

    def hooks(self) -> list:
        return [self._hook]

    # ------------------------------------------------------------------ templates
    def _walls(self, d: float) -> dict:
        # plates at 0 and d; the side wall far from the grain (never touched): 2 d_max out
        return Cylinder.template_values(dict(side=2.0 * self.cfg.specimen.d_max, bottom=0.0, top=d))

    def inputs(self, timestep: float | None = None, walls: dict | None = None,
               restart_file: str = "checkpoint.restart", particles: int = 0):
        s, m, n = self.cfg.specimen, self.cfg.material, self.cfg.numerics
        dt = timestep if timestep is not None else stable_timestep(self.cfg, s.d_min / 2)
        walls = walls or self._walls(s.d_max)
        load_t, load_v, wall_t, wall_v = self.contact_law(m.friction)
        margin = 3.0 * s.d_max
        return {
            "system": (["system", "state", "walls", *wall_t, "integrate", *load_t],
                       dict(load_v, box_xy=margin, box_zlo=-s.d_max, box_zhi=2 * s.d_max,
                            **self.neighbor_values(), timestep=dt,
                            thermo_every=n.thermo_every, **walls, **wall_v)),
            "reload": (["restart", "state", *load_t, "walls", *wall_t, "integrate"],
                       dict(load_v, restart_file=restart_file, **self.neighbor_values(particles),
                            timestep=dt, thermo_every=n.thermo_every, **walls, **wall_v)),
        }

    # ------------------------------------------------------------------ life cycle
    def setup(self, driver) -> Cylinder:
        return self._scene(driver, self.diameters[0])

    def _scene(self, driver, d: float) -> Cylinder:
        """A fresh scene for one grain: plates at 0 and d, nothing else."""
        self.driver = driver
        engine = driver.engine
        engine.clear()
        self.send(driver, "system", walls=self._walls(d))
        self.container = Cylinder(engine)
        self.define_walls(engine)
        driver.set_container(self.container)
        return self.container

    def reload(self, driver, restart, state: dict) -> Cylinder:
        self.driver = driver
        return super().reload(driver, restart, state)

    def get_state(self) -> dict:
        return dict(super().get_state(), grain=self.grain, plate_start=list(self.plate_start))

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.grain, self.plate_start = state["grain"], tuple(state["plate_start"])

    # ------------------------------------------------------------------ measurements
    def displacement(self) -> float:
        c = self.container
        return (self.plate_start[1] - c.z_top) + (c.z_bottom - self.plate_start[0])

    def loading_state(self) -> dict:
        """Displacement of the plates, and the grain's characteristic stress F / d^2 as the
        'vertical stress' of its event rows."""
        d = self.diameters[self.grain]
        return dict(displacement=self.displacement(),
                    stress_vertical=float(np.mean(self.container.plate_stresses()))
                    * self.container.area / d ** 2)

    def snapshot_row(self, ctx, snap) -> dict:
        breakage = self.driver.hook("breakage")
        d = float(self.diameters[self.grain])
        mine = [e for e in breakage.events if e["parent_id"] == self.grain + 1]
        event = mine[0] if mine else None
        f = event["force"] if event else np.nan
        return dict(index=snap.index, grain=self.grain, step=ctx.step, time=ctx.time, diameter=d,
                    strength=self._strength, broken=int(event is not None), force=f,
                    force_limit=event["force_limit"] if event else np.nan,
                    characteristic_stress=f / d ** 2, displacement=self.displacement(),
                    timestep=ctx.engine.timestep, wall_time=snap.wall_time,
                    particles=len(snap.particles), events=ctx.counters["events"])

    # ------------------------------------------------------------------ the stage
    def crush(self, driver, resume=None) -> None:
        cfg, p = self.cfg, self.cfg.protocol.params
        v = cfg.compression.plate_speed
        first = self.grain + 1 if resume is not None else 0
        prog = Progress("crush", driver.progress_enabled, label=cfg.run.name)
        for g in range(first, len(self.diameters)):
            self.grain = g
            d = float(self.diameters[g])
            if g > 0 or resume is not None:
                self._scene(driver, d)
            else:
                self.driver = driver
            engine = driver.engine
            rho = cfg.simulation_density
            r = d / 2
            if self.mass_initial is None:
                self.mass_initial = 0.0
            self.mass_initial += float(rho * sphere_volume(r))
            # grain g has id g + 1: its fragments' parent id names the grain
            engine.create_particles([g + 1], [[0.0, 0.0, r]], [r], [rho * sphere_volume(r)],
                                    generation=[0], parent=[0], strength=[0.0], growing=[0])
            driver.set_timestep(stable_timestep(cfg, r))
            self.plate_start = (self.container.z_bottom, self.container.z_top)
            engine.set_wall_velocity("bottom", +v)
            engine.set_wall_velocity("top", -v)
            loading = Loading(name="crush", coordinate=self.displacement, rate=2.0 * v,
                              targets=[0.0, p.max_strain * d], tolerance=1e-12 * d,
                              chunk_steps=p.chunk_steps)
            driver.begin_loading(loading, snapshot=False)
            self._strength = float(engine.particles().strength[0])
            driver.advance(loading, start=1)
            prog.update((g + 1) / len(self.diameters), grain=f"{g + 1}/{len(self.diameters)}",
                        broken=sum(r["broken"] for r in driver.output.rows),
                        force=f"{driver.output.rows[-1]['force']:.4g} N")
        rows = driver.output.rows
        broken = [r for r in rows if r["broken"]]
        self.stage_reports["crush"] = dict(grains=len(rows), broken=len(broken),
                                           events=driver.counters["events"],
                                           wall_time=driver.loading_wall_time())
        if len(broken) < len(rows):
            driver.warn(f"{len(rows) - len(broken)} of {len(rows)} grains did not break within "
                        f"[protocol].max_strain = {p.max_strain:g} of their diameter")
        prog.done(f"{len(broken)} of {len(rows)} grains broke")
