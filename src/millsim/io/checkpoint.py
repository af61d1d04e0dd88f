"""Checkpoints: everything a run needs to continue bit for bit.

A checkpoint holds the state arrays, the contact lists with their history, the
integrator's counters and accumulators, the observers and how much of
``results.h5`` belonged to the run at that moment.  It is written to a temporary
file and moved into place, so a kill never leaves a broken checkpoint.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pickle
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from millsim.contact.forces import D_IMPACTS
from millsim.errors import ScenarioError
from millsim.integrators import N_STATS
from millsim.io.jsonfile import read_json

if TYPE_CHECKING:
    from millsim.simulation import Simulation

FORMAT = "millsim-checkpoint-5"  # 2: lists without scratch, stats with S_LAST_EVALS;
#   3: a small header pickled before the body, so the format is read without the body;
#   4: diag with D_IMPACTS (a format-3 file is still read: its diag gets the entry);
#   5: the header holds the scenario file's SHA-256 and the results file's counts, so
#      that a resume is checked before anything is loaded (4 and 3 are still read)
FORMAT_3 = "millsim-checkpoint-3"
READS = (FORMAT, "millsim-checkpoint-4", FORMAT_3)
_SIM_ARRAYS = ("force", "torque", "wall_torque", "diag", "stats", "x_build", "phi_build",
               "rates", "acc", "pstat", "imp_pend", "imp_hist", "seg_rate", "seg_imp",
               "seg_wear", "seg_world")  # fmt: skip


def save(sim: Simulation, path: Path, extra: dict, scenario_sha: str = "") -> None:
    """Write the checkpoint of ``sim`` (and ``extra``: run bookkeeping) atomically;
    ``scenario_sha`` is the SHA-256 of the run's scenario.toml."""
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
        header = {"format": FORMAT, "scenario_sha256": scenario_sha,
                  "counts": extra.get("counts")}
        pickle.dump(header, fh, protocol=pickle.HIGHEST_PROTOCOL)
        pickle.dump(data, fh, protocol=pickle.HIGHEST_PROTOCOL)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _format_tag(header: object) -> str | None:
    found = header.get("format") if isinstance(header, dict) else None
    return found if isinstance(found, str) else None


def header_of(path: Path) -> dict | None:
    """The header of a checkpoint file (None if it is not one); reads the header only
    (a file of format 1 or 2 was one dict with the tag in it: read whole)."""
    try:
        with path.open("rb") as fh:
            head = pickle.load(fh)  # noqa: S301 - our own file, in the run's directory
    except Exception:  # noqa: BLE001 - anything unreadable is "not a checkpoint"
        return None
    return head if _format_tag(head) is not None else None


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def is_complete(out: Path) -> bool:
    """Whether the run in ``out`` ended normally (its summary.json says status ok)."""
    try:
        return read_json(out / "summary.json").get("status") == "ok"
    except (ValueError, AttributeError, OSError):
        return False


def check_resumable(out: Path) -> dict:
    """Refuse, with one line naming what is wrong, a folder whose run cannot be continued:
    not a run folder, no or a foreign checkpoint, an edited scenario.toml, a results.h5
    missing, unreadable or shorter than the checkpoint.  Returns the checkpoint's header.
    Reads only; writes nothing."""
    from millsim.io.hdf5 import FORMAT as RESULTS_FORMAT
    from millsim.io.hdf5 import open_error_reason

    def refuse(why: str) -> ScenarioError:
        return ScenarioError("--resume", str(out), why)

    if not out.is_dir():
        raise refuse("not a folder; give the --out folder of a stopped run")
    ck = out / "checkpoint.pkl"
    if not ck.is_file():
        raise refuse("no checkpoint.pkl here: the run never reached its first checkpoint "
                     "(start it again) or this is not a run folder")
    head = header_of(ck)
    found = None if head is None else _format_tag(head)
    if found is None:
        raise refuse("its checkpoint.pkl is not a millsim checkpoint (unreadable or cut "
                     "short): rerun it from the start")
    if found not in READS:
        raise refuse(f"its checkpoint.pkl has format {found}, this millsim reads "
                     f"{', '.join(READS)} (written by another version: rerun it from the start)")
    scn = out / "scenario.toml"
    if not scn.is_file():
        raise refuse("no scenario.toml here (deleted?): the run cannot be rebuilt")
    sha = head.get("scenario_sha256")
    if sha and file_sha256(scn) != sha:
        raise refuse("its scenario.toml was edited after the run started (it no longer "
                     "matches the checkpoint): restore it, or start a new run with --out")
    res = out / "results.h5"
    if not res.is_file():
        raise refuse("no results.h5 here (deleted?): the run's output cannot be continued")
    try:
        import h5py

        with h5py.File(res, "r") as f:
            if f.attrs.get("format") != RESULTS_FORMAT:
                raise refuse("its results.h5 is not a millsim results file")
            counts = head.get("counts")
            if counts and (f["frames/time"].shape[0] < counts["frames"]
                           or f["frames/id"].shape[0] < counts["rows"]):  # fmt: skip
                raise refuse("its results.h5 holds less than the checkpoint expects "
                             "(cut short or replaced): rerun it from the start")
    except OSError as exc:
        raise refuse(f"its results.h5: {open_error_reason(exc)}") from None
    except KeyError as exc:
        raise refuse(f"its results.h5 is incomplete ({str(exc)[:100]}): rerun it from the "
                     "start") from None
    return head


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
