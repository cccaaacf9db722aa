"""Small closed-form mechanics used by the protocol (pure functions, SI units)."""
from __future__ import annotations

import functools

import numpy as np


def rayleigh_timestep(radius, density: float, shear_modulus: float, poisson_ratio: float):
    """Rayleigh time step dt_R = pi r sqrt(rho / G) / (0.1631 nu + 0.8766)  [s].

    The time a Rayleigh surface wave needs to cross a sphere of radius ``r``; the usual
    stability bound for Hertzian DEM (Thornton 2015). Use the smallest radius present.
    """
    return np.pi * np.asarray(radius) * np.sqrt(density / shear_modulus) / (
        0.1631 * poisson_ratio + 0.8766)


def effective_modulus(youngs_modulus: float, poisson_ratio: float) -> float:
    """E* of two bodies of the same material: 1/E* = 2 (1 - nu^2) / E  [Pa]."""
    return youngs_modulus / (2.0 * (1.0 - poisson_ratio ** 2))


def effective_radius(r1, r2):
    """R* = 1 / (1/r1 + 1/r2) [m]; r2 = inf is a flat wall (R* = r1), r2 = -Rc the concave
    inside of a cylinder or sphere of radius Rc (R* = r1 Rc / (Rc - r1))."""
    r1 = np.asarray(r1, float)
    r2 = np.asarray(r2, float)
    flat = np.isinf(r2)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(flat, r1, r1 * r2 / np.where(flat, 1.0, r1 + r2))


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


def tsuji_alpha(restitution: float) -> float:
    """Tsuji's damping prefactor alpha(e), the polynomial LAMMPS' 'damping tsuji' uses."""
    e = restitution
    return float(1.2728 - 4.2783 * e + 11.087 * e ** 2 - 22.348 * e ** 3 + 27.467 * e ** 4
                 - 18.022 * e ** 5 + 4.8218 * e ** 6)


def _impact(beta: float, power: float, peak: float = 1.0) -> float:
    """Restitution of x'' = -x^1.5 - beta x^power x' (a damped Hertz impact in units where
    the peak overlap is ``peak``): Tsuji is power 1/4 (e independent of speed), viscous
    gran/hertz/history power 1/2. The impact speed is the one that reaches ``peak``."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def run(u0):
        def rhs(_, y):
            x = max(y[0], 0.0)
            return [y[1], -x ** 1.5 - beta * x ** power * y[1]]
        out = lambda _, y: y[0] + 1e-12 * u0          # noqa: E731 - back at contact
        out.terminal, out.direction = True, -1
        top = lambda _, y: y[1]                          # noqa: E731 - peak overlap
        sol = solve_ivp(rhs, (0, 100.0 / max(u0, 1e-3) ** 0.2 + 100), [0.0, u0], events=[out, top],
                        rtol=1e-8, atol=1e-10, max_step=0.05)
        return sol.y_events[1][0][0], -sol.y_events[0][0][1] / u0
    # undamped: u0 = sqrt(4/5) peak^(5/4); damping needs more
    u0 = brentq(lambda u: run(u)[0] - peak, 0.5 * peak ** 1.25, 20.0 * peak ** 1.25, xtol=1e-7)
    return run(u0)[1]


@functools.lru_cache(maxsize=32)
def _viscous_damping(restitution: float) -> tuple[float, float]:
    """(beta, e): the dimensionless viscous damping whose reference impact restitutes like
    LAMMPS' Tsuji damping for ``restitution``, and that restitution (speed independent)."""
    from scipy.optimize import brentq
    alpha = tsuji_alpha(restitution)
    e_tsuji = _impact(alpha, 0.25)
    beta = brentq(lambda b: _impact(b, 0.5) - e_tsuji, 0.1 * alpha, 10.0 * alpha, xtol=1e-6)
    return float(beta), float(e_tsuji)


