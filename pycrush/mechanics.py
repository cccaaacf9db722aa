"""Small closed-form mechanics used by the protocol (pure functions, SI units)."""
from __future__ import annotations

import numpy as np


def rayleigh_timestep(radius, density: float, shear_modulus: float, poisson_ratio: float):
    """Rayleigh time step dt_R = pi r sqrt(rho / G) / (0.1631 nu + 0.8766)  [s].

    The time a Rayleigh surface wave needs to cross a sphere of radius ``r``; the usual
    stability bound for Hertzian DEM (Thornton 2015). Use the smallest radius present.
    """
    return np.pi * np.asarray(radius) * np.sqrt(density / shear_modulus) / (
        0.1631 * poisson_ratio + 0.8766)


def cylinder_volume(radius: float, height: float) -> float:
    """pi R^2 H  [m^3]."""
    return float(np.pi * radius ** 2 * height)


def sphere_volume(radius):
    """4/3 pi r^3  [m^3]."""
    return 4.0 / 3.0 * np.pi * np.asarray(radius) ** 3


def void_ratio(total_volume: float, solid_volume: float) -> float:
    """e = V_voids / V_solids = V / V_s - 1."""
    if solid_volume <= 0:
        raise ValueError("solid volume must be positive")
    return float(total_volume / solid_volume - 1.0)


def inertial_number(strain_rate: float, diameter: float, density: float, pressure: float) -> float:
    """I = strain_rate d sqrt(rho / p): below ~1e-3 a shear/compression is quasi-static."""
    return float(strain_rate * diameter * np.sqrt(density / pressure))
