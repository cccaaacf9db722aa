"""Analyse a run folder into ``analysis.h5`` (rebuilt from the files alone, atomically).

Layout of analysis.h5 (SI units; every dataset has a 'unit' attribute):

    /snapshots/NNNN/particles/{id, diameter, diameter_current, mass, generation, parent,
                               position, velocity}   (diameter: of the mass, see mass_diameter)
    /snapshots/NNNN/contacts/{id1, id2, normal_force, normal, point, branch}   (id2 < 0: wall;
                     branch = contact point - centre of id1)
    attrs of /snapshots/NNNN: the snapshot's row of results.h5:/compression
    /snapshots/NNNN/{force_pdf_x, force_pdf, coordination, coordination_pdf,
                     rose_theta, rose_share, rose_mean_force}
    /series/<column>          one value per snapshot (stress, e, alpha, B_r, p, fabric ...)
    /gradation/{sizes, number_exceeding, fraction_finer}   (snapshots x sizes)
    /generations/{generation, number, number_percent, mass_percent}   final snapshot
    /events_per_generation/{generation, events}
    /record/{strain, void_ratio, stress_vertical, snapshot}   the dense compression record's
                     e-log sigma curve (when the run has one; snapshot -1 between snapshots)
    attrs of /: p_y [Pa] (the one the report uses: the bilinear fit to the record where there
                is one, else to the snapshots; p_y_source says which), p_y_bilinear and
                p_y_max_curvature (snapshots), *_record (the dense record), d_min_initial,
                d_max_initial, events_total,
                alpha_fit (which fit /series/alpha is; /series/alpha_<fit> holds every fit)

Re-running is idempotent: nothing is read from a previous analysis.h5.
"""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..io.atomic import atomic_path
from ..io.contacts import read_contacts
from ..io.dumps import read_atom_dump
from ..io.store import read_table
from ..progress import Progress
from .breakage_index import breakage_potential, mean_generation, relative_breakage, size_reduction
from .compression import yield_stress
from .distributions import coordination_numbers, coordination_pdf, force_pdf, rose
from .fabric import fabric_of
from .fractal import FITS, fractal_dimension
from .generations import event_table, generation_table
from .gradation import fraction_finer, number_exceeding, size_grid
from .particle_stress import mean_particle_stress

UNITS = {"id": "", "diameter": "m (of the mass: growing fragments at their final size)",
         "diameter_current": "m (twice the current radius)", "mass": "kg", "generation": "", "parent": "",
         "position": "m", "velocity": "m/s", "id1": "", "id2": "", "normal_force": "N",
         "normal": "", "point": "m", "branch": "m", "force_pdf_x": "f_n/<f_n>", "force_pdf": "",
         "coordination": "", "coordination_pdf": "", "rose_theta": "rad", "rose_share": "",
         "rose_mean_force": "N", "sizes": "m", "number_exceeding": "", "fraction_finer": "",
         "stress_vertical": "Pa", "void_ratio": "", "displacement": "m", "strain": "",
         "alpha": "", "alpha_r2": "", "alpha_log10_k": "log10 of k in N = k d^-alpha, d in m",
         "alpha_d_lo": "m", "alpha_d_hi": "m", "alpha_points": "", "breakage_potential": "", "relative_breakage": "",
         "p_mean": "Pa", "p_volume_weighted": "Pa", "fabric_1": "", "fabric_2": "",
         "fabric_3": "", "fabric_deviator": "", "coordination_mean": "", "particles": "",
         "coordination_mode": "", "contacts": "(particle-particle)", "normal_force_mean": "N",
         "generation_max": "", "alpha_crushable_r2": "",
         "rattler_share": "(particles without a particle contact)",
         "coordination_mode_crushable": "(particles at or above the comminution limit; -1: none)",
         "generation_mean": "(mass-weighted: the breakages the specimen's mass went through)",
         "size_reduction": "decades of d per breakage (B_t / generation_mean)",
         "number": "", "number_percent": "%", "mass_percent": "%", "events": ""}


