"""Configuration schema: every key of every section, declared once with its type, unit,
allowed range and default, as frozen dataclasses (SI inside through properties), and the
validation of one table against it.

This module imports nothing of the package: the protocols declare their own ``Parameters``
with :func:`_spec` and type against :class:`Config` from here, while :mod:`pycrush.config`
(reading a TOML file, presets, cross-key checks) sits above both and needs the protocol
registry to validate ``[protocol]``. Errors are :class:`ConfigError`, one line naming the
key (``[section].key``) and the allowed values.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w


class ConfigError(ValueError):
    """Invalid configuration: the message is one line naming the key and allowed values."""


def _spec(default, lo=None, hi=None, choices=None, lo_open=False, hi_open=False, doc=""):
    return field(default=default, metadata=dict(lo=lo, hi=hi, choices=choices,
                                                lo_open=lo_open, hi_open=hi_open, doc=doc))


@dataclass(frozen=True)
class RunSection:
    name: str = _spec("run", doc="label of the run, used in reports")
    seed: int = _spec(1, lo=0, doc="seed of every random choice (placement, orientation, strength)")
    output: str = _spec("", doc="run folder; default runs/<name>; relative paths are from the working directory")
    templates: str = _spec("", doc="folder of the user's own LAMMPS templates; default: the "
                                   "project's templates/; a relative path is from the "
                                   "configuration file's folder")
    preset: str = _spec("", choices=("", "fast"),
                        doc="'' = every default faithful to the paper; 'fast' = the measured "
                            "speed/accuracy trade-off of docs/speed-and-accuracy.md (keys set in the "
                            "file still win)")


@dataclass(frozen=True)
class SpecimenSection:
    cylinder_diameter_mm: float = _spec(60.0, lo=0.0, lo_open=True)
    height_mm: float = _spec(15.0, lo=0.0, lo_open=True)
    particle_diameter_min_mm: float = _spec(2.5, lo=0.0, lo_open=True)
    particle_diameter_max_mm: float = _spec(5.0, lo=0.0, lo_open=True)
    size_distribution: str = _spec("uniform_number", choices=("uniform_number",),
                                   doc="diameters uniform by NUMBER between min and max")
    void_ratio: float = _spec(0.63, lo=0.35, hi=2.0, lo_open=True,
                              doc="target after radius expansion; below 0.35 (solid fraction 0.74, "
                                  "the densest sphere packing) growth cannot reach it without overlap")
    growth_start_fraction: float = _spec(0.5, lo=0.1, hi=1.0, doc="radii start at this fraction of final")
    growth_steps: int = _spec(20000, lo=1)
    relax_steps: int = _spec(10000, lo=0)
    growth_update_every: int = _spec(50, lo=1, doc="steps between radius updates during growth")
    friction_during_growth: float = _spec(0.0, lo=0.0, hi=10.0,
                                          doc="particle friction while radii grow (frictionless gives denser packings)")

    @property
    def radius(self) -> float:
        return 0.5e-3 * self.cylinder_diameter_mm

    @property
    def height(self) -> float:
        return 1e-3 * self.height_mm

    @property
    def d_min(self) -> float:
        return 1e-3 * self.particle_diameter_min_mm

    @property
    def d_max(self) -> float:
        return 1e-3 * self.particle_diameter_max_mm


@dataclass(frozen=True)
class MaterialSection:
    shear_modulus_gpa: float = _spec(3.0, lo=0.0, lo_open=True, doc="contact-model shear modulus G")
    poisson_ratio: float = _spec(0.3, lo=0.0, hi=0.5, hi_open=True)
    density_kg_m3: float = _spec(2650.0, lo=0.0, lo_open=True)
    friction: float = _spec(0.577, lo=0.0, hi=10.0, doc="particle-particle friction coefficient")
    wall_friction: float = _spec(0.0, lo=0.0, hi=10.0, doc="particle-wall friction (smooth walls by default)")
    restitution: float = _spec(0.5, lo=0.05, hi=1.0, doc="normal coefficient of restitution (Tsuji damping)")

    @property
    def shear_modulus(self) -> float:
        return 1e9 * self.shear_modulus_gpa

    @property
    def youngs_modulus(self) -> float:
        return 2.0 * self.shear_modulus * (1.0 + self.poisson_ratio)


@dataclass(frozen=True)
class ConsolidationSection:
    mode: str = _spec("isotropic", choices=("isotropic", "k0"),
                      doc="isotropic (the paper): both plates and the side wall's radius are "
                          "servo-controlled to the target, the radius frozen when loading starts; "
                          "k0: plates only, the side wall stays where preparation left it")
    stress_kpa: float = _spec(100.0, lo=0.0, lo_open=True,
                              doc="target stress on both plates (and, isotropic, on the side wall)")
    tolerance: float = _spec(0.02, lo=0.0, hi=0.5, lo_open=True, doc="relative stress tolerance")
    servo_speed_max_m_s: float = _spec(0.05, lo=0.0, lo_open=True, doc="largest plate speed of the servo")
    servo_gain: float = _spec(0.5, lo=0.0, hi=10.0, lo_open=True,
                              doc="plate speed = gain * v_max * (sigma - target)/target, clipped to v_max")
    chunk_steps: int = _spec(200, lo=1)
    settle_chunks: int = _spec(5, lo=1, doc="consecutive chunks within tolerance that count as settled")
    kinetic_tolerance: float = _spec(1e-4, lo=0.0, lo_open=True,
                                     doc="settled also needs the kinetic energy below this x "
                                         "(target stress x specimen volume)")
    max_steps: int = _spec(400000, lo=1)

    @property
    def stress(self) -> float:
        return 1e3 * self.stress_kpa


@dataclass(frozen=True)
class CompressionSection:
    plate_speed_m_s: float = _spec(0.01, lo=0.0, lo_open=True, doc="speed of EACH plate; they close at twice this")
    displacement_mm: float = _spec(3.75, lo=0.0, lo_open=True, doc="total change of specimen height")
    snapshot_interval_mm: float = _spec(0.375, lo=0.0, lo_open=True)
    record_interval_mm: float = _spec(0.01, lo=0.0, lo_open=True,
                                      doc="plate displacement between rows of the dense compression "
                                          "record (results.h5:/record: stresses, height, void ratio; "
                                          "no dumps)")
    checkpoint_interval_mm: float = _spec(0.0, lo=0.0,
                                          doc="plate displacement between checkpoints inside a "
                                              "snapshot interval (0: at snapshots only); a run "
                                              "stopped by a time limit or a kill loses at most "
                                              "this much loading when resumed")
    chunk_steps: int = _spec(500, lo=1, doc="longest chunk of steps between hooks (guards, progress)")
    reload_at_checkpoint: bool = _spec(True, doc="after each checkpoint continue from the reloaded "
                                                 "restart, so a resumed run follows the same path")

    @property
    def plate_speed(self) -> float:
        return self.plate_speed_m_s

    @property
    def displacement(self) -> float:
        return 1e-3 * self.displacement_mm

    @property
    def snapshot_interval(self) -> float:
        return 1e-3 * self.snapshot_interval_mm

    @property
    def checkpoint_interval(self) -> float:
        return 1e-3 * self.checkpoint_interval_mm


@dataclass(frozen=True)
class NumericsSection:
    timestep_safety: float = _spec(0.2, lo=0.0, hi=1.0, lo_open=True,
                                   doc="time step = safety x Rayleigh step of the smallest particle")
    neighbor_skin_fraction: float = _spec(0.1, lo=0.01, hi=1.0, doc="neighbour skin / smallest diameter")
    neighbor_style: str = _spec("bin", choices=("bin", "multi", "auto"),
                                doc="LAMMPS' neighbour-list binning: bin (one bin size, set by the "
                                    "largest particle) or multi (bins per size collection: three "
                                    "diameter classes up to 1.1 x the largest grain; fewer "
                                    "candidate pairs once small fragments are many); auto: bin, "
                                    "and multi from the first checkpoint reload at which the "
                                    "specimen holds more than neighbor_multi_above particles")
    region_hold_skin_factor: float = _spec(1.0, lo=1.0, hi=10.0,
                                           doc="with [breakage].hold_region_radii > 0: the neighbour "
                                               "skin while a hold moves a region, in skins of the "
                                               "loading (neighbor_skin_fraction); LAMMPS rebuilds "
                                               "every particle's lists when one has moved half the "
                                               "skin, and the pairs a larger skin adds are computed "
                                               "for the moving particles only. What a radius grows "
                                               "in one run stays bound by the loading's skin "
                                               "([breakage].hold_growth_per_run)")
    neighbor_multi_above: int = _spec(15000, lo=1,
                                      doc="neighbor_style = auto: the particle count above which "
                                          "a reload switches to multi (multi 0.94-1.08x below "
                                          "about 15,000 particles, 1.33x at 49,000 at paper scale: "
                                          "docs/paper-scale.md)")
    contact_reads: str = _spec("pair_list", choices=("pair_list", "builtin"),
                               doc="how the contacts are read inside LAMMPS: pair_list (pycrush's "
                                   "plugin computes, from a copy of the pair style's neighbour "
                                   "list; built once with g++, LAMMPS' own computes where that "
                                   "fails) or builtin (LAMMPS' pair/local and contact/atom, which "
                                   "build a list of their own after every re-neighbouring); the "
                                   "same contacts to the bit")
    walls_near_only: bool = _spec(True, doc="the wall fixes look only at the particles that "
                                            "could touch their wall before they are looked at "
                                            "again (a group renewed at every neighbour build by "
                                            "a pycrush plugin built once with g++; every particle "
                                            "where that fails), and in holds that move a "
                                            "region not the frozen particles, whose wall "
                                            "contacts are kept from the hold's first run: the "
                                            "same forces to the bit, 1.03x (whole-specimen "
                                            "steps) and 1.17x (region holds, with the frozen "
                                            "ones kept) at 33,000 particles")
    thermo_every: int = _spec(1000, lo=1)
    contact_law: str = _spec("hertz/material", choices=("hertz/material", "hertz/history"),
                             doc="hertz/material: pair granular, Tsuji damping (faithful); "
                                 "hertz/history: gran/hertz/history, the same Hertz-Mindlin "
                                 "stiffness, viscous damping matched to Tsuji's at the "
                                 "consolidation contact force (faster; has an OpenMP variant)")
    density_scaling: float = _spec(1.0, lo=1.0, hi=1e4,
                                   doc="every mass x this factor (time step grows with its square "
                                       "root; the inertial number too): quasi-static speed-up")
    # on (1) since 2026-12-19: measured against the unscaled run for 4, 9, 21 and 45
    # fragments (docs/mass-scaling.md), nothing resolved, 1.5-3.5x faster
    mass_scaling_fraction: float = _spec(1.0, lo=0.0, hi=1.0,
                                         doc="while loading, fragments whose mass diameter d is "
                                             "below d_s = this x [specimen].particle_diameter_"
                                             "min_mm integrate with m (d_s/d)^2, the time step of "
                                             "d_s (physical mass kept per atom); 0: off (true "
                                             "masses, the step of the smallest fragment); 1: no "
                                             "fragment sets a smaller step than the smallest grain")
    loading_stable_omega_dt: float = _spec(1.4, lo=0.0, hi=2.0,
                                           doc="with mass_scaling_fraction > 0: at every breakage "
                                               "check of the loading each particle's inertial mass "
                                               "is the larger of its size rule and the mass that "
                                               "keeps its stiffest mode, with its contacts now, at "
                                               "this omega dt at the loading step (velocity Verlet "
                                               "with this damping is stable below 1.62; the size "
                                               "rule is blind to a Hertz contact stiffening with "
                                               "stress); 0: size alone")
    mpi_balance_threshold: float = _spec(1.05, lo=0.0, hi=10.0,
                                         doc="on more than one MPI rank: when particles were "
                                             "created or deleted and the largest rank holds more "
                                             "than this x the mean number of particles, LAMMPS' "
                                             "balance command moves the sub-domain cuts (broken "
                                             "grains cluster, so one rank fills up); 0: never")
    omp_threads: int = _spec(1, lo=1, hi=256, doc="OpenMP threads per MPI rank (LAMMPS OPENMP "
                                                  "package; only hertz/history has /omp pair code)")
    return_escaped_max: int = _spec(50, lo=0,
                                    doc="after every LAMMPS run, particles whose centre has passed a "
                                        "wall (a region wall then holds them no more and they leave "
                                        "the box) are put back touching it from inside, at rest, and "
                                        "counted with a warning; more than this many at once (the "
                                        "pieces of one 45-fragment breakage are fewer) is a blow-up "
                                        "and stops the run; 0: any escape stops the run")
    kinetic_energy_limit: float = _spec(1.0, lo=0.0, lo_open=True,
                                        doc="stop the run when the kinetic energy exceeds this x the "
                                            "energy available: plate work during compression + the "
                                            "kinetic and elastic energy at its start (a blow-up)")


@dataclass(frozen=True)
class BreakageSection:
    enabled: bool = _spec(False, doc="break particles during compression")
    configuration: int = _spec(4, choices=(4, 9, 21, 45), doc="Apollonian fragments per breakage")
    pattern_file: str = _spec("", doc="user fragment pattern: JSON or CSV of x, y, z, r in units "
                                      "of the parent radius (docs/breakage.md); overrides "
                                      "configuration; a relative path is from the "
                                      "configuration file's folder")
    check_interval_s: float = _spec(8e-5, lo=0.0, lo_open=True,
                                    doc="simulated time between breakage checks [s] (8e-5 s: 100 "
                                        "steps of the small sample at the default time step)")
    ramp_duration_s: float = _spec(3.2e-3, lo=0.0, lo_open=True,
                                   doc="simulated time over which fragment radii grow to s x "
                                       "inscribed [s] (4000 steps of the small sample)")
    ramp_update_interval_s: float = _spec(8e-6, lo=0.0, lo_open=True,
                                          doc="simulated time between radius updates of growing "
                                              "fragments [s]")
    # static_solve by default: the paper's internal cycle (fragments grow and relax with the
    # walls held, and do not break meanwhile), solved as a static problem inside LAMMPS: the
    # step of the original grains with per-particle masses, one continuous growth ramp, an
    # end decided by a halt rule. quasi_static is the former hold (increments with Python-side
    # relaxation, mostly ended by relax_max_s); concurrent grows while the loading goes on
    # and moves with its ramp duration (docs/convergence-*.md, docs/breakage.md).
    expansion: str = _spec("static_solve", choices=("concurrent", "quasi_static", "static_solve"),
                           doc="static_solve: the walls are held while a batch grows in one "
                               "continuous ramp of hold_ramp_steps and relaxes until it and its "
                               "neighbours are static (hold_tolerance, hold_speed_m_s), inside "
                               "LAMMPS, at the original grains' step with scaled masses; "
                               "quasi_static: the same hold in expansion_increments increments, "
                               "each relaxed to relax_tolerance or relax_max_s; concurrent: "
                               "fragments grow over ramp_duration_s while the loading goes on "
                               "(not converged in the ramp; docs/breakage.md)")
    sibling_contacts: str = _spec("count", choices=("count", "ignore"),
                                  doc="count: a contact with a fragment of the same parent counts in "
                                      "F_max like any other; ignore: it does not (the overlap the "
                                      "expansion made between siblings is not a load)")
    expansion_increments: int = _spec(10, lo=1, hi=1000,
                                      doc="quasi_static: equal steps of radius in which a batch "
                                          "grows, each followed by relaxation")
    relax_tolerance: float = _spec(0.01, lo=0.0, hi=1.0, lo_open=True,
                                   doc="quasi_static: mean unbalanced force / mean contact force "
                                       "below which a relaxation ends")
    relax_max_s: float = _spec(4e-4, lo=0.0, lo_open=True,
                               doc="quasi_static: longest relaxation after one increment [s]")
    # 500 since 2026-12-22: equivalent to 1,000 in events, B_r, alpha and p_y as ensembles
    # (4 and 45 fragments, and at the paper scale's breakage intensity) with half the held
    # steps (docs/convergence-static_solve.md, first section)
    hold_ramp_steps: int = _spec(500, lo=10, hi=10_000_000,
                                 doc="static_solve: steps (at the original grains' step) over which "
                                     "new fragments grow from inscribed to final radius")
    hold_ramp_profile: str = _spec("linear", choices=("linear", "ease_out"),
                                   doc="static_solve: how the radius grows over the ramp: linear "
                                       "in time, or ease_out (fast first, slowing to rest at the "
                                       "end: r0 + dr (1 - (1 - u)^2)); measured: it crushes more "
                                       "than linear at 500 steps (docs/breakage.md)")
    hold_tolerance: float = _spec(0.01, lo=0.0, hi=1.0, lo_open=True,
                                  doc="static_solve: the hold ends when the mean |net force| of the "
                                      "fragments and the particles touching them is below this x "
                                      "the mean normal force of their contacts ...")
    hold_speed_m_s: float = _spec(0.01, lo=0.0, lo_open=True,
                                  doc="static_solve: ... and none of them without a particle "
                                      "contact moves faster than this [m/s] (a flying fragment has "
                                      "no unbalanced force)")
    hold_growth_per_run: float = _spec(0.125, lo=0.0, hi=0.25, lo_open=True,
                                       doc="static_solve: most a growing radius changes within one "
                                           "run of a hold, as a fraction of the neighbour skin (growth "
                                           "triggers no neighbour rebuild; above 0.25 two growing "
                                           "neighbours could close by more than half the skin). A "
                                           "breakage check follows every run, so it also sets how "
                                           "often particles are checked while fragments grow")
    # 0 by default: converged at 8 on the small study specimen (2 and 4 break more), whose
    # regions at 8 are most of it; at paper scale 8 moves a tenth and is 1.27x faster over
    # whole 4-fragment runs, but one of its two runs there went unstable at 24 % strain (the
    # spin of four growing fragments, amplified by growth at constant spin, since fixed; no
    # whole region run since: docs/convergence-static_solve.md, docs/paper-scale.md)
    hold_region_radii: float = _spec(0.0, lo=0.0, hi=100.0,
                                     doc="static_solve: 0, the whole specimen moves during a hold; "
                                         "> 0, only particles within this many parent radii of a "
                                         "breaking parent's surface move, every other one is frozen "
                                         "at rest, not integrated, and its contacts with frozen ones "
                                         "(with walls_near_only its wall contacts too) are not computed "
                                         "(a LAMMPS plugin pycrush compiles at first use with g++; without "
                                         "a compiler, a warning and the whole specimen moves); "
                                         "the frozen ones get their velocities back after the hold")
    hold_max_steps: int = _spec(50_000, lo=1, doc="static_solve: most relaxation steps after the "
                                                 "ramp (the cap; its share is in /checks hold_end)")
    hold_mass_scaling: bool = _spec(True, doc="static_solve: during a hold, particles lighter than "
                                              "the lightest original grain get the mass that makes "
                                              "them stable at its step (true masses come back after)")
    # 1 by default: at 0.5 the events, p_y and the curve are the same and B_r is 4.3 ± 1.5 %
    # higher (45 fragments, 32 seeds a side), at 37 % more held steps: the ramp's halved time
    # (hold_ramp_steps count steps), since 0.25 with a 4x ramp moves nothing resolved. A longer step stays stable (the stiffness bound below raises the masses it
    # would make unstable) but is not the same physics: each hold ends in a static state
    # with less of the specimen's stress (median 0.884 of it kept at 2x against 0.953),
    # B_r -14 % at 1.5x and -38 % at 2x (docs/convergence-static_solve.md)
    hold_timestep_factor: float = _spec(1.0, lo=0.0, lo_open=True, hi=4.0,
                                        doc="static_solve: the hold's time step is this times "
                                            "[numerics].timestep_safety x the Rayleigh step of the "
                                            "smallest original grain (above 1 it needs "
                                            "hold_mass_scaling and hold_stable_omega_dt > 0, which "
                                            "raise the masses the longer step would make unstable); "
                                            "hold_ramp_steps and hold_max_steps stay in steps; "
                                            "above 1 each hold keeps less stress and less breaks")
    hold_stable_omega_dt: float = _spec(0.8, lo=0.0, hi=2.0,
                                        doc="static_solve, with hold_mass_scaling: after every run of "
                                            "a hold each particle's mass is raised where its contacts' "
                                            "stiffness would give its stiffest mode a larger omega dt "
                                            "(velocity Verlet is stable below 2); 0: masses of size "
                                            "alone (the rule before 2026-12-17, which let overlapping "
                                            "siblings hold in a limit cycle to the step cap)")
    strength_mpa: float = _spec(3000.0, lo=0.0, lo_open=True, doc="sigma_lim0: strength at d0")
    reference_diameter_mm: float = _spec(3.0, lo=0.0, lo_open=True, doc="d0")
    weibull_modulus: float = _spec(10.0, lo=0.0, lo_open=True, doc="m (size effect exponent -3/m)")
    strength_distribution: str = _spec("size_mean", choices=("size_mean", "weibull"),
                                       doc="size_mean: every particle the mean of its size (paper); "
                                           "weibull: own draw whose mean follows the size law")
    grain_youngs_modulus_gpa: float = _spec(72.0, lo=0.0, lo_open=True,
                                            doc="grain modulus in the contact area A_F, calibrated "
                                                "so that the paper's specimen yields at about the "
                                                "paper's 24 MPa (docs/breakage.md; quartz's 94.5 "
                                                "before 2026-12-18)")
    grain_poisson_ratio: float = _spec(0.08, lo=0.0, hi=0.5, hi_open=True, doc="quartz 0.08")
    area_radius: str = _spec("particle", choices=("contact", "particle"),
                             doc="R in the Hertz area: the particle's own R (its platen crushing "
                                 "load, the default) or R* of each contact")
    comminution_limit: float = _spec(0.25, lo=0.0, hi=1.0,
                                     doc="d_limit / d_min of the initial specimen; smaller never break")
    prescreen: bool = _spec(True, doc="while no fragment grows, end a check after one LAMMPS-side "
                                      "maximum of the contact forces when it is below every "
                                      "particle's F_lim (the same decisions, less extraction)")
    adaptive_timestep: bool = _spec(True, doc="recompute the Rayleigh step after each breakage batch")
    ramp_energy_factor: float = _spec(1.0, lo=0.0, lo_open=True,
                                      doc="warn when the kinetic energy after a ramp exceeds this x "
                                          "the energy fed in during it (plate work + growth work)")
    seed: int = _spec(1, lo=0, doc="seed of orientations and Weibull draws")
    verify_decisions: bool = _spec(False, doc="debug: at every check also assess all contacts "
                                              "gathered on every rank and stop if the distributed "
                                              "decision differs (costly; for MPI tests)")

    @property
    def strength(self) -> float:
        return 1e6 * self.strength_mpa

    @property
    def reference_diameter(self) -> float:
        return 1e-3 * self.reference_diameter_mm

    @property
    def grain_youngs_modulus(self) -> float:
        return 1e9 * self.grain_youngs_modulus_gpa


@dataclass(frozen=True)
class ProtocolSection:
    """``[protocol]``: ``name`` picks the test (pycrush.protocols); every other key is one of
    that protocol's own ``Parameters`` (declared in its module, validated like every key)."""
    name: str = "oedometer"
    params: Any = None

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, **(dataclasses.asdict(self.params) if self.params else {})}


