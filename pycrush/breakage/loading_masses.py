"""Loading mass scaling: the inertial masses of the smallest fragments while the plates move.

With ``[numerics].mass_scaling_fraction = d_s / d_min`` a fragment of mass diameter d < d_s is
integrated with the density rho (d_s / d)^2, which makes its Rayleigh step that of a sphere of
d_s; its physical mass is kept per atom (``true_mass``) for everything but the integration
(docs/mass-scaling.md).
"""
from __future__ import annotations

import numpy as np

from ..run.hooks import StageContext
from .hold import contact_stiffness, hold_masses, motion_after_mass_change, stable_masses


class LoadingMasses:
    def __init__(self, cfg, hold):
        self.density = cfg.simulation_density
        self.hold = hold                  # its contact modulus and rotation factor
        # mass scaling diameter while loading [m]; 0: none
        self.d_scale = cfg.numerics.mass_scaling_fraction * cfg.specimen.d_min
        # with mass scaling the loading masses are the solver's too: they follow the contacts'
        # stiffness as the hold's do ([numerics].loading_stable_omega_dt; 0: size alone)
        self.omega_dt = cfg.numerics.loading_stable_omega_dt if self.d_scale > 0 else 0.0

    def of_size(self, mass: np.ndarray) -> np.ndarray:
        """Inertial masses of new fragments while loading, by their size alone."""
        if self.d_scale <= 0:
            return mass
        return hold_masses(mass, self.density, 0.5 * self.d_scale)

    def stabilize(self, ctx: StageContext) -> int:
        """Every particle's inertial mass set to the larger of its size rule and the mass
        that keeps its stiffest mode, with its contacts as they are now, at omega dt <=
        [numerics].loading_stable_omega_dt at the loading step (:func:`stable_masses`);
        no kinetic energy added (:func:`motion_after_mass_change`: a mass that rises keeps
        its momentum and angular momentum, one that falls its velocity and spin; before
        2026-12-24 a falling mass kept its momentum, which raised its energy, and the spin
        was never rescaled). The masses follow the contacts both ways: a bound that only raised
        them ratcheted them up to 14x the physical mass (median) by the end of a small-study
        run and moved its breakage (2026-12-17). Returns how many particles are above their
        size rule now."""
        engine = ctx.engine
        p = engine.particles()
        order = np.argsort(p.id)
        ids, radius, mass = p.id[order], p.radius[order], p.mass[order]
        physical, velocity, omega = p.physical_mass[order], p.velocity[order], p.omega[order]
        size = self.of_size(physical)
        k = contact_stiffness(ids, radius, engine.contacts(), self.hold.youngs_star)
        target = stable_masses(size, k, ctx.dt, self.hold.rot_factor, self.omega_dt)
        change = np.abs(target - mass) > 1e-12 * mass
        if change.any():
            v, w = motion_after_mass_change(velocity[change], omega[change], mass[change],
                                            target[change])
            engine.set_per_atom(ids[change], mass=target[change], true_mass=physical[change],
                                velocity=v, omega=w)
        return int(np.count_nonzero(target > size * (1.0 + 1e-12)))
