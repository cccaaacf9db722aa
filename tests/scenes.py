"""Hand-placed scenes whose outcome is certain, for the fake engine and for LAMMPS.

``PlacedOedometer`` is the oedometer protocol with grains placed where a test needs them
instead of radius expansion: the system is created with the top plate exactly touching the
highest grain (no plate jump), and consolidation is skipped unless asked for.
``jitter(centres, radii, seed)`` perturbs a scene by a fraction of the smallest radius, so
the perturbed reruns (``-m slow``) show that an outcome does not hinge on exact positions.
"""
from __future__ import annotations

import numpy as np

from pycrush.config import config_from_dict
from pycrush.engine.fake import CylinderWall, FakeEngine, Plane
from pycrush.mechanics import sphere_volume
from pycrush.protocols.oedometer import Oedometer
from pycrush.run.driver import Driver

JITTER = 0.002    # perturbed reruns: radii shrink and centres move by up to 0.2 % of a radius


def jitter(centres, radii, seed: int, fraction: float = JITTER, axes: str = "xyz"):
    """A perturbed copy of a scene (the scene itself for seed 0): each grain shrinks by a
    random 0.5-1 x ``fraction`` of its radius and its centre moves by at most that much along
    ``axes``, so no contact is created that the scene did not have (the gap to every
    neighbour and wall changes by at most what the radii lost). Returns (centres, radii)."""
    c, r = np.array(centres, float), np.array(radii, float)
    if seed:
        rng = np.random.default_rng(seed)
        shrink = fraction * r * rng.uniform(0.5, 1.0, len(r))
        step = rng.normal(size=c.shape)
        step[:, [i for i, a in enumerate("xyz") if a not in axes]] = 0.0
        step /= np.maximum(np.linalg.norm(step, axis=1), 1e-300)[:, None]
        c += step * (shrink * rng.uniform(0, 1, len(r)))[:, None]
        r -= shrink
    return c, r


class PlacedOedometer(Oedometer):
    def __init__(self, cfg, centres, radii, consolidate: bool = False):
        super().__init__(cfg)
        self.centres, self.radii = np.asarray(centres, float), np.asarray(radii, float)
        self.do_consolidate = consolidate
        self.top = float(np.max(self.centres[:, 2] + self.radii))

    def setup(self, driver):
        self.send(driver, "system", walls=dict(cylinder_radius=self.cfg.specimen.radius,
                                               zbot0=0.0, ztop0=self.top))
        from pycrush.protocols.container import Cylinder
        self.container = Cylinder(driver.engine)
        driver.engine.define_walls(self.container.walls)
        return self.container

    def prepare(self, driver, resume=None):
        n = len(self.radii)
        rho = self.cfg.simulation_density
        engine = driver.engine
        engine.create_particles(np.arange(1, n + 1), self.centres, self.radii,
                                rho * sphere_volume(self.radii),
                                generation=np.zeros(n, np.int64), parent=np.zeros(n, np.int64),
                                strength=np.zeros(n), growing=np.zeros(n, np.int64))
        self.mass_initial = float(rho * sphere_volume(self.radii).sum())
        self.send(driver, "consolidate")       # the loading contact law, velocities zero
        driver.set_timestep(driver.timestep_for(float(self.radii.min())))
        self.stage_reports["prepare"] = dict(particles=n)

    def consolidate(self, driver, resume=None):
        if self.do_consolidate:
            return super().consolidate(driver, resume)
        self.z_bottom0, self.z_top0 = self.container.z_bottom, self.container.z_top


QUARTZ_GPA = 94.5


def config(**sections):
    """A configuration for placed scenes: 20 mm cylinder, 8 mm high (only its radius and the
    plates matter), breakage settings given by the test."""
    data = {"run": {"name": "scene", "seed": 1},
            "specimen": {"cylinder_diameter_mm": 20.0, "height_mm": 8.0,
                         "particle_diameter_min_mm": 1.0, "particle_diameter_max_mm": 4.0},
            "compression": {"plate_speed_m_s": 0.01, "displacement_mm": 0.5,
                            "snapshot_interval_mm": 0.25}}
    if "breakage" in sections:
        # the placed scenes and their margins were worked out with quartz's modulus in A_F
        # (the default until the calibration of 2026-12-18): they keep it, so that what they
        # check does not move with the calibrated value
        data["breakage"] = {"grain_youngs_modulus_gpa": QUARTZ_GPA}
    for name, values in sections.items():
        data.setdefault(name, {}).update(values)
    return config_from_dict(data)


