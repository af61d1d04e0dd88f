"""Checkpoints: everything a run needs to continue bit for bit.

A checkpoint holds the state arrays, the contact lists with their history, the
integrator's counters and accumulators, the observers and how much of
``results.h5`` belonged to the run at that moment.  It is written to a temporary
file and moved into place, so a kill never leaves a broken checkpoint.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from millsim.contact.forces import D_IMPACTS
from millsim.integrators import N_STATS

if TYPE_CHECKING:
    from millsim.simulation import Simulation

FORMAT = "millsim-checkpoint-4"  # 2: lists without scratch, stats with S_LAST_EVALS;
#   3: a small header pickled before the body, so the format is read without the body;
#   4: diag with D_IMPACTS (a format-3 file is still read: its diag gets the entry)
FORMAT_3 = "millsim-checkpoint-3"
READS = (FORMAT, FORMAT_3)
_SIM_ARRAYS = ("force", "torque", "wall_torque", "diag", "stats", "x_build", "phi_build",
               "rates", "acc", "pstat", "imp_pend", "imp_hist", "seg_rate", "seg_imp",
               "seg_wear", "seg_world")  # fmt: skip


def save(sim: Simulation, path: Path, extra: dict) -> None:
    """Write the checkpoint of ``sim`` (and ``extra``: run bookkeeping) atomically."""
    data = {
        "state": sim.state,
        # without the pair constants (as large as the history; remade from the state)
        "lists": dataclasses.replace(sim.lists, pk=None),
        "arrays": {k: getattr(sim, k) for k in _SIM_ARRAYS},
        "observers": sim.observers,
        "extra": extra,
    }
    tmp = path.with_suffix(".tmp")
    with tmp.open("wb") as fh:
        pickle.dump({"format": FORMAT}, fh, protocol=pickle.HIGHEST_PROTOCOL)  # header
        pickle.dump(data, fh, protocol=pickle.HIGHEST_PROTOCOL)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _format_tag(header: object) -> str | None:
    found = header.get("format") if isinstance(header, dict) else None
    return found if isinstance(found, str) else None


def format_of(path: Path) -> str | None:
    """The format tag of a checkpoint file (None if it is not one); reads the header
    only (a file of format 1 or 2 was one dict with the tag in it: read whole)."""
    try:
        with path.open("rb") as fh:
            return _format_tag(pickle.load(fh))  # noqa: S301 - our own file, in the run's directory
    except Exception:  # noqa: BLE001 - anything unreadable is "not a checkpoint"
        return None


def restore(sim: Simulation, path: Path) -> dict:
    """Put a checkpoint's state into ``sim`` (built from the same scenario); returns extra."""
    with path.open("rb") as fh:
        found = _format_tag(pickle.load(fh))  # noqa: S301 - our own file, in the run's directory
        if found not in READS:
            if found is not None and found.startswith("millsim-checkpoint-"):
                raise ValueError(f"{path} was written by another version of millsim ({found}; "
                                 f"this one reads {' and '.join(READS)}): rerun from the start")
            raise ValueError(f"{path} is not a millsim checkpoint")
        data = pickle.load(fh)  # noqa: S301
    sim.state = data["state"]
    sim.restore_lists(data["lists"])  # (after the state: makes the pair constants)
    arrays = data["arrays"]
    if found == FORMAT_3:  # diag had no D_IMPACTS: say "maybe written"
        arrays["diag"] = np.concatenate([arrays["diag"][:D_IMPACTS], [1.0]])
    st = arrays["stats"]
    if len(st) < N_STATS:  # written before S_DRIFTED (a checkpoint is taken between steps: 0)
        arrays["stats"] = np.concatenate([st, np.zeros(N_STATS - len(st), st.dtype)])
    for k, v in arrays.items():
        setattr(sim, k, v)
    sim.observers = data["observers"]
    from millsim.observers_mill import MillObserver

    sim.mill_observer = next((o for o in sim.observers if isinstance(o, MillObserver)), None)
    sim._started = True
    return data["extra"]