SECTIONS = {
    "run": RunSection,
    "specimen": SpecimenSection,
    "material": MaterialSection,
    "consolidation": ConsolidationSection,
    "compression": CompressionSection,
    "numerics": NumericsSection,
    "breakage": BreakageSection,
}
TABLES = (*SECTIONS, "protocol")


@dataclass(frozen=True)
class Config:
    run: RunSection = RunSection()
    specimen: SpecimenSection = SpecimenSection()
    material: MaterialSection = MaterialSection()
    consolidation: ConsolidationSection = ConsolidationSection()
    compression: CompressionSection = CompressionSection()
    numerics: NumericsSection = NumericsSection()
    breakage: BreakageSection = BreakageSection()
    protocol: ProtocolSection = ProtocolSection()
    source: str = ""  # path of the TOML file it came from, "" if built in code
    notes: tuple[str, ...] = ()  # e.g. preset values the file overrides (the CLI prints them)

    @property
    def simulation_density(self) -> float:
        """Density LAMMPS integrates with [kg/m3]: the material's x [numerics].density_scaling."""
        return self.material.density_kg_m3 * self.numerics.density_scaling

    def run_dir(self) -> Path:
        return Path(self.run.output or f"runs/{self.run.name}")

    def as_dict(self) -> dict[str, dict[str, Any]]:
        out = {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}
        out["protocol"] = self.protocol.as_dict()
        return out


