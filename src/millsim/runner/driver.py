"""One run with its output: the engine's time loop driven in stretches, the series and
frames written as they come, checkpoints, the summary.

    summary = run(Simulation(Scenario.from_toml("examples/two_balls.toml")), out="results/tb")

The engine (``engine.simulation.Simulation``) advances and samples; this module owns
what a run writes: ``io.hdf5`` (results), ``io.checkpoint`` and the summary
(``runner.summary``).  A failed run raises ``SimulationError`` after writing what it has.
"""

from __future__ import annotations

import math
import time as _time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from millsim.engine.simulation import Simulation
from millsim.errors import ScenarioError, SimulationError
from millsim.io import checkpoint
from millsim.io.hdf5 import FRAME_BYTES, ResultsWriter, write_run_files
from millsim.io.jsonfile import write_json
from millsim.io.outdir import RunLock, check_free_space, check_out_dir, make_out_dir
from millsim.runner.summary import summary_of

# With checkpoint_interval = "auto" a checkpoint (an HDF5 file and an fsync, a few ms) is
# written at most once in this many seconds of wall time: a short run writes none.
CHECKPOINT_WALL_S = 60.0
# A run's time loop keeps its frames and returns to Python about every STRETCH_S of wall
# time (the results file's batches are written from there: the window a killed run
# loses is FLUSH_SECONDS plus this), with at most FRAMES_PER_CALL frames and about
# FRAME_BUFFER_BYTES of them (at least one) waiting in its buffer.
STRETCH_S = 0.5
FRAMES_PER_CALL = 256
FRAME_BUFFER_BYTES = 32 * 2**20


@dataclass
class _Output:
    """Where a run writes: its folder, results writer, identity and scenario digest."""

    out: Path
    writer: ResultsWriter
    run_id: str
    scenario_sha: str


def run(
    sim: Simulation,
    out: str | Path | None = None,
    duration: float | None = None,
    progress: Callable[[float, float, float], None] | None = None,
    resume: bool = False,
) -> dict:
    """Run ``sim`` for ``duration`` [s] (default: the scenario's), writing into ``out`` if
    given.

    Returns the summary (also written to ``out/summary.json``).  ``progress(t, t_end,
    steps_per_s)`` is called after every stretch of steps.  With ``out``, checkpoints
    are written to ``out/checkpoint.h5`` at ``[output] checkpoint_interval``;
    ``resume=True`` continues the run of ``out`` from its last checkpoint, giving
    the same results bit for bit as a run that never stopped.  The run holds
    ``out`` locked (``io.outdir.RunLock``) from before it writes there until it
    ends: a second run into the same folder is refused.
    """
    lock = RunLock(Path(out), "--resume" if resume else "out") if out is not None else None
    try:
        return _run(sim, out, duration, progress, resume, lock)
    finally:
        if lock is not None:
            lock.release()


def schedule(sim: Simulation, duration: float) -> tuple[int, int, int, int]:
    """Steps of the run and between series samples, frames and checkpoints."""
    out = sim.scenario.output
    total = max(1, math.ceil(duration / sim.dt - 1e-9))
    frame_dt = duration / 100.0 if out.frame_interval == "auto" else out.frame_interval
    series_dt = frame_dt / 10.0 if out.series_interval == "auto" else out.series_interval
    fsteps = max(1, round(frame_dt / sim.dt))
    ssteps = max(1, round(series_dt / sim.dt))
    ck = out.checkpoint_interval
    ck = max(frame_dt, duration / 10.0) if ck == "auto" else ck
    csteps = fsteps * max(1, round(ck / (fsteps * sim.dt)))  # at frames only
    return total, ssteps, fsteps, csteps


