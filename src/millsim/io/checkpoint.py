"""Checkpoints: everything a run needs to continue bit for bit, as an HDF5 file.

``checkpoint.h5`` holds the particle store, the contact lists with their history,
the integrator's counters and accumulators, the observers' state and how much of
``results.h5`` belonged to the run at that moment.  It holds numbers and strings
only, in an explicit schema (``FORMAT``, docs/file_formats.md): reading one runs no
code, unlike the pickles of formats 1–5 (``checkpoint.pkl``), which are refused
unread.  It is written to a temporary file and moved into place, so a kill never
leaves a broken checkpoint.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from millsim.engine.records import Accumulators, Outputs
from millsim.engine.scene import State
from millsim.errors import ScenarioError
from millsim.io.jsonfile import read_json

if TYPE_CHECKING:
    from millsim.engine.api import Engine

FORMAT = "millsim-checkpoint-7"  # 7: the engine's records by group (6: one group of arrays)
NAME = "checkpoint.h5"
OLD_NAME = "checkpoint.pkl"
_LISTS = ("nb_start", "nb_j", "hist", "hist_t", "wnb_start", "wnb_s", "whist", "whist_t")
# The schema: each group of the file holds the fields of one of the simulation's
# records (``engine.api.Engine``), read back into the same record; the lists' pair
# constants are left out (as large as the history; remade from the state).
SCHEMA: dict[str, tuple[str, ...]] = {
    "state": State.PER_PARTICLE,
    "lists": _LISTS,
    "outputs": Outputs._fields,
    "books": Accumulators._fields,
    "listing": ("x_build", "phi_build", "seg_world"),
}
# arrays with a row per particle outside ``state`` (their length is the particle count)
_PER_PARTICLE = {
    ("outputs", "force"),
    ("outputs", "torque"),
    ("outputs", "pstat"),
    ("listing", "x_build"),
}
# scalars of the listing group's attributes: the listing's own, then the simulation's
_SIM_SCALARS = {
    "reorders": int,
    "rebuild_stop": int,
    "removed_energy": float,
    "event_time_s": float,
}
_LISTING_SCALARS = ("reorders", "rebuild_stop")


def _scalar_holder(sim: Engine, name: str) -> Any:
    return sim.listing if name in _LISTING_SCALARS else sim


def _record(sim: Engine, group: str) -> Any:
    """The live record of ``group`` (``listing``: ``Listing``, which holds two of the
    scalars too)."""
    records = {"state": sim.state, "lists": sim.lists, "outputs": sim.outputs, "books": sim.books}
    return records.get(group, sim.listing)


# ------------------------------------------------------------------ plain data
# Observers' state and the writer's pending rows are plain data: numbers, strings,
# None, arrays, lists and dicts of them.  Each value becomes a dataset or an attribute
# of a group whose ``kind`` attribute says how to read it back; nothing else is written
# (``_put`` refuses it), nothing else is read.


def _put(group: h5py.Group, key: str, value: Any) -> None:
    if isinstance(value, dict):
        sub = group.create_group(key)
        sub.attrs["kind"] = "dict"
        for k, v in value.items():
            if not isinstance(k, str) or "/" in k or k.startswith("."):
                raise TypeError(f"checkpoint: key {k!r} is not a plain name")
            _put(sub, k, v)
    elif isinstance(value, (list, tuple)) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        ints = all(isinstance(v, int) for v in value)
        ds = group.create_dataset(key, data=np.asarray(value, np.int64 if ints else float))
        ds.attrs["kind"] = "list"
    elif isinstance(value, (list, tuple)):
        sub = group.create_group(key)
        sub.attrs["kind"] = "items"
        sub.attrs["length"] = len(value)
        for k, v in enumerate(value):
            _put(sub, str(k), v)
    elif isinstance(value, np.ndarray):
        if value.dtype.kind not in "fiub":
            raise TypeError(f"checkpoint: {key} has dtype {value.dtype}")
        ds = group.create_dataset(key, data=value)
        ds.attrs["kind"] = "array"
    elif hasattr(value, "__dict__") and not isinstance(value, type):  # an object's state
        _put(group, key, vars(value))
        group[key].attrs["kind"] = "object"
        group[key].attrs["class"] = type(value).__name__
    elif value is None or isinstance(value, (bool, int, float, str, np.generic)):
        sub = group.create_group(key)
        sub.attrs["kind"] = "none" if value is None else "scalar"
        if value is not None:
            sub.attrs["value"] = value
            sub.attrs["type"] = type(
                value.item() if isinstance(value, np.generic) else value
            ).__name__
    else:
        raise TypeError(f"checkpoint: {key} is a {type(value).__name__}, not plain data")


_SCALARS = {"bool": bool, "int": int, "float": float, "str": str}


class _State(dict):
    """An object's attributes read back (``_put`` of an object): applied to the object
    of the same class in the new run by ``_apply``, never used to make one."""

    def __init__(self, cls: str, d: dict):
        super().__init__(d)
        self.cls = cls


def _apply(obj: Any, state: _State, where: str) -> None:
    if type(obj).__name__ != state.cls:
        raise ValueError(
            f"{where} holds the state of a {state.cls}, this run has a {type(obj).__name__}"
        )
    for k, v in state.items():
        if isinstance(v, _State):
            _apply(getattr(obj, k), v, f"{where}.{k}")
        else:
            setattr(obj, k, v)


def check_plain(observers: list) -> None:
    """Raise TypeError naming the first attribute of ``observers`` that a checkpoint
    cannot hold (the same encoding as ``save``, into memory)."""
    with h5py.File("check", "w", driver="core", backing_store=False) as f:
        for k, obs in enumerate(observers):
            _put(f, str(k), obs)


def _get(node: h5py.Group | h5py.Dataset) -> Any:
    kind = node.attrs.get("kind")
    if kind == "array":
        return node[()]
    if kind == "list":
        return node[()].tolist()
    if kind == "dict":
        return {k: _get(node[k]) for k in node}
    if kind == "object":
        return _State(str(node.attrs.get("class")), {k: _get(node[k]) for k in node})
    if kind == "items":
        return [_get(node[str(k)]) for k in range(int(node.attrs["length"]))]
    if kind == "none":
        return None
    if kind == "scalar" and node.attrs.get("type") in _SCALARS:
        return _SCALARS[node.attrs["type"]](node.attrs["value"])
    raise ValueError(f"unknown entry {node.name!r} ({kind!r})")


# ------------------------------------------------------------------ write and read
def save(sim: Engine, path: Path, extra: dict, scenario_sha: str = "", run_id: str = "") -> None:
    """Write the checkpoint of ``sim`` (and ``extra``: run bookkeeping, plain data)
    atomically; ``scenario_sha`` is the SHA-256 of the run's scenario.toml, ``run_id``
    the run's identity (as in its results.h5).  The file's content digest
    (``content_sha256``, over every dataset and attribute) lets a resume refuse a file
    damaged since.  The pair constants are left out (as large as the history; remade
    from the state)."""
    s = sim.state
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["scenario_sha256"] = scenario_sha
        f.attrs["run_id"] = run_id
        f.attrs["counts"] = json.dumps(extra.get("counts"))
        f.attrs["particles"] = sim.n_particles
        f.attrs["time"] = sim.time
        for group, fields in SCHEMA.items():
            g = f.create_group(group)
            rec = _record(sim, group)
            for name in fields:
                g.create_dataset(name, data=getattr(rec, name))
        f["state"].attrs["step"] = s.step
        f["state"].attrs["next_id"] = s.next_id
        for name in _SIM_SCALARS:
            f["listing"].attrs[name] = getattr(_scalar_holder(sim, name), name)
        g = f.create_group("observers")
        for k, obs in enumerate(sim.observers):
            _put(g, str(k), obs)
        _put(f, "extra", extra)
        f.attrs[DIGEST] = content_digest(f)
        f.flush()
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


DIGEST = "content_sha256"


def content_digest(f: h5py.File) -> str:
    """SHA-256 over every dataset (name, dtype, shape, bytes) and every attribute (name
    and value) of ``f`` but the digest itself, in name order: what bytes a damage
    (zeros written over the middle of the file, say) changes without breaking HDF5's
    own structure."""
    digest = hashlib.sha256()

    def attrs(name: str, node: h5py.HLObject) -> None:
        for key in sorted(node.attrs):
            if name == "/" and key == DIGEST:
                continue
            value = node.attrs[key]
            data = np.asarray(value).tobytes() if not isinstance(value, str) else value.encode()
            digest.update(f"{name}@{key}:".encode() + data)

    names: list[str] = []
    f.visit(names.append)
    attrs("/", f)
    for name in sorted(names):
        node = f[name]
        attrs(name, node)
        if isinstance(node, h5py.Dataset):
            a = np.ascontiguousarray(node[()])
            digest.update(f"{name}:{a.dtype.str}:{a.shape}:".encode() + a.tobytes())
    return digest.hexdigest()


def header_of(path: Path) -> dict | None:
    """The header of a checkpoint file (format, scenario_sha256, run_id, counts,
    particles, time), or None if it is not an HDF5 checkpoint.  Reads the header only."""
    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
            if not isinstance(fmt, str):
                return None
            a = f.attrs
            return {
                "format": fmt,
                "scenario_sha256": str(a.get("scenario_sha256", "")),
                "run_id": str(a.get("run_id", "")),
                "counts": json.loads(a.get("counts", "null")),
                "particles": int(a["particles"]) if "particles" in a else None,
                "time": float(a["time"]) if "time" in a else None,
            }
    except (OSError, ValueError, TypeError):
        return None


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
    not a run folder, no or a foreign checkpoint (an old pickle is refused unread: it
    could run code), a checkpoint of another run or damaged (``read``), an edited
    scenario.toml, a results.h5 missing, unreadable or shorter than the checkpoint.
    Returns the checkpoint's header.  Reads only."""
    from millsim.io.hdf5 import FORMAT as RESULTS_FORMAT
    from millsim.io.hdf5 import open_error_reason

    def refuse(why: str) -> ScenarioError:
        return ScenarioError("--resume", str(out), why)

    if not out.is_dir():
        raise refuse("not a folder; give the --out folder of a stopped run")
    ck = out / NAME
    if not ck.is_file():
        if (out / OLD_NAME).is_file():
            raise refuse(
                f"its {OLD_NAME} is a pickle checkpoint of an older millsim, which "
                "this version does not load (loading a pickle can run any code): "
                "rerun it from the start"
            )
        raise refuse(
            f"no {NAME} here: the run never reached its first checkpoint "
            "(start it again) or this is not a run folder"
        )
    head = header_of(ck)
    if head is None:
        raise refuse(
            f"its {NAME} is not a millsim checkpoint (unreadable or cut short): "
            "rerun it from the start"
        )
    if head["format"] != FORMAT:
        raise refuse(
            f"its {NAME} has format {head['format']}, this millsim reads {FORMAT} "
            "(written by another version: rerun it from the start)"
        )
    scn = out / "scenario.toml"
    if not scn.is_file():
        raise refuse("no scenario.toml here (deleted?): the run cannot be rebuilt")
    res = out / "results.h5"
    if not res.is_file():
        raise refuse("no results.h5 here (deleted?): the run's output cannot be continued")
    try:
        with h5py.File(res, "r") as f:
            if f.attrs.get("format") != RESULTS_FORMAT:
                raise refuse("its results.h5 is not a millsim results file")
            run_id = str(f.attrs.get("run_id", ""))
            if run_id and head["run_id"] and run_id != head["run_id"]:
                raise refuse(
                    f"its {NAME} is of another run (run {head['run_id'][:8]}) than "
                    f"its results.h5 (run {run_id[:8]}): copied from another "
                    "folder? rerun it from the start"
                )
            sha = head.get("scenario_sha256")
            if sha and file_sha256(scn) != sha:
                raise refuse(
                    "its scenario.toml was edited after the run started (it no "
                    "longer matches the checkpoint): restore it, or start a new "
                    "run with --out"
                )
            counts = head.get("counts")
            if counts and (
                f["frames/time"].shape[0] < counts["frames"]
                or f["frames/id"].shape[0] < counts["rows"]
            ):
                raise refuse(
                    "its results.h5 holds less than the checkpoint expects "
                    "(cut short or replaced): rerun it from the start"
                )
    except OSError as exc:
        raise refuse(f"its results.h5: {open_error_reason(exc)}") from None
    except KeyError as exc:
        raise refuse(
            f"its results.h5 is incomplete ({str(exc)[:100]}): rerun it from the start"
        ) from None
    try:
        extra = read(ck)["extra"]
        if not {"start", "total", "wall", "counts"} <= set(extra):
            raise ValueError("its extra entry lacks the run's bookkeeping")
    except ValueError as exc:
        raise refuse(f"its {NAME} cannot be used: {exc}; rerun it from the start") from None
    return head