def hertz_history_coefficients(shear_modulus: float, poisson_ratio: float, restitution: float,
                               density: float, diameter: float, force: float,
                               wall: bool = False) -> dict[str, float]:
    """Coefficients of ``gran/hertz/history`` equivalent to pair granular hertz/material.

    Stiffness is exactly Hertz-Mindlin of equal grains: F_n = K_n a delta with a = sqrt(R* delta)
    and K_n = 4/3 E* = 4 G / (3 (1 - nu)); tangential K_t = 8 G* = 4 G / (2 - nu).
    Damping cannot be matched at every overlap: Tsuji's coefficient alpha sqrt(m* K_n a)
    grows as a^(1/2), gran/hertz/history's m* gamma_n a as a, so Tsuji's restitution is the
    same at every impact speed and the viscous one is not. gamma_n [1/(s m)] is chosen so that
    both laws give the same restitution for the impact whose peak force is ``force``, between
    two grains of ``diameter`` (pycrush: the mean grain at the consolidation stress, F = sigma
    d^2); harder impacts are then damped more than Tsuji's, softer ones less. ``wall``: a grain
    on a flat wall (R* = R, m* = m). gamma_t = gamma_n, as pair granular's 'mindlin NULL 1.0'
    damps tangentially with the normal coefficient.
    """
    g, nu = shear_modulus, poisson_ratio
    k_n = 4.0 * g / (3.0 * (1.0 - nu))
    k_t = 4.0 * g / (2.0 - nu)
    mass = density * np.pi / 6.0 * diameter ** 3
    r_star = diameter / 2.0 if wall else diameter / 4.0
    m_star = mass if wall else mass / 2.0
    # F = K_n sqrt(R*) delta^1.5  ->  delta_ref, a_ref = sqrt(R* delta_ref)
    delta = (force / (k_n * np.sqrt(r_star))) ** (2.0 / 3.0)
    a_ref = np.sqrt(r_star * delta)
    # dimensionless (overlap / delta_ref, time / tau, tau^2 = m* / (K_n sqrt(R*) delta_ref^0.5)):
    # Tsuji's damping is alpha x^(1/4) x', the viscous one beta x^(1/2) x', beta = gamma_n a_ref tau
    beta, e_tsuji = _viscous_damping(restitution)
    tau = np.sqrt(m_star / (k_n * a_ref))
    gamma_n = beta / (a_ref * tau)
    return dict(kn=float(k_n), kt=float(k_t), gamma_n=float(gamma_n), gamma_t=float(gamma_n),
                restitution_tsuji=float(e_tsuji))


def hertz_elastic_energy(force, r_star, youngs_modulus: float, poisson_ratio: float) -> float:
    """Elastic energy stored in Hertz contacts [J]: sum of 2/5 F delta, with the overlap
    delta = (F / (4/3 E* sqrt(R*)))^(2/3) (equal materials; pass R* of each contact)."""
    f = np.asarray(force, float)
    e_star = effective_modulus(youngs_modulus, poisson_ratio)
    delta = (np.clip(f, 0.0, None) / (4.0 / 3.0 * e_star * np.sqrt(np.asarray(r_star, float)))) ** (2.0 / 3.0)
    return float(np.sum(0.4 * f * delta))


#: Growth-ramp profiles of a hold: the fraction of the radius change reached at the fraction
#: ``u`` of the ramp's time, the profile's largest rate relative to the linear one, and the
#: inverse (the time fraction at which a fraction of the change is reached).
#: ``ease_out`` grows fast while the fragments are loose and slows to rest as they press on
#: their neighbours (a fast ramp's force overshoot comes from the end of its growth).
RAMP_PROFILES = {
    "linear": (lambda u: u, 1.0, lambda y: y),
    "ease_out": (lambda u: 1.0 - (1.0 - u) ** 2, 2.0, lambda y: 1.0 - np.sqrt(1.0 - y)),
}


def ramp_fraction(u, profile: str = "linear"):
    """Fraction of a ramp's radius change reached at the fraction ``u`` of its time."""
    return RAMP_PROFILES[profile][0](np.clip(u, 0.0, 1.0))


def ramp_time_fraction(y, profile: str = "linear"):
    """Fraction of a ramp's time at which the fraction ``y`` of its radius change is reached
    (the inverse of :func:`ramp_fraction`)."""
    return RAMP_PROFILES[profile][2](np.clip(y, 0.0, 1.0))