def check_output_size(sim: Simulation, out: Path, total: int, ssteps: int, fsteps: int) -> None:
    """Refuse a run whose frames and series would not fit on the disk under ``out``:
    a frame holds 84 B per particle (docs/file_formats.md), a series sample 8 B per
    observed quantity (~40)."""
    frames, samples = total / fsteps + 2, total / ssteps + 2
    need = frames * (84.0 * sim.n_particles + 40.0) + samples * 8.0 * 40
    key = (
        "output.frame_interval"
        if frames * 84 * sim.n_particles > samples * 320
        else "output.series_interval"
    )
    check_free_space(
        out,
        need,
        key,
        getattr(sim.scenario.output, key.split(".")[1]),
        f"{frames:.3g} frames and {samples:.3g} series samples",
    )


def _resume(sim: Simulation, out: Path, lock: RunLock) -> tuple[_Output, dict]:
    """Put the checkpoint of ``out`` into ``sim`` and reopen its results; returns the
    output and the checkpoint's bookkeeping (start, total, wall, counts, pending)."""
    if out.is_dir():
        lock.acquire()
    head = checkpoint.check_resumable(out)
    try:
        extra = checkpoint.restore(sim, out / checkpoint.NAME)
    except ValueError as exc:
        raise ScenarioError(
            "--resume",
            str(out),
            f"its {checkpoint.NAME} cannot be used: {exc}; rerun it from the start",
        ) from None
    writer = ResultsWriter.reopen(out / "results.h5", sim, extra["counts"])
    if "pending" in extra:  # what the checkpoint kept of the next batch
        writer.restore_pending(extra["pending"])
    sha = checkpoint.file_sha256(out / "scenario.toml")
    return _Output(out, writer, head.get("run_id", ""), sha), extra


def _open(sim: Simulation, out: Path, lock: RunLock, total: int, ssteps: int, fsteps: int):
    """Check ``out`` (free, room for the output, checkpointable observers), make it and
    write the run's files; returns the output."""
    check_out_dir(out, "out")
    check_output_size(sim, out, total, ssteps, fsteps)
    try:  # (an observer of the user's whose state a checkpoint cannot hold)
        checkpoint.check_plain(sim.observers)
    except TypeError as exc:
        raise ScenarioError(
            "observers",
            [type(o).__name__ for o in sim.observers],
            f"{exc}: give the observer numbers, strings, arrays, "
            "lists and dicts only, or run without out",
        ) from None
    make_out_dir(out, "out")
    lock.acquire()
    run_id = uuid.uuid4().hex
    sha = write_run_files(out, sim, run_id)
    writer = ResultsWriter(out / "results.h5", sim, run_id)
    for stale in (out / checkpoint.NAME, out / checkpoint.OLD_NAME):
        if stale.exists():
            stale.unlink()
    return _Output(out, writer, run_id, sha)


def _run(
    sim: Simulation,
    out: str | Path | None,
    duration: float | None,
    progress: Callable[[float, float, float], None] | None,
    resume: bool,
    lock: RunLock | None,
) -> dict:
    duration = sim.scenario.simulation.duration if duration is None else duration
    total, ssteps, fsteps, csteps = schedule(sim, duration)
    output: _Output | None = None
    wall_before = 0.0
    start = sim.state.step
    if resume:
        if out is None:
            raise ScenarioError("resume", None, "resuming needs the run directory (out)")
        output, extra = _resume(sim, Path(out), lock)
        start, total, wall_before = extra["start"], extra["total"], extra["wall"]
    else:
        sim.start()  # a scene that fails at once fails before anything is written
        if out is not None:
            output = _open(sim, Path(out), lock, total, ssteps, fsteps)
    writer = output.writer if output is not None else None
    t_wall = _time.perf_counter()
    end = start + total
    status, error = "ok", None
    values: dict[str, float] = {}  # (the last sample's, kept by the loop as it goes)
    try:
        steps = (start, end, ssteps, fsteps, csteps)
        _loop(sim, output, steps, resume, wall_before, progress, values)
    except SimulationError as exc:
        status, error = "failed", str(exc)
        values = sim.sample()
        if writer is not None:
            writer.write_series(values)
            writer.write_frame(sim)
    except KeyboardInterrupt:
        status, error = "interrupted", "interrupted; resume with millsim run --resume DIR"
        raise
    finally:
        if writer is not None:
            writer.write_totals(sim)
            writer.close()
        if status == "interrupted" and out is not None:
            summary = summary_of(sim, status, error, values, start, wall_before, t_wall)
            write_json(Path(out) / "summary.json", summary)
    summary = summary_of(sim, status, error, values, start, wall_before, t_wall)
    if out is not None:
        write_json(Path(out) / "summary.json", summary)
    if error is not None:
        raise SimulationError(error)
    return summary