def _describe(f: dataclasses.Field) -> str:
    m = f.metadata
    if m.get("choices"):
        return "one of " + ", ".join(repr(c) for c in m["choices"])
    lo, hi = m.get("lo"), m.get("hi")
    kind = f.type if isinstance(f.type, str) else f.type.__name__
    article = "an" if kind[:1] in "aeiou" else "a"
    if lo is None and hi is None:
        return f"{article} {kind}"
    left = "(" if m.get("lo_open") else "["
    right = ")" if m.get("hi_open") else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    if hi is None:
        right = ")"
    return f"{article} {kind} in {left}{lo_s}, {hi_s}{right}"


def _check_value(section: str, f: dataclasses.Field, value: Any) -> Any:
    key = f"[{section}].{f.name}"
    kind = f.type if isinstance(f.type, str) else f.type.__name__
    allowed = _describe(f)
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} = {value!r}: must be {allowed}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key} = {value!r}: must be {allowed}")
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} = {value!r}: must be {allowed}")
    elif kind == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r}: must be {allowed}")
    elif kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r}: must be true or false")
    m = f.metadata
    if m.get("choices") and value not in m["choices"]:
        raise ConfigError(f"{key} = {value!r}: must be {allowed}")
    lo, hi = m.get("lo"), m.get("hi")
    if lo is not None and (value < lo or (m.get("lo_open") and value == lo)):
        raise ConfigError(f"{key} = {value!r}: must be {allowed}")
    if hi is not None and (value > hi or (m.get("hi_open") and value == hi)):
        raise ConfigError(f"{key} = {value!r}: must be {allowed}")
    return value