class AnalysisError(ValueError):
    pass


def snapshot_files(run_dir: Path) -> list[tuple[Path, Path]]:
    snap = run_dir / "snapshots"
    atoms = sorted(snap.glob("atoms.*.lammpstrj"))
    pairs = []
    for a in atoms:
        index = a.name.split(".")[1]
        c = snap / f"contacts.{index}.txt"
        if c.is_file():
            pairs.append((a, c))
    return pairs


def _run_settings(run_dir: Path) -> dict:
    """What the analysis needs of the run's config.toml (read as plain TOML with the defaults
    of pycrush.config, so that folders written by older versions stay readable)."""
    import tomllib

    from ..schema import (BreakageSection, ConsolidationSection, MaterialSection, NumericsSection,
                          SpecimenSection)
    try:
        data = tomllib.loads((run_dir / "config.toml").read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise AnalysisError(f"{run_dir}: no readable config.toml ({exc})") from None
    get = lambda section, key, default: data.get(section, {}).get(key, default)  # noqa: E731
    density = get("material", "density_kg_m3", MaterialSection.density_kg_m3) * \
        get("numerics", "density_scaling", NumericsSection.density_scaling)
    return dict(density=float(density),
                consolidation_stress=1e3 * get("consolidation", "stress_kpa", ConsolidationSection.stress_kpa),
                tolerance=get("consolidation", "tolerance", ConsolidationSection.tolerance),
                # the comminution limit [m]: smaller particles never break (breakage/hook.py)
                d_limit=get("breakage", "comminution_limit", BreakageSection.comminution_limit) * 1e-3 *
                get("specimen", "particle_diameter_min_mm", SpecimenSection.particle_diameter_min_mm))


def mass_diameter(mass, density: float) -> np.ndarray:
    """Diameter of a sphere of ``mass`` at ``density`` [m]: (6 m / (pi rho))^(1/3). A growing
    fragment already carries its final mass, so this - not twice its current radius - is the
    size the gradation, B_r and alpha use, as the void ratio uses the mass."""
    return (6.0 * np.asarray(mass, float) / (np.pi * density)) ** (1.0 / 3.0)


SERIES = ("alpha", "alpha_r2", "alpha_log10_k", "alpha_d_lo", "alpha_d_hi", "alpha_points",
          "breakage_potential", "p_mean", "p_volume_weighted", "fabric_1", "fabric_2", "fabric_3",
          "fabric_deviator", "coordination_mean", "coordination_mode", "contacts",
          "normal_force_mean", "generation_max", "particles", *(f"alpha_{f}" for f in FITS),
          "alpha_crushable_r2", "rattler_share", "coordination_mode_crushable", "generation_mean")


def analyze_run(run_dir: str | Path, progress: bool = True, alpha_fit: str = "paper") -> Path:
    """Build ``run_dir/analysis.h5`` from the run's files; returns its path. ``alpha_fit``:
    which points the fractal dimension is fitted to (pycrush.analysis.fractal.FITS).

    Steps: the run folder is checked (:func:`_open_run`), every snapshot analysed
    (:func:`_analyse_snapshot`), the whole-run tables made (:func:`_run_tables`), and all of
    it written at once (:func:`_write_analysis`)."""
    run_dir = Path(run_dir)
    results = run_dir / "results.h5"
    opened = _open_run(run_dir, results)
    if isinstance(opened, Path):                  # a single-grain run: its own analysis
        return opened
    comp, files, events = opened
    run_cfg = _run_settings(run_dir)
    density = run_cfg["density"]
    prog = Progress("analyze", progress)
    snaps, series = [], {k: [] for k in SERIES}
    d0 = mass_diameter(read_atom_dump(files[0][0]).physical_mass, density)
    d_min0, d_max0 = float(d0.min()), float(d0.max())
    for k, (atoms_path, contacts_path) in enumerate(files):
        snaps.append(_analyse_snapshot(read_atom_dump(atoms_path), read_contacts(contacts_path),
                                       density, d_min0, alpha_fit, series, run_cfg["d_limit"]))
        prog.update((k + 1) / len(files), snapshot=f"{k + 1}/{len(files)}")
    series, tables = _run_tables(snaps, series, comp, events, run_cfg, d_max0)
    record, py_record = _record_curve(results, run_cfg)
    # the yield stress the report uses: the bilinear fit to the dense record where the run
    # has one (on the small study specimen its seed-to-seed scatter was 2-3x below that of
    # the 11 snapshot points), else to the snapshots
    use_record = np.isfinite(py_record["bilinear"])
    out = run_dir / "analysis.h5"
    _write_analysis(out, snaps, comp, series, tables, dict(
        p_y=py_record["bilinear"] if use_record else tables["p_y"]["bilinear"],
        p_y_source="record" if use_record else "snapshots",
        p_y_bilinear_record=py_record["bilinear"], p_y_max_curvature_record=py_record["max_curvature"],
        p_y_bilinear=tables["p_y"]["bilinear"], p_y_max_curvature=tables["p_y"]["max_curvature"],
        d_min_initial=d_min0, d_max_initial=d_max0, events_total=tables["events"]["total"],
        # the vertical stress at the first breakage (the onset of crushing) [Pa]
        onset_stress=(float(np.min(events["stress_vertical"]))
                      if events is not None and len(events["stress_vertical"]) else np.nan),
        alpha_fit=alpha_fit, run_dir=str(run_dir)), record)
    prog.done(f"{len(snaps)} snapshots -> {out}")
    return out


RECORD_CURVE = ("strain", "void_ratio", "stress_vertical", "snapshot")


def _record_curve(results: Path, run_cfg: dict) -> tuple[dict, dict]:
    """The dense compression record's e-log sigma curve (results.h5:/record; empty without
    one) and p_y from its loading rows (nan without one)."""
    with h5py.File(results, "r") as h5:
        if "record" not in h5:
            return {}, dict(bilinear=np.nan, max_curvature=np.nan)
    rec = read_table(results, "record")
    loading = rec["stress_vertical"] > (1 + run_cfg["tolerance"]) * run_cfg["consolidation_stress"]
    return ({k: rec[k] for k in RECORD_CURVE if k in rec},
            {m: yield_stress(rec["stress_vertical"][loading], rec["void_ratio"][loading], m)
             for m in ("bilinear", "max_curvature")})


def _open_run(run_dir: Path, results: Path):
    """(compression table, snapshot files, events or None) of an oedometer run; the path of
    its analysis for a single-grain run; a one-line AnalysisError for anything else."""
    if not results.is_file():
        raise AnalysisError(f"{run_dir}: no results.h5 - not a pycrush run folder")
    with h5py.File(results, "r") as h5:
        protocol = str(h5["run"].attrs.get("protocol", "oedometer")) if "run" in h5 else "oedometer"
        grains = "grains" in h5
        has_rows = "compression" in h5 and "index" in h5["compression"]
        stages = list(h5["stages"].keys()) if "stages" in h5 else []
        events = {k: h5["events"][k][()] for k in h5["events"]} if "events" in h5 else None
    if protocol == "single_grain":
        if not grains:
            raise AnalysisError(f"{run_dir}: a single-grain run with no grain crushed yet")
        from ..config import load_config
        from .grains import analyze_grains
        return analyze_grains(run_dir, results,
                              load_config(run_dir / "config.toml").breakage.reference_diameter)
    # in the order they ran (HDF5 lists groups alphabetically)
    order = ("prepare", "consolidate", "compress")
    stages.sort(key=lambda s: order.index(s) if s in order else len(order))
    if not has_rows:
        done = ", ".join(stages) if stages else "no stage"
        raise AnalysisError(f"{run_dir}: nothing to analyse - the run holds {done} and no "
                            f"compression snapshot (stopped before compression, or failed; "
                            f"see its log.lammps and summary.json)")
    files = snapshot_files(run_dir)
    if not files:
        raise AnalysisError(f"{run_dir}: no snapshots to analyse")
    return read_table(results, "compression"), files, events


def _analyse_snapshot(p, c, density: float, d_min0: float, alpha_fit: str, series: dict,
                      d_limit: float | None = None) -> dict:
    """One snapshot: its row of every series (appended to ``series``) and its per-particle,
    per-contact and distribution arrays (returned). ``d_limit``: the comminution limit [m]."""
    d = mass_diameter(p.physical_mass, density)
    fits = {f: fractal_dimension(d, f, d_initial_min=d_min0, d_limit=d_limit) for f in FITS}
    for f, other in fits.items():
        series[f"alpha_{f}"].append(other.alpha)
    series["alpha_crushable_r2"].append(fits["crushable"].r2)
    fit = fits[alpha_fit]
    stress = mean_particle_stress(p, c)
    fab = fabric_of(c)
    z = coordination_numbers(p.id, c)
    fx, fpdf, _ = force_pdf(c.normal_force[c.id2 >= 0]) if np.any(c.id2 >= 0) else (np.zeros(0), np.zeros(0), None)
    zx, zpdf = coordination_pdf(z)
    th, share, mf = rose(c)
    series["alpha"].append(fit.alpha)
    series["alpha_r2"].append(fit.r2)
    series["alpha_log10_k"].append(fit.log10_k)
    series["alpha_d_lo"].append(fit.d_lo)
    series["alpha_d_hi"].append(fit.d_hi)
    series["alpha_points"].append(fit.points)
    series["breakage_potential"].append(breakage_potential(d, p.physical_mass))
    series["p_mean"].append(stress["mean"])
    series["p_volume_weighted"].append(stress["volume_weighted"])
    for i in range(3):
        series[f"fabric_{i + 1}"].append(fab["principal"][i])
    series["fabric_deviator"].append(fab["deviator"])
    series["coordination_mean"].append(float(z.mean()))
    series["coordination_mode"].append(int(np.argmax(zpdf)) if len(zpdf) else 0)
    # rattlers (no particle contact) and the most frequent Z of the particles that can still
    # break: below the comminution limit pieces sit in the pores, half of them without contact
    series["rattler_share"].append(float(np.mean(z == 0)) if len(z) else np.nan)
    crushable = z[d >= d_limit] if d_limit is not None else z
    series["coordination_mode_crushable"].append(int(np.argmax(np.bincount(crushable)))
                                                 if len(crushable) else -1)
    pair = c.id2 >= 0
    series["contacts"].append(int(pair.sum()))
    series["normal_force_mean"].append(float(c.normal_force[pair].mean()) if pair.any() else np.nan)
    series["generation_max"].append(int(p.generation.max()) if len(p) else 0)
    series["generation_mean"].append(mean_generation(p.generation, p.physical_mass) if len(p) else 0.0)
    series["particles"].append(len(p))
    return dict(
        particles=dict(id=p.id, diameter=d, diameter_current=2 * p.radius, mass=p.physical_mass,
                       generation=p.generation, parent=p.parent, position=p.position,
                       velocity=p.velocity),
        contacts=dict(id1=c.id1, id2=c.id2, normal_force=c.normal_force, normal=c.normal,
                      point=c.point, branch=c.point - p.position[np.searchsorted(p.id, c.id1)]),
        extra=dict(force_pdf_x=fx, force_pdf=fpdf, coordination=zx, coordination_pdf=zpdf,
                   rose_theta=th, rose_share=share, rose_mean_force=mf))


def _run_tables(snaps, series, comp, events, run_cfg, d_max0):
    """The series as arrays (with B_r and the global rows), and the whole-run tables:
    gradations, generations, events per generation, p_y."""
    n = len(snaps)
    bp = np.array(series["breakage_potential"])
    series = {k: np.array(v) for k, v in series.items()}
    series["relative_breakage"] = np.array([relative_breakage(bp[0], b) for b in bp])
    # B_r = G <Delta> / B_p0: how often the mass broke against how much a breakage took off
    series["size_reduction"] = np.array([size_reduction(bp[0], b, g)
                                         for b, g in zip(bp, series["generation_mean"])])
    for key in ("stress_vertical", "void_ratio", "displacement", "strain"):
        series[key] = np.asarray(comp[key][:n])
    d_smallest = min(float(np.min(s["particles"]["diameter"])) for s in snaps)
    sizes = size_grid(0.9 * d_smallest, 1.1 * d_max0)
    last = snaps[-1]["particles"]
    # the start of loading (the consolidation point) is not part of the compression line
    loading = series["stress_vertical"] > (1 + run_cfg["tolerance"]) * run_cfg["consolidation_stress"]
    return series, dict(
        sizes=sizes,
        number_exceeding=np.array([number_exceeding(s["particles"]["diameter"], sizes) for s in snaps]),
        fraction_finer=np.array([fraction_finer(s["particles"]["diameter"], s["particles"]["mass"], sizes)
                                 for s in snaps]),
        generations=generation_table(last["generation"], last["mass"]),
        events=event_table(events["generation"] if events is not None else []),
        p_y={m: yield_stress(series["stress_vertical"][loading], series["void_ratio"][loading], m)
             for m in ("bilinear", "max_curvature")})


def _write_analysis(out: Path, snaps, comp, series, tables, attrs, record) -> None:
    with atomic_path(out) as tmp:
        with h5py.File(tmp, "w") as h5:
            def put(group, name, values):
                ds = group.create_dataset(name, data=np.asarray(values))
                ds.attrs["unit"] = UNITS.get(name, "")
            for k, s in enumerate(snaps):
                g = h5.create_group(f"snapshots/{k:04d}")
                for sub in ("particles", "contacts"):
                    gs = g.create_group(sub)
                    for name, v in s[sub].items():
                        put(gs, name, v)
                for name, v in s["extra"].items():
                    put(g, name, v)
                for key, values in comp.items():       # the global row of the snapshot
                    g.attrs[key] = float(values[k])
            gs = h5.create_group("series")
            for name, v in series.items():
                put(gs, name, v)
            gg = h5.create_group("gradation")
            for name in ("sizes", "number_exceeding", "fraction_finer"):
                put(gg, name, tables[name])
            gt = h5.create_group("generations")
            for name, v in tables["generations"].items():
                put(gt, name, v)
            ge = h5.create_group("events_per_generation")
            put(ge, "generation", tables["events"]["generation"])
            put(ge, "events", tables["events"]["events"])
            if record:
                gr = h5.create_group("record")
                for name, v in record.items():
                    put(gr, name, v)
            for key, value in attrs.items():
                h5.attrs[key] = value


def load_analysis(path: str | Path) -> dict:
    """The series, gradation, tables and final-snapshot distributions of an analysis.h5
    (of a single-grain run: its grain table and Weibull fit, with ``protocol`` set)."""
    path = Path(path)
    if path.is_dir():
        path = path / "analysis.h5"
    with h5py.File(path, "r") as h5:
        protocol = h5.attrs.get("protocol", "oedometer")
    if protocol == "single_grain":
        from .grains import load_grains
        return dict(load_grains(path), protocol="single_grain")
    with h5py.File(path, "r") as h5:
        out = {g: {k: h5[g][k][()] for k in h5[g]} for g in
               ("series", "gradation", "generations", "events_per_generation", "record") if g in h5}
        out.setdefault("record", {})
        out["attrs"] = dict(h5.attrs)
        out["protocol"] = "oedometer"
        keys = sorted(h5["snapshots"].keys())
        out["snapshots"] = [{k: h5["snapshots"][s][k][()] for k in h5["snapshots"][s]
                             if isinstance(h5["snapshots"][s][k], h5py.Dataset)} for s in keys]
    return out
