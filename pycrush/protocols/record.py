"""The dense compression record: the oedometer's global state at a fine displacement step.

A snapshot (dump, contacts, checkpoint) every snapshot_interval_mm gives 11 points per run:
too few for a yield stress whose bilinear fit scattered by up to 40 % between seeds, and an
e-log sigma curve of dots. The record costs no dump: every ``[compression].record_interval_mm``
of plate displacement (the driver ends a chunk there) and at every snapshot it keeps a
row of the walls' state: displacement, strain, height, the plate and side stresses, the void
ratio (the solid volume is the physical mass over the density: mass is conserved), the
particle and event counts. ``results.h5:/record``.
"""
from __future__ import annotations

import numpy as np

from ..run.hooks import Hook, StageContext
from ..mechanics import void_ratio

RECORD_UNITS = {"step": "", "time": "s", "displacement": "m", "strain": "", "height": "m",
                "stress_top": "Pa", "stress_bottom": "Pa", "stress_vertical": "Pa",
                "stress_side": "Pa", "void_ratio": "", "particles": "", "events": "",
                "snapshot": "index of the snapshot this row was taken at, -1 between snapshots"}


class CompressionRecord(Hook):
    name = "record"
    units = RECORD_UNITS

    def __init__(self, protocol):
        self.protocol = protocol
        self.interval = 1e-3 * protocol.cfg.compression.record_interval_mm
        self.rows: list[dict] = []
        self.next = 0.0

    def begin(self, ctx: StageContext) -> None:
        self.rows, self.next = [], 0.0

    def _row(self, ctx: StageContext, snapshot: int) -> dict:
        p, c = self.protocol, ctx.container
        st = c.stresses()
        d = p.displacement()
        solid = p.mass_initial / p.cfg.simulation_density
        return dict(step=ctx.step, time=ctx.time, displacement=d,
                    strain=d / (p.z_top0 - p.z_bottom0), height=c.height,
                    stress_top=st["top"], stress_bottom=st["bottom"],
                    stress_vertical=st["vertical"], stress_side=st["side"],
                    void_ratio=void_ratio(c.volume, solid), particles=ctx.engine.natoms,
                    events=ctx.counters["events"], snapshot=snapshot)

    def steps_wanted(self, ctx: StageContext) -> int:
        """Steps until the plates reach the next row's displacement (the driver ends a chunk
        there; with breakage the checks come more often anyway)."""
        rate = 2.0 * self.protocol.cfg.compression.plate_speed
        left = self.next - self.protocol.displacement()
        return max(1, int(np.ceil(left / (rate * ctx.dt) - 1e-9)))

    def after_chunk(self, ctx: StageContext, steps: int) -> None:
        d = self.protocol.displacement()
        if d >= self.next:
            self.rows.append(self._row(ctx, -1))
            self.next = (np.floor(d / self.interval) + 1) * self.interval

    def at_snapshot(self, ctx: StageContext, snap) -> None:
        self.rows.append(self._row(ctx, snap.index))
        self.next = max(self.next, (np.floor(self.protocol.displacement() / self.interval) + 1)
                        * self.interval)

    def get_state(self) -> dict:
        return dict(rows=self.rows, next=self.next)

    def set_state(self, state: dict) -> None:
        self.rows, self.next = [dict(r) for r in state["rows"]], state["next"]

    def tables(self) -> dict:
        if not self.rows:
            return {}
        return {"record": {k: np.array([r[k] for r in self.rows]) for k in RECORD_UNITS}}
