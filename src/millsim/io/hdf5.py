"""The results file ``results.h5`` and the run files beside it (docs/file_formats.md).

Layout:
    /            attrs: format, millsim_version, dt, integrator, material_names (JSON)
    /walls       seg_local (S,4), seg_wall (S,), center (W,2), angular_velocity (W,),
                 ramp_time (W,)
    /series/<k>  one 1-D dataset per observed quantity, "time" included
    /frames      time (F,), step (F,), offset (F+1,): particles of frame f are rows
                 offset[f]:offset[f+1] of id, position (·,2), velocity (·,2), spin,
                 angle, radius, material; wall_angle (F,W)
Every dataset is chunked and extendable.  Frames and series samples are kept in
memory and written in batches, one append per dataset per batch: when FLUSH_FRAMES
frames or FLUSH_BYTES of rows are waiting, when FLUSH_SECONDS of wall time have passed
since the last batch (checked whenever frames come: the time loop keeps them and
hands them over at each of its returns, about every ``simulation.STRETCH_S``), and
at an interrupt, a failure and the end; the first frame (the start) at once.  A
checkpoint does not write them: it keeps what is waiting, and a resume takes it
back.  A run killed at any moment leaves a readable file whose last batch is at most
FLUSH_SECONDS plus one return of the loop (STRETCH_S, or one frame interval where a
frame takes longer) of wall time old.
"""

from __future__ import annotations

import hashlib
import json
import platform
import re
import subprocess
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np
import tomli_w
from h5py import h5s

from millsim.contact.forces import impact_bin_edges
from millsim.contact.walls import wall_angle
from millsim.io.jsonfile import write_json

if TYPE_CHECKING:
    from millsim.engine.api import Engine

FORMAT = "millsim-results-1"
FLUSH_FRAMES = 256
FLUSH_BYTES = 32 * 2**20
FLUSH_SECONDS = 5.0

FRAME_BYTES = 84  # per particle and frame (the fields below)
_FRAME_FIELDS = {
    "id": ((), np.int64),
    "position": ((2,), np.float64),
    "velocity": ((2,), np.float64),
    "spin": ((), np.float64),
    "angle": ((), np.float64),
    "radius": ((), np.float64),
    "material": ((), np.int32),
    "damage": ((), np.float64),
    "mass": ((), np.float64),
}


