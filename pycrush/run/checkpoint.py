"""Checkpoints: a LAMMPS restart file plus ``checkpoint.json`` (the driver's, the protocol's
and every hook's state), and the question "is this run folder complete?".

One numbering: a checkpoint written after snapshot k holds ``"snapshot": k`` and its restart
file is ``checkpoint.<stage>.<k:04d>.restart``; a resumed run continues with target k + 1.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io.atomic import write_text

CHECKPOINT = "checkpoint.json"
SUMMARY = "summary.json"


class CheckpointError(ValueError):
    """No usable checkpoint where one was asked for."""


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


def restart_name(stage: str, snapshot: int | None) -> str:
    return f"checkpoint.{stage}.restart" if snapshot is None else \
        f"checkpoint.{stage}.{snapshot:04d}.restart"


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
    return state


def run_is_complete(folder: str | Path) -> bool:
    """The run in ``folder`` ran every stage of its protocol (summary.json says so)."""
    path = Path(folder) / SUMMARY
    if not path.is_file():
        return False
    try:
        return bool(json.loads(path.read_text()).get("complete", False))
    except json.JSONDecodeError:
        return False
