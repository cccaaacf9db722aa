"""Loading mass scaling on LAMMPS, in a hard case: the hexagonal-layer scene of
test_static_solve_run at timestep_safety 0.45 (2.25x the default step) with every fragment
below the smallest grain scaled to its step (mass_scaling_fraction = 1).

Mass scaling sets a fragment's inertia from its size; its Hertz contacts stiffen with the
load, so at this step the scaled fragments were driven past velocity Verlet's stability limit:
the contact forces oscillated and the scene broke 147 times (2026-12-17), against 42 at the
default step without mass scaling. With the loading masses following the contacts'
stiffness ([numerics].loading_stable_omega_dt = 1.4, as the holds' masses do) it broke 42
times.
The margin asserted (within 30 % of the default-step run) is far from both."""
import dataclasses

from pycrush.io.store import read_table
from scenes import HEX_R, hex_config, hex_layer, placed_driver


def _events(tmp_path, name, **numerics):
    cfg = hex_config(expansion="static_solve", hold_ramp_steps=2000, hold_max_steps=50_000)
    cfg = dataclasses.replace(cfg, numerics=dataclasses.replace(cfg.numerics, **numerics))
    out = tmp_path / name
    placed_driver(cfg, out, *hex_layer(HEX_R), engine="lammps").run()
    checks = read_table(out / "results.h5", "checks")
    return len(read_table(out / "results.h5", "events")["step"]), checks


def test_mass_scaled_loading_at_twice_the_step_breaks_as_the_default_does(tmp_path):
    reference, _ = _events(tmp_path, "default")
    scaled, checks = _events(tmp_path, "scaled", timestep_safety=0.45, mass_scaling_fraction=1.0)
    assert reference >= 20
    assert checks["loading_stiffened"].sum() > 0
    assert abs(scaled - reference) <= 0.3 * reference, (scaled, reference)