def read(path: Path) -> dict:
    """Everything a checkpoint holds, read and checked: its digest (when it has one:
    files of earlier versions do not), every entry of the schema present, the
    per-particle arrays of one length, the lists a CSR of that many rows whose
    history fits them, the observers' and bookkeeping entries plain data.  Raises
    ValueError naming the first thing wrong (a damaged file's HDF5 errors included)."""
    head = header_of(path)
    if head is None:
        raise ValueError(f"{path} is not a millsim checkpoint")
    if head["format"] != FORMAT:
        raise ValueError(
            f"{path} was written by another version of millsim ({head['format']}; "
            f"this one reads {FORMAT}): rerun from the start"
        )
    try:
        with h5py.File(path, "r") as f:
            stored = f.attrs.get(DIGEST)
            if stored is not None and str(stored) != content_digest(f):
                raise ValueError(
                    "its content does not match its digest (the file was "
                    "damaged after it was written)"
                )
            data: dict[str, Any] = {
                group: {name: f[group][name][()] for name in fields}
                for group, fields in SCHEMA.items()
            }
            data["step"] = int(f["state"].attrs["step"])
            data["next_id"] = int(f["state"].attrs["next_id"])
            attrs = f["listing"].attrs
            data["scalars"] = {name: kind(attrs[name]) for name, kind in _SIM_SCALARS.items()}
            obs = f["observers"]
            data["observers"] = [_get(obs[str(k)]) for k in range(len(obs))]
            data["extra"] = _get(f["extra"])
    except KeyError as exc:
        raise ValueError(f"it lacks {str(exc)[:120]} (not a complete {FORMAT} file)") from None
    except (OSError, RuntimeError, TypeError) as exc:  # HDF5's own: a damaged structure
        raise ValueError(f"it is damaged ({str(exc)[:120]})") from None
    _check_fit(data)
    return data