def fake_factory(cfg, top: float, stiffness: float = 1e6, damping: float = 2.0):
    """Engines for a Driver: a FakeEngine with the cylinder's walls (plates at 0 and top)."""
    def make(run_dir, comm=None, append_log=False):
        return FakeEngine(walls=dict(bottom=Plane(+1.0, 0.0), top=Plane(-1.0, top),
                                     side=CylinderWall(cfg.specimen.radius)),
                          stiffness=stiffness, damping=damping, box=0.1)
    return make


def placed_driver(cfg, run_dir, centres, radii, engine="fake", consolidate=False, hooks=None,
                  **fake):
    protocol = PlacedOedometer(cfg, centres, radii, consolidate=consolidate)
    factory = fake_factory(cfg, protocol.top, **fake) if engine == "fake" else None
    return Driver(cfg, run_dir, protocol, engine_factory=factory, progress=False, hooks=hooks)


def square_layer(n_side: int, r: float, z: float | None = None):
    """n_side x n_side grains of radius r touching in a square lattice on the bottom plate."""
    k = np.arange(n_side) - (n_side - 1) / 2
    x, y = np.meshgrid(2 * r * k, 2 * r * k)
    z = r if z is None else z
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)]), np.full(x.size, r)


def hex_layer(r: float, z: float | None = None):
    """Seven grains of radius r: one at the axis, six around it touching it and each other;
    inside a cylinder of radius 3 r they also touch the side wall (a confined layer)."""
    a = np.arange(6) * np.pi / 3
    x = np.r_[0.0, 2 * r * np.cos(a)]
    y = np.r_[0.0, 2 * r * np.sin(a)]
    return np.column_stack([x, y, np.full(7, r if z is None else z)]), np.full(7, r)


HEX_R = 1.5e-3


def hex_config(**breakage):
    """The hexagonal layer of 3 mm grains (hex_layer(HEX_R)) in a cylinder of radius 3 r,
    crushed by 0.6 mm with 4-fragment breakage (d_limit = 1.12 mm stops generation 3);
    the concurrent expansion unless ``expansion`` says otherwise (its tests are about the
    ramp)."""
    return config(specimen={"cylinder_diameter_mm": 6 * HEX_R * 1e3 - 0.01,
                            "particle_diameter_min_mm": 2.2, "particle_diameter_max_mm": 2.2},
                  compression={"plate_speed_m_s": 0.01, "displacement_mm": 0.6,
                               "snapshot_interval_mm": 0.2},
                  breakage={"enabled": True, "configuration": 4, "check_interval_s": 1.9e-5,
                            "comminution_limit": 0.51, **{"expansion": "concurrent", **breakage}})


class Sabotage:
    """A hook that, after the first chunk, pushes the outermost grain beyond the side wall
    and sends it outwards ("escape"), gives it a NaN velocity ("nan"), or kicks it sideways
    at 1 m/s ("kick")."""
    name = "sabotage"

    def __init__(self, how):
        self.how, self.done = how, False

    def __getattr__(self, name):              # every other hook method: the base's no-op
        from pycrush.run.hooks import Hook
        return getattr(Hook(), name)

    def after_chunk(self, ctx, steps):
        if self.done:
            return
        self.done = True
        p = ctx.engine.particles()
        k = int(np.argmax(np.hypot(p.position[:, 0], p.position[:, 1]) + 1e-9 * -p.id))
        x, ids = p.position[k].copy(), p.id[k:k + 1]
        unit = np.array([x[0], x[1], 0.0]) / max(np.hypot(x[0], x[1]), 1e-300)
        if self.how == "escape":
            x[:2] = unit[:2] * (ctx.container.radius + 0.2e-3)
            ctx.engine.set_per_atom(ids, position=x[None], velocity=(0.5 * unit)[None])
        elif self.how == "kick":
            ctx.engine.set_per_atom(ids, velocity=[[1.0, 0.0, 0.0]])
        else:
            ctx.engine.set_per_atom(ids, velocity=np.full((1, 3), np.nan))


