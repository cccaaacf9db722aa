"""The contact law a protocol renders: templates and values for particles and walls.

``[numerics].contact_law``: ``"hertz/material"`` (pair granular, Tsuji damping: faithful) or
``"hertz/history"`` (gran/hertz/history with the same Hertz-Mindlin stiffness and viscous
damping matched to Tsuji's at one reference impact: faster, has an OpenMP variant). A new
law is a pair of templates (particle and wall) and a branch here.
"""
from __future__ import annotations

from ..schema import Config
from ..mechanics import hertz_history_coefficients

LAWS = ("hertz/material", "hertz/history")


def contact_law(cfg: Config, friction: float) -> tuple[list[str], dict, list[str], dict]:
    """(particle templates, their values, wall templates, their values)."""
    m, s = cfg.material, cfg.specimen
    if cfg.numerics.contact_law == "hertz/material":
        values = dict(youngs_modulus=m.youngs_modulus, poisson_ratio=m.poisson_ratio,
                      restitution=m.restitution)
        return ["contact"], dict(values, friction=friction), ["wall_contact"], \
            dict(values, wall_friction=m.wall_friction)
    # damping matched to Tsuji's at the mean grain's contact force at the consolidation
    # stress, F = sigma d^2 (mechanics.hertz_history_coefficients says why one overlap)
    d = 0.5 * (s.d_min + s.d_max)
    args = (m.shear_modulus, m.poisson_ratio, m.restitution, cfg.simulation_density, d,
            cfg.consolidation.stress * d * d)
    pair = hertz_history_coefficients(*args)
    wall = hertz_history_coefficients(*args, wall=True)
    pair = {k: pair[k] for k in ("kn", "kt", "gamma_n", "gamma_t")}
    return ["contact_history"], dict(pair, friction=friction), ["wall_contact_history"], \
        dict(kn=wall["kn"], kt=wall["kt"], wall_gamma_n=wall["gamma_n"],
             wall_gamma_t=wall["gamma_t"], wall_friction=m.wall_friction)
