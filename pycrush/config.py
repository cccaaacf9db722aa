"""Run configuration: TOML file -> validated, frozen dataclasses (SI inside).

Every key of every section is declared once in :mod:`pycrush.schema` with its type, unit and
allowed range; this module reads the file, applies presets, resolves paths, validates
``[protocol]`` against the protocol registry and checks keys against each other. A key that
is not SI says its unit in its name (``height_mm``, ``stress_kpa``); it is converted to SI
once, and the rest of the package only sees SI values through the section properties.

Errors are :class:`ConfigError` with a one-line message that names the key
(``[section].key``) and the allowed values; the CLI prints it and exits with code 2.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

# The schema (sections, Config, ConfigError, to_toml) is re-exported for callers; the
# package's modules that the protocols import use .schema, so no import circle remains.
from .schema import (SECTIONS, TABLES, BreakageSection, CompressionSection, Config,
                     ConfigError, ConsolidationSection, MaterialSection, NumericsSection,
                     ProtocolSection, RunSection, SpecimenSection, _spec, build_section, to_toml)
from .protocols import PROTOCOLS

__all__ = ["SECTIONS", "TABLES", "BreakageSection", "CompressionSection", "Config", "ConfigError",
           "ConsolidationSection", "MaterialSection", "NumericsSection", "PRESETS",
           "ProtocolSection", "RunSection", "SpecimenSection", "_spec", "apply_preset",
           "build_section", "config_from_dict", "load_config", "same_as_saved", "to_toml"]


def _protocol_section(values: dict[str, Any]) -> ProtocolSection:
    values = dict(values)
    name = values.pop("name", "oedometer")
    if name not in PROTOCOLS:
        raise ConfigError(f"[protocol].name = {name!r}: must be one of "
                          f"{', '.join(repr(n) for n in PROTOCOLS)}")
    params = build_section("protocol", values, {"protocol": PROTOCOLS[name].Parameters})
    return ProtocolSection(name=name, params=params)


def _check_consistency(cfg: Config) -> None:
    s = cfg.specimen
    if s.particle_diameter_min_mm > s.particle_diameter_max_mm:
        raise ConfigError(
            f"[specimen].particle_diameter_min_mm = {s.particle_diameter_min_mm:g}: must be <= "
            f"[specimen].particle_diameter_max_mm = {s.particle_diameter_max_mm:g}")
    if s.height_mm < 2.0 * s.particle_diameter_max_mm:
        raise ConfigError(f"[specimen].height_mm = {s.height_mm:g}: must be >= 2 x particle_diameter_max_mm "
                          f"= {2 * s.particle_diameter_max_mm:g} (a specimen at least two grains tall)")
    if s.cylinder_diameter_mm < 4.0 * s.particle_diameter_max_mm:
        raise ConfigError(f"[specimen].cylinder_diameter_mm = {s.cylinder_diameter_mm:g}: must be >= 4 x "
                          f"particle_diameter_max_mm = {4 * s.particle_diameter_max_mm:g}")
    # Random sequential placement jams near a solid fraction of 0.38; stay well below it.
    phi_start = s.growth_start_fraction ** 3 / (1.0 + s.void_ratio)
    if phi_start > 0.25:
        raise ConfigError(
            f"[specimen].growth_start_fraction = {s.growth_start_fraction:g}: with void_ratio "
            f"{s.void_ratio:g} the particles would start at solid fraction {phi_start:.2f}; must be <= "
            f"{(0.25 * (1 + s.void_ratio)) ** (1 / 3):.3f} so random placement can succeed")
    # (mass scaling goes at most to the smallest grain, d_s <= d_min: a scaled fragment then
    # responds like a grain of d_s at true density, so the inertial-number check below, at the
    # mean grain size, covers it too)
    c = cfg.compression
    # quasi-static loading: inertial number I = strain rate x d x sqrt(rho / p) at the
    # consolidation stress (the lowest stress of the loading) must stay below 1e-2
    from .mechanics import inertial_number
    d_mean = 0.5 * (s.d_min + s.d_max)
    # (with the scaled density: mass scaling slows the grains' response like a faster loading)
    rho = cfg.simulation_density
    i_num = inertial_number(2.0 * c.plate_speed / s.height, d_mean, rho, cfg.consolidation.stress)
    if cfg.protocol.name == "oedometer" and i_num > 1e-2:
        v_max = 1e-2 / (2.0 / s.height * d_mean * math.sqrt(rho / cfg.consolidation.stress))
        scaled = (f" with [numerics].density_scaling = {cfg.numerics.density_scaling:g}"
                  if cfg.numerics.density_scaling != 1.0 else "")
        raise ConfigError(f"[compression].plate_speed_m_s = {c.plate_speed_m_s:g}: inertial number "
                          f"{i_num:.2g} at the consolidation stress is above 1e-2 (not quasi-static)"
                          f"{scaled}; must be <= {v_max:.3g} m/s for this specimen")
    if c.displacement_mm >= 0.9 * s.height_mm:
        raise ConfigError(f"[compression].displacement_mm = {c.displacement_mm:g}: must be < 0.9 x "
                          f"[specimen].height_mm = {0.9 * s.height_mm:g}")
    if c.snapshot_interval_mm > c.displacement_mm:
        raise ConfigError(f"[compression].snapshot_interval_mm = {c.snapshot_interval_mm:g}: must be <= "
                          f"displacement_mm = {c.displacement_mm:g}")
    if c.checkpoint_interval_mm >= c.snapshot_interval_mm:
        raise ConfigError(f"[compression].checkpoint_interval_mm = {c.checkpoint_interval_mm:g}: must "
                          f"be 0 (checkpoints at snapshots only) or < snapshot_interval_mm = "
                          f"{c.snapshot_interval_mm:g} (a checkpoint is written at every snapshot)")
    b = cfg.breakage
    if b.hold_timestep_factor > 1.0 and not (b.hold_mass_scaling and b.hold_stable_omega_dt > 0.0):
        raise ConfigError(f"[breakage].hold_timestep_factor = {b.hold_timestep_factor:g}: above 1 it "
                          f"needs hold_mass_scaling = true and hold_stable_omega_dt > 0 (they keep "
                          f"the particles stable at the longer step); must be <= 1 here")


# Above this time-step safety factor the Rayleigh step stops being accurate at MPa stresses
# (benchmarks/speed_vs_error.py: 0.35 matched the faithful 0.2 before breakage, 0.5 did not).
SAFETY_ACCURATE = 0.35

# Presets: values that replace defaults (never keys the user set). "fast" is the measured
# recommendation of benchmarks/speed_vs_error.py (docs/speed-and-accuracy.md, docs/speed-vs-error-table.md): change it only
# together with a new measurement.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "": {},
    # 9.5x fewer steps (safety 0.2 -> 0.5: x2.5; masses x14.4: x3.8) with the ramp kept at the
    # faithful ramp's strain (4000 / 9.5 = 420 steps, then 3.2e-3 s x 420 / 4000 in time units:
    # the same simulated time per step count the measurement used), the faster law. Measured on
    # the small sample (10 seeds against 9, docs/speed-and-accuracy.md): 10.5x faster, alpha
    # and the number of events within 1 %, B_r +7 % (+-3 %), the early curve softer.
    # It was measured with the concurrent expansion and keeps it (13x cheaper than the held one).
    "fast": {
        "numerics": {"contact_law": "hertz/history", "timestep_safety": 0.5,
                     "density_scaling": 14.4},
        "breakage": {"ramp_duration_s": 3.2e-3 * 420 / 4000, "expansion": "concurrent"},
    },
}


def apply_preset(data: dict[str, Any]) -> tuple[dict[str, Any], tuple[str, ...]]:
    """The nested dict with the preset's values filled in under the user's own keys, and a
    note for every preset value that a key of the file overrides."""
    run = data.get("run", {})
    name = run.get("preset", "") if isinstance(run, dict) else ""
    if name not in PRESETS:
        build_section("run", {"preset": name})   # raises the one-line error
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    notes = []
    for section, values in PRESETS[name].items():
        mine = out.get(section, {})
        notes += [f"preset {name!r}: [{section}].{k} = {mine[k]!r} from the file overrides the "
                  f"preset's {v!r}" for k, v in values.items() if k in mine and mine[k] != v]
        out[section] = {**values, **mine}
    return out, tuple(notes)


# keys that name a file or folder: relative to the configuration file, as a user who keeps
# a pattern next to the TOML file expects (not to wherever pycrush was started)
PATH_KEYS = (("run", "templates"), ("breakage", "pattern_file"))


def _resolve_paths(data: dict[str, Any], base: Path | None) -> dict[str, Any]:
    if base is None:
        return data
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for section, key in PATH_KEYS:
        value = out.get(section, {}).get(key)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            out[section][key] = str((base / value).resolve())
    return out


def config_from_dict(data: dict[str, Any], source: str = "") -> Config:
    """Validate a nested dict (as parsed from TOML) into a :class:`Config`."""
    for name, values in data.items():
        if name not in TABLES:
            raise ConfigError(f"[{name}]: unknown section; allowed sections: {', '.join(TABLES)}")
        if not isinstance(values, dict):
            raise ConfigError(f"[{name}]: must be a table of keys, got {values!r}")
    data, notes = apply_preset(data)
    data = _resolve_paths(data, Path(source).parent if source else None)
    sections = {name: build_section(name, data.get(name, {})) for name in SECTIONS}
    sections["protocol"] = _protocol_section(data.get("protocol", {}))
    if sections["numerics"].timestep_safety > SAFETY_ACCURATE:
        notes += (f"[numerics].timestep_safety = {sections['numerics'].timestep_safety:g} is above "
                  f"{SAFETY_ACCURATE:g}: stable, but on the small sample 0.5 gave a 20-40 % softer "
                  f"response at MPa stresses before any grain broke (docs/speed-and-accuracy.md)",)
    given = data.get("breakage", {})
    if given and "enabled" not in given and not sections["breakage"].enabled:
        # a study turns breakage on by itself: a study file copied into a single run would
        # otherwise silently stop crushing
        notes += (f"[breakage] sets {', '.join(sorted(given))} but not enabled = true: no particle "
                  f"will break in this run (add [breakage] enabled = true to crush)",)
    cfg = Config(**sections, source=str(source), notes=notes)
    _check_consistency(cfg)
    return cfg


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML run configuration."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read configuration ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    if "specimen" not in data:
        # every key has a default, so an empty file would silently run the paper's 845-grain
        # specimen for minutes: a configuration must at least say which specimen it means
        found = ", ".join(f"[{k}]" for k in data) or "nothing"
        raise ConfigError(f"{path}: no [specimen] table (found {found}); a run configuration "
                          f"states its specimen, e.g. copy inputs/small.toml")
    return config_from_dict(data, source=str(path))


def same_as_saved(path: str | Path, cfg: Config) -> bool:
    """``cfg`` is the configuration saved in ``path`` (a run folder's config.toml), read by
    this pycrush: a key added to pycrush since the run started takes its default on both
    sides, so a run of many hours (resumed across sessions or SLURM jobs) stays resumable
    after an upgrade that adds keys, while any value that differs still counts. A saved file
    that this pycrush cannot read (a key it no longer knows) is not the same."""
    path = Path(path)
    if not path.is_file():
        return False
    try:
        return to_toml(load_config(path)) == to_toml(cfg)
    except ConfigError:
        return False