def _check_fit(data: dict) -> None:
    """The checkpoint's arrays fit together (ValueError naming the first that does not)."""
    arrays, lists = data["state"], data["lists"]
    n = len(arrays["ids"])
    for name, a in arrays.items():
        if a.ndim == 0 or len(a) != n:
            raise ValueError(f"its state/{name} holds {a.shape} values for {n} particles")
    for start, keys, rows in (
        ("nb_start", "nb_j", ("hist", "hist_t")),
        ("wnb_start", "wnb_s", ("whist", "whist_t")),
    ):
        csr = lists[start]
        if (
            csr.ndim != 1
            or len(csr) != n + 1
            or (
                n >= 0
                and len(csr)
                and (csr[0] != 0 or np.any(np.diff(csr) < 0) or csr[-1] > len(lists[keys]))
            )
        ):
            raise ValueError(f"its lists/{start} is not the list of {n} particles")
        for name in rows:
            if len(lists[name]) != len(lists[keys]):
                raise ValueError(
                    f"its lists/{name} has {len(lists[name])} rows, lists/{keys} {len(lists[keys])}"
                )
    for group, name in _PER_PARTICLE:
        if len(data[group][name]) != n:
            raise ValueError(
                f"its {group}/{name} has {len(data[group][name])} rows for {n} particles"
            )
    if not isinstance(data["extra"], dict):
        raise ValueError("its extra entry is not the run's bookkeeping")