# keys that were replaced: the error names the new key (steps -> simulated seconds, so that
# time step, mass scaling and plate speed no longer change what a ramp or a check means)
RENAMED = {
    ("breakage", "ramp_steps"): "ramp_duration_s (simulated seconds; 4000 steps of the small "
                                "sample's default step are 3.2e-3 s)",
    ("breakage", "check_interval"): "check_interval_s (simulated seconds; 100 steps = 8e-5 s)",
    ("breakage", "ramp_update_every"): "ramp_update_interval_s (simulated seconds; 10 steps = 8e-6 s)",
    ("numerics", "mass_scaling_diameter_mm"): "mass_scaling_fraction (of [specimen]."
                                              "particle_diameter_min_mm; 1 = the smallest grain)",
}


def build_section(name: str, values: dict[str, Any], sections: dict = SECTIONS):
    """Validate one ``[name]`` table and return its frozen dataclass."""
    cls = sections[name]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in values:
        if (name, key) in RENAMED:
            raise ConfigError(f"[{name}].{key}: no longer a key; use {RENAMED[(name, key)]}")
        if key not in fields:
            raise ConfigError(f"[{name}].{key}: unknown key; allowed keys: {', '.join(fields) or 'none'}")
    checked = {k: _check_value(name, fields[k], v) for k, v in values.items()}
    return cls(**checked)


def to_toml(cfg: Config) -> str:
    """The resolved configuration as TOML (every key, defaults included) for the run folder."""
    return tomli_w.dumps(cfg.as_dict())