def _loop(
    sim: Simulation,
    output: _Output | None,
    steps: tuple[int, int, int, int, int],
    resume: bool,
    wall_before: float,
    progress: Callable[[float, float, float], None] | None,
    values: dict[str, float],
) -> None:
    """The time loop from ``start`` to ``end`` (``steps``: start, end and the steps
    between samples, frames and checkpoints), writing to ``output``; ``values`` holds
    the last sample's values as it goes."""
    start, end, ssteps, fsteps, csteps = steps
    writer = output.writer if output is not None else None
    t_wall = _time.perf_counter()
    step_in = sim.state.step
    skip = resume  # the checkpoint's own step was sampled and written before it
    # observers that all read rows are sampled inside the compiled loop; frames are
    # always kept there: the loop returns to Python for checkpoints, for samples of
    # other observers and about every STRETCH_S of wall time
    inloop = bool(sim.observers) and all(hasattr(o, "from_rows") for o in sim.observers)
    ck_auto = sim.scenario.output.checkpoint_interval == "auto"
    last_ck = t_wall
    frames_per_call = 1  # (until the speed is known)
    while True:
        k = sim.state.step - start
        if not skip:
            if (k == 0 or not inloop) and (k % ssteps == 0 or sim.state.step == end):
                _replace(values, sim.sample())  # observers sample with or without output
                if writer is not None:
                    writer.write_series(values)
            if writer is not None and k == 0:
                writer.write_frame(sim)  # (the loop keeps the later ones)
            now = _time.perf_counter()
            if (
                output is not None
                and k % csteps == 0
                and sim.state.step < end
                and (not ck_auto or now - last_ck >= CHECKPOINT_WALL_S)
            ):
                last_ck = now
                bookkeeping = {
                    "start": start,
                    "total": end - start,
                    "wall": wall_before + now - t_wall,
                    "counts": output.writer.counts(),
                    "pending": output.writer.pending(),
                }
                checkpoint.save(
                    sim,
                    output.out / checkpoint.NAME,
                    bookkeeping,
                    output.scenario_sha,
                    output.run_id,
                )
        skip = False
        if sim.state.step >= end:
            return
        # to the next checkpoint step, at most frames_per_call frames on (and,
        # with observers that sample in Python, to the next sample)
        nxt = min(
            end,
            start + (k // csteps + 1) * csteps,
            start + (k // fsteps + frames_per_call) * fsteps,
        )
        if not inloop:
            nxt = min(nxt, start + (k // ssteps + 1) * ssteps)
        t0, s0 = _time.perf_counter(), sim.state.step
        last = sim.advance_recorded(
            nxt,
            start,
            end,
            ssteps if inloop else 0,
            fsteps if writer is not None else 0,
            writer.write_frames if writer is not None else None,
            writer.write_columns if writer is not None else None,
        )
        if last is not None:
            _replace(values, last)
        rate = (sim.state.step - s0) / max(_time.perf_counter() - t0, 1e-9)
        room = FRAME_BUFFER_BYTES // max(FRAME_BYTES * sim.n_particles, 1)
        frames_per_call = max(1, min(FRAMES_PER_CALL, room, int(STRETCH_S * rate / fsteps)))
        if progress is not None:
            el = _time.perf_counter() - t_wall
            progress(sim.time, end * sim.dt, (sim.state.step - step_in) / max(el, 1e-9))


def _replace(values: dict, new: dict) -> None:
    values.clear()
    values.update(new)