def _check_state(live: Any, held: Any, where: str) -> None:
    """A checkpoint's observer entry fits the live observer it is to be put into: the
    same class, each attribute one the observer has, of the same kind (arrays of the
    same dimensions and kind of number, numbers, strings, lists, dicts).  None on
    either side passes (attributes made on first use)."""
    if isinstance(held, _State):
        if type(live).__name__ != held.cls:
            raise ValueError(
                f"{where} holds the state of a {held.cls}, this run has a {type(live).__name__}"
            )
        for k, v in held.items():
            if not hasattr(live, k):
                raise ValueError(
                    f"{where} has an entry {k!r} that the run's {held.cls} does not have"
                )
            _check_state(getattr(live, k), v, f"{where}.{k}")
        return
    if live is None or held is None:
        return

    def kind(v: Any) -> str:
        if isinstance(v, np.ndarray):
            return f"{v.ndim}-d array of {'numbers' if v.dtype.kind in 'iuf' else v.dtype.kind}"
        if isinstance(v, (bool, np.bool_)):
            return "bool"
        if isinstance(v, (int, float, np.integer, np.floating)):
            return "number"
        for t, name in ((str, "string"), (dict, "dict"), ((list, tuple), "list")):
            if isinstance(v, t):
                return name
        return "object"

    if isinstance(live, np.ndarray) and isinstance(held, np.ndarray) and live.size == 0:
        return  # (an empty array of the fresh run: its shape is not yet the run's)
    if kind(live) != kind(held):
        raise ValueError(f"{where} holds a {kind(held)}, the run's observer a {kind(live)}")


