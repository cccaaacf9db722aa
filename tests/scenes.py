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

JITTER = 0.02     # perturbed reruns move every centre by up to 2 % of the smallest radius


def jitter(centres, radii, seed: int, fraction: float = JITTER):
    """Centres moved at random by up to ``fraction`` x the smallest radius (0 for seed 0),
    then lifted so that nothing starts below the bottom plate."""
    c = np.array(centres, float)
    if seed:
        rng = np.random.default_rng(seed)
        c += rng.uniform(-1, 1, c.shape) * fraction * float(np.min(radii))
        c[:, 2] = np.maximum(c[:, 2], np.asarray(radii, float))
    return c


class PlacedOedometer(Oedometer):
    def __init__(self, cfg, centres, radii, consolidate: bool = False):
        super().__init__(cfg)
        self.centres, self.radii = np.asarray(centres, float), np.asarray(radii, float)
        self.do_consolidate = consolidate
        self.top = float(np.max(self.centres[:, 2] + self.radii))

    def setup(self, driver):
        self._send(driver, "system", walls=dict(cylinder_radius=self.cfg.specimen.radius,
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
        self._send(driver, "consolidate")       # the loading contact law, velocities zero
        driver.set_timestep(driver.timestep_for(float(self.radii.min())))
        self.stage_reports["prepare"] = dict(particles=n)

    def consolidate(self, driver, resume=None):
        if self.do_consolidate:
            return super().consolidate(driver, resume)
        self.z_bottom0, self.z_top0 = self.container.z_bottom, self.container.z_top


def config(**sections):
    """A configuration for placed scenes: 20 mm cylinder, 8 mm high (only its radius and the
    plates matter), breakage settings given by the test."""
    data = {"run": {"name": "scene", "seed": 1},
            "specimen": {"cylinder_diameter_mm": 20.0, "height_mm": 8.0,
                         "particle_diameter_min_mm": 1.0, "particle_diameter_max_mm": 4.0},
            "compression": {"plate_speed_m_s": 0.01, "displacement_mm": 0.5,
                            "snapshot_interval_mm": 0.25}}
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