class MassTrace:
    """A hook: after every chunk (so around every hold the breakage hook ran in it), every
    particle's mass; a particle present at two of these moments must have kept its mass to
    the last bit (``changed`` lists those that did not, ``compared`` counts the checks)."""
    name = "mass_trace"

    def __init__(self):
        self.last, self.changed, self.compared = {}, [], 0

    def __getattr__(self, name):              # every other hook method: the base's no-op
        from pycrush.run.hooks import Hook
        return getattr(Hook(), name)

    def after_chunk(self, ctx, steps):
        p = ctx.engine.particles()
        now = dict(zip(p.id.tolist(), p.mass.tolist()))
        common = now.keys() & self.last.keys()
        self.compared += len(common)
        self.changed += [i for i in common if now[i] != self.last[i]]
        self.last = now


# A bare LAMMPS setup for engine tests that place their particles themselves (no walls):
# SI units, a 20 mm box, pycrush's per-atom values, Hertz-Mindlin with Tsuji damping.
SETUP = """
units si
atom_style sphere 1
atom_modify map array
boundary f f f
comm_modify vel yes
region box block -0.01 0.01 -0.01 0.01 -0.01 0.01 units box
create_box 1 box
fix pc_state all property/atom i_generation i_parent d_strength i_growing ghost yes
pair_style granular
pair_coeff * * hertz/material 7.8e9 0.5 0.3 tangential mindlin NULL 1.0 0.5 damping tsuji
fix pc_nve all nve/sphere
timestep 1e-7
thermo_modify lost error
"""


LATTICE_LAW = "hertz/material 7.8e9 0.5 0.3 tangential mindlin NULL 1.0 0.5 damping tsuji"


def loaded_lattice(engine, side: int, r: float = 1e-3, spacing: float = 1.98e-3, seed: int = 7):
    """side^3 spheres of radius r on a cubic lattice centred on the origin, overlapping their
    neighbours by 2 r - spacing and plane walls (fixes lattice_x/y/z, SETUP's contact law) by
    1 % of r, kicked by seeded random velocities (0.02 m/s) and spins (20 rad/s): a loaded,
    frictional packing whose contacts carry tangential history once it has run. The box
    (SETUP: 20 mm) must hold it. Returns (ids, positions)."""
    half = (side - 1) / 2 * spacing + r - 0.01 * r
    for a in "xyz":
        engine.command(f"fix lattice_{a} all wall/gran granular {LATTICE_LAW} {a}plane "
                       f"{-half!r} {half!r}")
    k = (np.arange(side) - (side - 1) / 2) * spacing
    x, y, z = np.meshgrid(k, k, k, indexing="ij")
    pos = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    ids = np.arange(1, len(pos) + 1)
    mass = 2650.0 * 4 / 3 * np.pi * r ** 3
    engine.create_particles(ids, pos, radius=np.full(len(ids), r), mass=np.full(len(ids), mass))
    rng = np.random.default_rng(seed)
    engine.set_per_atom(ids, velocity=rng.normal(0.0, 0.02, (len(ids), 3)),
                        omega=rng.normal(0.0, 20.0, (len(ids), 3)))
    return ids, pos


def run_on_two_ranks(script: str, tmp_path) -> list[str]:
    """Run a Python ``script`` under ``mpiexec -n 2`` (the wheel's), with tests/ and
    tests/engine/ on its path; returns the words after ``RESULT`` of the line it prints."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    here = Path(__file__).resolve().parent
    path = tmp_path / "two_ranks.py"
    path.write_text(f"import sys\nsys.path.insert(0, {str(here)!r})\n"
                    f"sys.path.insert(0, {str(here / 'engine')!r})\n" + script)
    bin_ = Path(sys.executable).parent
    res = subprocess.run([str(bin_ / "mpiexec"), "-n", "2", sys.executable, str(path)],
                         capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert res.returncode == 0, res.stderr[-2000:]
    return [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT")][0].split()[1:]