def restore(sim: Engine, path: Path) -> dict:
    """Put a checkpoint's records into ``sim`` (built from the same scenario, with
    observers of the same classes); returns extra.  A file that is not a checkpoint of
    this format, damaged, or whose entries do not fit ``sim`` raises ValueError naming
    what, before anything of ``sim`` is changed."""
    data = read(path)
    _check_fits(sim, data)
    for group in ("state", "lists", "listing"):
        rec = _record(sim, group)
        for name, a in data[group].items():
            setattr(rec, name, a)
    sim.outputs = sim.outputs._replace(**data["outputs"])
    sim.books = sim.books._replace(**data["books"])
    sim.state.step, sim.state.next_id = data["step"], data["next_id"]
    for name, v in data["scalars"].items():
        setattr(_scalar_holder(sim, name), name, v)
    for k, (obs, state) in enumerate(zip(sim.observers, data["observers"], strict=True)):
        _apply(obs, state, f"{path.name}: observers[{k}]")
    sim.restored()
    return data["extra"]


def check_fits(sim: Engine, out: Path) -> None:
    """Refuse, in one line, the checkpoint of ``out`` if its entries do not fit ``sim``
    (built from the run's scenario.toml): what ``restore`` would find, before it runs."""
    try:
        _check_fits(sim, read(out / NAME))
    except ValueError as exc:
        raise ScenarioError(
            "--resume", str(out), f"its {NAME} cannot be used: {exc}; rerun it from the start"
        ) from None


def _check_fits(sim: Engine, data: dict) -> None:
    """ValueError naming the first entry of ``data`` (``read``) that does not fit ``sim``:
    an array of other dimensions or kind (or, but for the per-particle ones and the
    lists, of another length), other observers, an observer's entry the live observer
    does not have or of another kind (``_check_state``)."""
    for group in SCHEMA:
        live_of = _record(sim, group)
        for name, a in data[group].items():
            live = getattr(live_of, name)
            varies = group in ("state", "lists") or (group, name) in _PER_PARTICLE
            if (
                a.ndim != live.ndim
                or a.shape[1:] != live.shape[1:]
                or (not varies and a.shape != live.shape)
                or (a.dtype.kind in "iu") != (live.dtype.kind in "iu")
            ):
                raise ValueError(
                    f"its {group}/{name} is {a.dtype}{a.shape}, the run's {live.dtype}{live.shape}"
                )
    observers = data["observers"]
    names = [type(o).__name__ for o in sim.observers]
    held = [getattr(o, "cls", None) for o in observers]
    if held != names:
        raise ValueError(f"it holds the observers {held}, this run has {names}")
    for k, (obs, state) in enumerate(zip(sim.observers, observers, strict=True)):
        _check_state(obs, state, f"observers[{k}]")