def open_error_reason(exc: OSError) -> str:
    """Why h5py could not open a results file, for people: cut short, locked by a
    writer, not HDF5 (damaged), or h5py's own words.  The truncation is looked for first
    and the lock as HDF5's own phrase: a truncated file's message speaks of "sblock"."""
    text = str(exc).lower()
    if "truncated file" in text:
        m = re.search(r"eof = (\d+).*stored_eof = (\d+)", text)
        size = f" ({int(m[1]):,} of its {int(m[2]):,} bytes)" if m else ""
        return (
            f"cut short{size}: the file is truncated (a copy or a disk that stopped "
            "half way?); rerun the scenario"
        )
    if "unable to lock file" in text or re.search(r"\block(ed)?\b", text):
        return "locked by another process (is a run still writing it?); wait for it to finish"
    if "signature" in text or "eof" in text:
        return "not a readable HDF5 file (truncated or damaged); rerun the scenario"
    return f"cannot be read ({str(exc)[:120]})"


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=5,
            check=False,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance(sim: Engine, run_id: str = "") -> dict:
    import numba

    from millsim.version import __version__

    return {
        "run_id": run_id,
        "millsim_version": __version__,
        "git_commit": _git_commit(),
        "seed": sim.scenario.simulation.seed,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "machine": platform.platform(),
        "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def write_run_files(out: Path, sim: Engine, run_id: str = "") -> str:
    """``scenario.toml`` (fully resolved: dt, skin, max_speed, threads, reorder_every as used) and
    ``provenance.json`` (with the run's ``run_id``, also in results.h5 and the checkpoint:
    a resume tells a checkpoint of another run from an edited scenario); returns the
    SHA-256 of the scenario file (kept in checkpoints, so that a resume refuses an edited
    one)."""
    resolved = sim.scenario.to_dict()
    resolved["simulation"]["dt"] = sim.dt
    resolved["simulation"]["skin"] = sim.settings.skin
    resolved["simulation"]["max_speed"] = sim.settings.expected_speed
    resolved["simulation"]["threads"] = sim.settings.threads
    resolved["simulation"]["reorder_every"] = sim.settings.reorder_every
    data = tomli_w.dumps(resolved).encode()
    (out / "scenario.toml").write_bytes(data)
    write_json(out / "provenance.json", provenance(sim, run_id))
    return hashlib.sha256(data).hexdigest()


class ResultsWriter:
    """Appends series samples and frames to ``results.h5``."""

    def __init__(self, path: Path, sim: Engine, run_id: str = ""):
        from millsim.version import __version__

        tmp = path.with_suffix(".h5.part")
        self.path = path
        self.f = h5py.File(tmp, "w")
        self._tmp = tmp
        f, m = self.f, sim.model
        f.attrs["format"] = FORMAT
        f.attrs["millsim_version"] = __version__
        f.attrs["run_id"] = run_id
        f.attrs["dt"] = sim.dt
        f.attrs["integrator"] = sim.settings.integrator
        f.attrs["material_names"] = json.dumps(m.material_names)
        f.attrs["scenario"] = json.dumps(sim.scenario.to_dict())
        w = f.create_group("walls")
        w["seg_local"] = m.seg_local
        w["seg_wall"] = m.seg_wall
        w["center"] = m.wall_center
        w["angular_velocity"] = m.wall_w
        w["ramp_time"] = m.wall_ramp
        self.model = m
        self.series = f.create_group("series")
        fr = f.create_group("frames")
        nw = len(m.wall_w)
        fr.create_dataset("time", (0,), np.float64, maxshape=(None,), chunks=(256,))
        fr.create_dataset("step", (0,), np.int64, maxshape=(None,), chunks=(256,))
        fr.create_dataset("offset", data=np.zeros(1, np.int64), maxshape=(None,), chunks=(256,))
        # (maxshape None in the second axis: a scene without walls has nw = 0, and a chunk
        # may not be larger than the maximal shape)
        fr.create_dataset(
            "wall_angle", (0, nw), np.float64, maxshape=(None, None), chunks=(256, max(nw, 1))
        )
        for name, (shape, dt) in _FRAME_FIELDS.items():
            fr.create_dataset(
                name, (0,) + shape, dt, maxshape=(None,) + shape, chunks=(4096,) + shape
            )
        self.frames = fr
        self._init_buffers()
        # The file is moved into place at once so that the final name is always readable.
        self.f.flush()
        self._tmp.replace(self.path)

    def _init_buffers(self) -> None:
        self._buffer: dict[str, list[np.ndarray]] = {}  # series samples not yet in the file
        self._pending: list[dict[str, np.ndarray]] = []  # frames not yet in the file
        self._pending_bytes = 0
        self._pending_frames = 0
        self._last_flush = time.monotonic()
        self._ds = {
            name: self.frames[name]
            for name in (*_FRAME_FIELDS, "time", "step", "offset", "wall_angle")
        }
        self._end = int(self._ds["offset"][-1])  # rows in the file
        self._n_frames = int(self._ds["time"].shape[0])
        # the datasets' handles and lengths, kept here: h5py's lookups by name and its
        # shape queries cost ~0.1 ms each, a few hundred of them a batch
        self._series_ds = dict(self.series.items())
        self._len = {id(ds): ds.shape[0] for ds in (*self._ds.values(), *self._series_ds.values())}
        lengths = {self._len[id(ds)] for ds in self._series_ds.values()}
        self._n_series = lengths.pop() if lengths else 0

    @classmethod
    def reopen(cls, path: Path, sim: Engine, counts: dict[str, int]) -> ResultsWriter:
        """Open an existing results file to continue it; everything written after the
        checkpoint whose ``counts`` are given is cut off."""
        self = cls.__new__(cls)
        self.path = path
        self.f = h5py.File(path, "a")
        self.model = sim.model
        self.series = self.f["series"]
        self.frames = self.f["frames"]
        for ds in self.series.values():
            ds.resize(counts["series"], axis=0)
        fr = self.frames
        for name in ("time", "step", "wall_angle"):
            fr[name].resize(counts["frames"], axis=0)
        fr["offset"].resize(counts["frames"] + 1, axis=0)
        for name in _FRAME_FIELDS:
            fr[name].resize(counts["rows"], axis=0)
        self.f.flush()
        self._init_buffers()
        return self

    def counts(self) -> dict[str, int]:
        """How much the file holds (frames, particle rows, series samples): a checkpoint
        keeps these with what is still waiting (``pending``), so a checkpoint costs no
        write of the results file."""
        return {"frames": self._n_frames, "rows": self._end, "series": self._n_series}

    def pending(self) -> dict:
        """The frames and series samples waiting for the next batch (copies)."""
        return {
            "frames": list(self._pending),
            "series": {k: np.concatenate(v) for k, v in self._buffer.items()},
        }

    def restore_pending(self, pending: dict) -> None:
        """Take back the waiting frames and samples of a checkpoint (after ``reopen``)."""
        self._pending = list(pending["frames"])
        self._pending_bytes = sum(FRAME_BYTES * len(f["id"]) for f in self._pending)
        self._pending_frames = sum(len(f["time"]) for f in self._pending)
        self._buffer = {k: [np.asarray(v, float).reshape(-1)] for k, v in pending["series"].items()}

    def _append(self, ds: h5py.Dataset, values: np.ndarray) -> None:
        """Extend ``ds`` along its first axis by ``values`` (its dtype), through h5py's
        low-level calls: a third of the time of ``resize`` and a slice assignment."""
        n = self._len[id(ds)]  # (the handles live as long as the writer)
        values = np.ascontiguousarray(values, ds.dtype)
        if len(values):
            ds.id.set_extent((n + len(values),) + values.shape[1:])
        if values.size:  # (a scene without walls: wall_angle rows of width 0)
            space = ds.id.get_space()
            space.select_hyperslab((n,) + (0,) * (values.ndim - 1), values.shape)
            ds.id.write(h5s.create_simple(values.shape), space, values)
        self._len[id(ds)] = n + len(values)

    def write_series(self, sample: dict[str, float]) -> None:
        """Keep one sample of every series; they go to the file with the frames' batches."""
        for key, val in sample.items():
            self._buffer.setdefault(key, []).append(np.array([float(val)]))

    def write_columns(self, samples: dict[str, np.ndarray]) -> None:
        """Keep several samples of every series at once (equal-length arrays)."""
        for key, vals in samples.items():
            self._buffer.setdefault(key, []).append(np.array(vals, float).reshape(-1))

    def _flush_series(self) -> None:
        for key, vals in self._buffer.items():
            ds = self._series_ds.get(key)
            if ds is None:
                ds = self.series.create_dataset(
                    key, (0,), np.float64, maxshape=(None,), chunks=(1024,)
                )
                self._series_ds[key], self._len[id(ds)] = ds, 0
            self._append(ds, np.concatenate(vals))
            self._n_series = self._len[id(ds)]
        self._buffer = {}

    def write_frame(self, sim: Engine) -> None:
        """Keep a copy of the state now as a frame (``write_frames``)."""
        s = sim.state
        self.write_frames(
            sim,
            np.array([s.step], np.int64),
            s.x[None],
            s.v[None],
            s.w[None],
            s.th[None],
            s.damage[None],
        )

    def write_frames(
        self,
        sim: Engine,
        step: np.ndarray,
        x: np.ndarray,
        v: np.ndarray,
        w: np.ndarray,
        th: np.ndarray,
        damage: np.ndarray,
    ) -> None:
        """Keep copies of F frames of the particle set now (ids, radii, masses and
        materials of ``sim``'s state): ``step`` (F,) the steps, ``x``, ``v`` (F, N, 2),
        ``w``, ``th``, ``damage`` (F, N); a batch is written when one is due."""
        s, m = sim.state, self.model
        nf, n = len(step), len(s.ids)
        time_s = np.asarray(step, np.int64) * sim.dt
        angles = np.array(
            [
                [wall_angle(float(t), m.wall_w[k], m.wall_ramp[k]) for k in range(len(m.wall_w))]
                for t in time_s
            ],
            float,
        )
        frame = {
            "time": time_s,
            "step": np.array(step, np.int64),
            "wall_angle": angles.reshape(nf, len(m.wall_w)),
            "rows": np.full(nf, n, np.int64),
            "id": np.tile(s.ids, nf),
            "position": x[:nf].reshape(nf * n, 2).copy(),
            "velocity": v[:nf].reshape(nf * n, 2).copy(),
            "spin": w[:nf].reshape(-1).copy(),
            "angle": th[:nf].reshape(-1).copy(),
            "radius": np.tile(s.radius, nf),
            "material": np.tile(s.mat.astype(np.int32), nf),
            "damage": damage[:nf].reshape(-1).copy(),
            "mass": np.tile(s.mass, nf),
        }
        self._pending.append(frame)
        self._pending_frames += nf
        self._pending_bytes += FRAME_BYTES * nf * n
        if (
            self._n_frames == 0
            or self._pending_frames >= FLUSH_FRAMES  # (the first at once)
            or self._pending_bytes >= FLUSH_BYTES
            or time.monotonic() - self._last_flush >= FLUSH_SECONDS
        ):
            self.flush()

    def flush(self) -> None:
        """Write the frames and series samples waiting, one append per dataset."""
        if self._pending:
            frames, ds = self._pending, self._ds
            # (a frame of a checkpoint written before batches of frames had no "rows")
            counts = np.concatenate([f.get("rows", np.array([len(f["id"])])) for f in frames])
            rows = np.cumsum(counts) + self._end
            for name in ("time", "step", "wall_angle", *_FRAME_FIELDS):
                self._append(ds[name], np.concatenate([f[name] for f in frames]))
            self._append(ds["offset"], rows.astype(np.int64))  # (last: a cut batch reads)
            self._end = int(rows[-1])
            self._n_frames += len(counts)
            self._pending, self._pending_bytes, self._pending_frames = [], 0, 0
        if self._buffer:
            self._flush_series()
        self.f.flush()
        self._last_flush = time.monotonic()

    def write_totals(self, sim: Engine) -> None:
        """Collision spectra, wear per segment and the plug-ins' results (the mill's
        description, the breakage events: their handles' ``write_results(file, sim)``)
        at the end of a run."""
        f = self.f
        for name in ("collisions", "wear", "mill", "breakage"):
            if name in f:
                del f[name]
        c = f.create_group("collisions")
        c["bin_edges_J"] = impact_bin_edges()
        c["particle_particle"] = sim.books.imp_hist[0]
        c["particle_wall"] = sim.books.imp_hist[1]
        w = f.create_group("wear")
        w["abrasive_J"] = sim.books.seg_wear[:, 0]
        w["impact_J"] = sim.books.seg_wear[:, 1]
        for handle in sim.plugins.values():
            if hasattr(handle, "write_results"):
                handle.write_results(f, sim)
        f.flush()

    def close(self) -> None:
        if self.f.id.valid:
            self.flush()
            self.f.close()
