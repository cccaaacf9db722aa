"""What a study runs: a product of variations over configuration keys, times breakage seeds.

The study file is a run configuration plus a ``[study]`` table::

    [study]
    vary = { "breakage.configuration" = [4, 9, 21, 45], "breakage.strength_mpa" = [2000, 3000] }
    seeds = 3                 # breakage seeds 1..3 for every variant (default 1)
    specimen = "shared"       # "shared": one specimen for every seed; "per_seed": seed N also
                              # prepares its own specimen with [run].seed = N
    configurations = [4, 9]   # shorthand for vary = { "breakage.configuration" = [4, 9] }

Every run is checked before anything runs: an unknown key or a bad value is refused in one
line naming ``[study].vary."section.key"``. Runs that share what preparation and
consolidation depend on share one specimen (prepared once).
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import re
import tomllib
from pathlib import Path
from typing import Any

from ..config import SECTIONS, Config, ConfigError, config_from_dict, to_toml

STUDY_KEYS = ("vary", "seeds", "specimen", "configurations")
SPECIMEN_MODES = ("shared", "per_seed")
# what a prepared, consolidated specimen depends on (compression and breakage do not)
SPECIMEN_SECTIONS = ("specimen", "material", "consolidation", "numerics")


@dataclasses.dataclass
class RunPlan:
    variant: str                 # e.g. "configuration-4_strength_mpa-2000"
    values: dict[str, Any]       # {"breakage.configuration": 4, ...}
    seed: int
    cfg: Config
    specimen: str                # name of the specimen folder it compresses

    @property
    def name(self) -> str:
        return f"{self.variant}/seed-{self.seed}"


@dataclasses.dataclass
class StudyPlan:
    cfg: Config                  # the study file's configuration (without [study])
    keys: list[str]
    runs: list[RunPlan]
    specimens: dict[str, Config]
    seeds: int
    specimen_mode: str

    @property
    def variants(self) -> list[str]:
        return list(dict.fromkeys(r.variant for r in self.runs))


def _label(value: Any) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]", "-", str(value))


def variant_name(values: dict[str, Any]) -> str:
    return "_".join(f"{k.split('.')[-1]}-{_label(v)}" for k, v in values.items()) or "default"


def _set(data: dict, dotted: str, value: Any) -> dict:
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    section, key = dotted.split(".", 1)
    out.setdefault(section, {})[key] = value
    return out


def _specimen_key(cfg: Config) -> str:
    """A name for everything preparation and consolidation depend on."""
    parts = {s: dataclasses.asdict(getattr(cfg, s)) for s in SPECIMEN_SECTIONS}
    parts["seed"] = cfg.run.seed
    parts["templates"] = cfg.run.templates
    return hashlib.sha1(repr(sorted(parts.items())).encode()).hexdigest()[:8]


def load_study(path: str | Path) -> StudyPlan:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read study file ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    study = data.pop("study", None)
    data.pop("cluster", None)
    if not isinstance(study, dict):
        raise ConfigError(f"{path}: a study file needs a [study] table (vary = {{...}}, seeds = N)")
    for key in study:
        if key not in STUDY_KEYS:
            raise ConfigError(f"[study].{key}: unknown key; allowed keys: {', '.join(STUDY_KEYS)}")
    vary = study.get("vary", {})
    if not isinstance(vary, dict):
        raise ConfigError(f"[study].vary = {vary!r}: must be a table of \"section.key\" = [values]")
    vary = dict(vary)
    if "configurations" in study:
        confs = study["configurations"]
        if not isinstance(confs, list) or not confs or len(set(map(str, confs))) != len(confs):
            raise ConfigError(f"[study].configurations = {confs!r}: must be a list of distinct values "
                              f"from 4, 9, 21, 45")
        vary = {"breakage.configuration": confs, **vary}
    for key, values in vary.items():
        section, _, name = key.partition(".")
        if section not in SECTIONS or name not in SECTIONS[section].__dataclass_fields__:
            raise ConfigError(f"[study].vary.\"{key}\": not a configuration key (write "
                              f"\"section.key\", e.g. \"breakage.configuration\")")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"[study].vary.\"{key}\" = {values!r}: must be a non-empty list of values")
    seeds = study.get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= 10000:
        raise ConfigError(f"[study].seeds = {seeds!r}: must be an int in [1, 10000]")
    mode = study.get("specimen", "shared")
    if mode not in SPECIMEN_MODES:
        raise ConfigError(f"[study].specimen = {mode!r}: must be one of "
                          f"{', '.join(repr(m) for m in SPECIMEN_MODES)}")
    data.setdefault("breakage", {}).setdefault("enabled", True)
    cfg = config_from_dict(data, source=str(path))
    base = tomllib.loads(to_toml(cfg))          # resolved: relative paths already absolute
    runs, specimens = [], {}
    keys = list(vary)
    for combo in itertools.product(*vary.values()) if keys else [()]:
        values = dict(zip(keys, combo))
        variant = variant_name(values)
        for seed in range(1, seeds + 1):
            d = base
            for k, v in values.items():
                d = _set(d, k, v)
            d = _set(d, "breakage.seed", seed)
            if mode == "per_seed":
                d = _set(d, "run.seed", seed)
            d = _set(d, "run.name", f"{variant}_seed-{seed}")
            try:
                run_cfg = config_from_dict(d)
            except ConfigError as exc:
                where = ", ".join(f"\"{k}\" = {v!r}" for k, v in values.items())
                raise ConfigError(f"[study].vary ({where}): {exc}") from None
            spec = f"specimen-{_specimen_key(run_cfg)}"
            specimens.setdefault(spec, dataclasses.replace(
                run_cfg, run=dataclasses.replace(run_cfg.run, name=spec)))
            runs.append(RunPlan(variant, values, seed, run_cfg, spec))
    return StudyPlan(cfg, keys, runs, specimens, seeds, mode)
