"""Analysis of a single-grain crushing run: the table of breaking forces and characteristic
stresses F / d^2, and its Weibull fit (pycrush.analysis.weibull) -> ``analysis.h5``.

Layout of analysis.h5 of such a run::

    /grains/<column>     one row per grain (results.h5:/grains: diameter, strength, force,
                         characteristic_stress, broken, ...), unit in each 'unit' attribute
    attrs of /           protocol = "single_grain"; weibull_modulus (+ _lo, _hi),
                         weibull_scale [Pa] (+ _lo, _hi) at weibull_d0 [m],
                         weibull_size_exponent (+ _lo, _hi), weibull_confidence, grains,
                         broken
"""
from __future__ import annotations

from pathlib import Path

import h5py

from ..io.atomic import atomic_path
from .weibull import weibull_fit


def analyze_grains(run_dir: Path, results: Path, d0: float) -> Path:
    """Build ``analysis.h5`` of a single-grain run; ``d0``: reference diameter of the fit [m]."""
    with h5py.File(results, "r") as h5:
        table = {k: h5["grains"][k][()] for k in h5["grains"]}
        units = {k: h5["grains"][k].attrs.get("unit", "") for k in h5["grains"]}
    broken = table["broken"] == 1
    fit = weibull_fit(table["characteristic_stress"][broken], table["diameter"][broken], d0=d0)
    out = run_dir / "analysis.h5"
    with atomic_path(out) as tmp:
        with h5py.File(tmp, "w") as h5:
            g = h5.create_group("grains")
            for k, v in table.items():
                g.create_dataset(k, data=v).attrs["unit"] = units[k]
            h5.attrs["protocol"] = "single_grain"
            h5.attrs["grains"], h5.attrs["broken"] = len(broken), int(broken.sum())
            for name, value, ci in (("modulus", fit.modulus, fit.modulus_ci),
                                    ("scale", fit.scale, fit.scale_ci),
                                    ("size_exponent", fit.size_exponent, fit.size_exponent_ci)):
                h5.attrs[f"weibull_{name}"] = value
                h5.attrs[f"weibull_{name}_lo"], h5.attrs[f"weibull_{name}_hi"] = ci
            h5.attrs["weibull_d0"], h5.attrs["weibull_confidence"] = fit.d0, fit.confidence
            h5.attrs["run_dir"] = str(run_dir)
    return out


def load_grains(path: Path) -> dict:
    with h5py.File(path, "r") as h5:
        return dict(grains={k: h5["grains"][k][()] for k in h5["grains"]}, attrs=dict(h5.attrs))
