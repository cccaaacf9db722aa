"""Why the compression curve of a run is serrated after yield: the plate stress change over
each interval of the dense compression record against the breakage events in it.

    .venv/bin/python benchmarks/curve_serration.py RUN_DIR... [--from-strain S] [--doc NAME [--note TEXT]]

For every run folder (a `pycrush run` or a study's runs/<variant>/seed-<N>): the intervals
of its record from the one with the run's first breakage event on (or those ending above
strain ``--from-strain``), how many of them the stress fell in, how many of those had no breakage event,
the correlation of events per interval with the relative stress change, the size of the
falls, and per class of events in an interval (0, 1-4, 5-9, 10-19, 20 and more) the mean
change and the share of falls (pycrush.analysis.compression.stress_change_by_events). Reads
results.h5 only; nothing is run. With ``--doc NAME`` the table goes to docs/<NAME>.md with the
date; docs/method.md ("The compression curve after yield") explains it.
"""
from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from pycrush.analysis.compression import EVENT_BINS, stress_change_by_events  # noqa: E402
from pycrush.results import open_results  # noqa: E402


def _class_name(c: dict) -> str:
    if c["events_hi"] is None:
        return f">= {c['events_lo']}"
    return str(c["events_lo"]) if c["events_hi"] == c["events_lo"] else \
        f"{c['events_lo']}-{c['events_hi']}"


def _first_breakage_strain(rec) -> float:
    """The strain of the record point before the first event: intervals ending above it
    start with the one in which the run's first grain broke."""
    broke = np.flatnonzero(rec["events"] > 0)
    if not len(broke):
        return float("inf")
    return float(rec["strain"][broke[0] - 1]) if broke[0] > 0 else -float("inf")


def table(run_dirs: list[Path], from_strain: float | None) -> str:
    names = None
    lines = []
    for path in run_dirs:
        run = open_results(path, analyze=False)
        rec = run.record
        got = stress_change_by_events(rec["strain"], rec["stress_vertical"], rec["events"],
                                      strain_from=_first_breakage_strain(rec)
                                      if from_strain is None else from_strain)
        if names is None:
            names = [_class_name(c) for c in got["classes"]]
            lines.append("| run | particles, start -> end | record intervals | stress fell | of them without "
                         "an event | corr(events, change) | fall median / p90 / max | "
                         + " | ".join(f"{n} events: mean change, share falling" for n in names) + " |")
            lines.append("|---" * (7 + len(names)) + "|")
        cls = " | ".join(
            (f"{100 * c['mean_change']:+.2f} %, {c['drop_share']:.2f} (n {c['intervals']})"
             if c["intervals"] else "–") for c in got["classes"])
        lines.append(
            f"| {'/'.join(path.parts[-2:])} | {int(rec['particles'][0]):,} -> {int(rec['particles'][-1]):,} | {got['intervals']} | {got['drops']} | "
            f"{got['drops_without_events']} | {got['correlation']:.2f} | "
            f"{100 * got['drop_median']:.2f} / {100 * got['drop_p90']:.2f} / "
            f"{100 * got['drop_max']:.2f} % | {cls} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders")
    ap.add_argument("--from-strain", type=float, default=None,
                    help="leave out the record's intervals ending at or below this strain "
                         "(default: those before the run's first breakage)")
    ap.add_argument("--doc", help="write docs/<NAME>.md")
    ap.add_argument("--note", default="", help="a sentence for the doc: which runs these are")
    a = ap.parse_args(argv)
    text = table(a.runs, a.from_strain)
    print(text)
    if a.doc:
        since = ("the first breakage" if a.from_strain is None
                 else f"{100 * a.from_strain:.1f} % strain")
        head = (f"Compression-curve serration (benchmarks/curve_serration.py, intervals from "
                f"{since} on, event classes from {EVENT_BINS}), "
                f"{datetime.date.today()}: the relative change of the plate stress over each "
                f"interval of the dense record against the breakage events in it. "
                f"{a.note}\n\n")
        (HERE / "docs" / f"{a.doc}.md").write_text(head + text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
