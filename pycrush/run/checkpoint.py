"""Checkpoints: a LAMMPS restart file plus ``checkpoint.json`` (the driver's, the protocol's
and every hook's state), and the question "is this run folder complete?".

One numbering: a checkpoint written after snapshot k holds ``"snapshot": k`` and its restart
file is ``checkpoint.<stage>.<k:04d>.restart``; a resumed run continues with target k + 1.
Checkpoints between snapshots (``[compression].checkpoint_interval_mm``) hold ``"part": j``
(j-th since snapshot k; 0 at the snapshot) and write ``checkpoint.<stage>.<k:04d>.<j:03d>.restart``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io.atomic import write_text

CHECKPOINT = "checkpoint.json"
SUMMARY = "summary.json"
PROGRESS = "progress.json"   # how far a running stage is (rewritten every 30 s)
STOP = "STOP"                # a file a user (or `pycrush study --stop`) puts in a running run's
                             # folder: the run ends at its next checkpoint
EXIT_STOPPED = 75            # its exit code (EX_TEMPFAIL: nothing wrong, continue later)


class CheckpointError(ValueError):
    """No usable checkpoint where one was asked for."""


class StoppedAtCheckpoint(Exception):
    """The run found a STOP file in its folder and ended right after writing a checkpoint:
    nothing is lost, ``--resume`` continues from there on the same path."""


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    raise TypeError(f"cannot store {type(obj)} in a checkpoint")


def to_json(obj, **kw) -> str:
    return json.dumps(obj, default=_json_default, **kw)


def restart_name(stage: str, snapshot: int | None, part: int = 0) -> str:
    if snapshot is None:
        return f"checkpoint.{stage}.restart"
    return f"checkpoint.{stage}.{snapshot:04d}.restart" if part == 0 else \
        f"checkpoint.{stage}.{snapshot:04d}.{part:03d}.restart"


def write_checkpoint(folder: Path, state: dict) -> None:
    """Write checkpoint.json atomically, then drop older restart files."""
    write_text(folder / CHECKPOINT, to_json(state))
    for old in folder.glob("checkpoint.*.restart"):
        if old.name != state["restart"]:
            old.unlink()


def read_checkpoint(folder: str | Path) -> dict:
    path = Path(folder) / CHECKPOINT
    if not path.is_file():
        raise CheckpointError(f"{folder}: no {CHECKPOINT} (nothing to resume or compress from)")
    try:
        state = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: not a pycrush checkpoint ({exc})") from None
    if not (Path(folder) / state.get("restart", "")).is_file():
        raise CheckpointError(f"{folder}: checkpoint restart file {state.get('restart')} is missing")
    # LAMMPS restores fix pc_state's values only into a fix with the same columns: a restart
    # with other columns came back as garbage ("Lost atoms: original 223 current 175" for 139)
    written = state.get("per_atom", list(LEGACY_PER_ATOM))
    if written != per_atom_columns():
        raise CheckpointError(f"{folder}: checkpoint written with per-atom values {' '.join(written)}; "
                              f"this pycrush keeps {' '.join(per_atom_columns())}: prepare the "
                              f"specimen (or the run) again")
    return state


# the per-atom values of checkpoints written before true_mass was kept (2026-12-17)
LEGACY_PER_ATOM = ("i_generation", "i_parent", "d_strength", "i_growing")


def per_atom_columns() -> list[str]:
    """The columns of fix pc_state this pycrush writes and reads (recorded in checkpoints)."""
    from ..state import PARTICLE_PROPERTIES
    return [name for name, _ in PARTICLE_PROPERTIES.values()]


def run_is_complete(folder: str | Path) -> bool:
    """The run in ``folder`` ran every stage of its protocol (summary.json says so)."""
    path = Path(folder) / SUMMARY
    if not path.is_file():
        return False
    try:
        return bool(json.loads(path.read_text()).get("complete", False))
    except json.JSONDecodeError:
        return False
