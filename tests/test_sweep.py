"""``millsim sweep`` on a real Dask LocalCluster on loopback (issue 20)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pandas as pd
import pytest
import tomli_w
from conftest import strict_json

import millsim.sweep
from millsim import ScenarioError
from millsim.cli import main

EXAMPLES = Path(__file__).parent.parent / "examples"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MILLSIM_CACHE", str(tmp_path_factory.getbasetemp() / "millsim-cache"))


def write_sweep(tmp: Path, duration: float = 0.05, extra_cases=(), seeds=(1, 2)) -> Path:
    """The box example over two wall speeds × two restitutions × seeds, plus cases."""
    d = {
        "base": str(EXAMPLES / "box.toml"),
        "seeds": list(seeds),
        "set": {"simulation.duration": duration, "output.frame_interval": duration / 5},
        "grid": {"walls.0.angular_velocity": [0.5, 1.0], "materials.0.restitution": [0.3, 0.6]},
        "cases": [{"walls.0.angular_velocity": 2.0}, *extra_cases],
    }
    path = tmp / "sweep.toml"
    path.write_text(tomli_w.dumps(d))
    return path


def sweep_cli(*args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "millsim.cli", "sweep", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_a_grid_runs_and_its_table_has_one_row_per_case_with_its_parameters(tmp_path):
    bad = {"walls.0.angular_velocity": 1.5, "particles.0.velocity": [900.0, 0.0]}  # fails
    path = write_sweep(tmp_path, extra_cases=[bad])
    out = tmp_path / "out"
    proc = sweep_cli(path, "--out", out, "--workers", "2", "--quiet")
    assert proc.returncode == 0, proc.stderr
    table = millsim.sweep.load(out)
    assert len(table) == (4 + 2) * 2
    grid = table.iloc[:8]
    assert sorted(
        zip(
            grid["walls.0.angular_velocity"],
            grid["materials.0.restitution"],
            grid["seed"],
            strict=True,
        )
    ) == sorted((w, e, s) for w in (0.5, 1.0) for e in (0.3, 0.6) for s in (1, 2))
    assert table["case"].is_unique and list(table["index"]) == list(range(12))
    failed = table[table["walls.0.angular_velocity"] == 1.5]
    assert list(failed["status"]) == ["failed", "failed"]
    assert all("would press" in e for e in failed["error"])
    ok = table[table["walls.0.angular_velocity"] != 1.5]
    assert (ok["status"] == "ok").all() and ok["error"].isna().all()
    assert (ok["steps"] > 0).all() and (ok["wall_time_s"] > 0).all()
    csv = pd.read_csv(out / "sweep.csv")
    assert list(csv["case"]) == list(table["case"])
    for case in ok["case"]:  # each case a run folder as millsim run writes it
        d = out / "cases" / case
        assert (d / "results.h5").is_file() and (d / "scenario.toml").is_file()
        assert strict_json(d / "summary.json")["status"] == "ok"
    for case in failed["case"]:  # refused before it ran: its summary says why
        assert strict_json(out / "cases" / case / "summary.json")["status"] == "failed"
    assert not list((out / "cases").glob("*.part-*"))


def test_a_bad_case_is_refused_before_anything_runs(tmp_path, capsys):
    path = write_sweep(tmp_path, extra_cases=[{"materials.0.restitution": 1.5}])
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1, err
    assert err[0].startswith(
        "millsim: error: case 10 (materials.0.restitution = 1.5) "
        "materials[0].restitution = 1.5: must be"
    ), err[0]
    assert not out.exists()


@pytest.mark.parametrize(
    ("key", "words"),
    [("charge.3.count", r"has no \[\[charge\]\] entries"), ("particles.9.radius", "has 4 entries")],
)
def test_a_key_into_a_missing_list_entry_is_refused(key, words, tmp_path):
    path = write_sweep(tmp_path, extra_cases=[{key: 1}])
    with pytest.raises(ScenarioError, match=words):
        millsim.sweep.load_sweep(path)


def test_the_same_sweep_gives_the_same_table_on_one_or_two_workers(tmp_path):
    path = write_sweep(tmp_path)
    tables = []
    for n in (1, 2):
        tables.append(millsim.sweep.run_sweep(path, tmp_path / f"w{n}", workers=n, progress=False))
    timing = ["wall_time_s", "particle_steps_per_s"]
    pd.testing.assert_frame_equal(tables[0].drop(columns=timing), tables[1].drop(columns=timing))


def _wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_a_killed_sweep_rerun_runs_only_what_was_missing(tmp_path):
    """SIGKILL of the sweep's process after a few cases: rerun, the complete cases are
    not touched (their files keep their times), the rest run, and none looks complete
    that is not."""
    path = write_sweep(tmp_path, duration=0.4, seeds=(1,))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "millsim.cli",
            "sweep",
            str(path),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
        start_new_session=True,
    )
    try:
        _wait_for(
            lambda: len([p for p in (out / "cases").glob("case-*") if ".part-" not in p.name]) >= 2,
            120,
            "two complete cases",
        )
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        for d in (out / "cases").glob("case-*"):  # complete or a .part folder, nothing else
            assert ".part-" in d.name or strict_json(d / "summary.json")["status"] == "ok"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the cluster's workers, orphaned
        except ProcessLookupError:
            pass
    done = {
        d.name: (d / "summary.json").stat().st_mtime_ns
        for d in (out / "cases").glob("case-*")
        if ".part-" not in d.name
    }
    assert 2 <= len(done) < 5
    table = millsim.sweep.run_sweep(path, out, workers=1, progress=False)
    assert len(table) == 5 and (table["status"] == "ok").all()
    for name, mtime in done.items():
        assert (out / "cases" / name / "summary.json").stat().st_mtime_ns == mtime
    assert not [
        p for p in (out / "cases").iterdir() if ".part-" in p.name and (p / "summary.json").exists()
    ]


def test_a_worker_killed_mid_case_leaves_the_case_run_again_not_lost(tmp_path):
    """SIGKILL of the worker process running a case: Dask's nanny restarts the worker,
    the scheduler runs the case again, and the table is complete."""
    path = write_sweep(tmp_path, duration=0.6, seeds=(1,))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "millsim.cli",
            "sweep",
            str(path),
            "--out",
            str(out),
            "--workers",
            "2",
            "--quiet",
        ],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        pids: list[Path] = []
        _wait_for(
            lambda: pids.extend((out / "cases").glob("*.part-*/worker.pid")) or pids,
            120,
            "a case running",
        )
        victim = int(pids[0].read_text())
        os.kill(victim, signal.SIGKILL)
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    table = millsim.sweep.load(out)
    assert len(table) == 5 and (table["status"] == "ok").all(), table[["case", "status", "error"]]


def test_mill_cases_that_settle_alike_settle_once(tmp_path, monkeypatch):
    """Three speeds of one mill: one settled charge in the cache, used by every case."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("MILLSIM_CACHE", str(cache))
    base = {
        "simulation": {"duration": 0.2, "integrator": "velocity-verlet"},
        "materials": [
            {
                "name": "steel",
                "density": 7800.0,
                "youngs_modulus": 1e8,
                "poisson_ratio": 0.3,
                "restitution": 0.5,
                "sliding_friction": 0.3,
            }
        ],
        "mill": {
            "diameter": 0.3,
            "material": "steel",
            "speed_fraction": 0.5,
            "settle_time": 0.5,
            "lifters": {"count": 6, "height": 0.02, "width": 0.02},
        },
        "charge": [{"material": "steel", "fill_fraction": 0.2, "diameters": [0.02]}],
    }
    path = tmp_path / "mill_sweep.toml"
    path.write_text(tomli_w.dumps({"base": base, "grid": {"mill.speed_fraction": [0.5, 0.7, 0.9]}}))
    table = millsim.sweep.run_sweep(path, tmp_path / "out", workers=2, progress=False)
    assert (table["status"] == "ok").all()
    assert len(list(cache.glob("settled-*.npz"))) == 1
    paths = {
        strict_json(tmp_path / "out" / "cases" / c / "summary.json")["settled_charge"]
        for c in table["case"]
    }
    assert len(paths) == 1
    assert table["power_W"].is_monotonic_increasing
    for name in ("power.png", "angles.png", "regimes.png"):  # the figures of a mill sweep
        assert (tmp_path / "out" / name).stat().st_size > 10_000


def test_results_and_series_open_as_data_frames(tmp_path):
    path = write_sweep(tmp_path, seeds=(1,))
    millsim.sweep.run_sweep(path, tmp_path / "out", workers=1, progress=False)
    table = millsim.sweep.load(tmp_path / "out")
    res = millsim.results.load(tmp_path / "out" / "cases" / table["case"][0])
    frame = res.series_frame()
    assert isinstance(frame, pd.DataFrame) and "kinetic_energy_J" in frame
    assert frame.index.name == "time" and frame.index.is_monotonic_increasing
    with open(tmp_path / "out" / "sweep.toml", "rb") as fh:
        assert tomllib.load(fh)["grid"]


def test_a_sweep_whose_base_changed_runs_its_cases_anew(tmp_path):
    """Case names hash the whole scenario: an edited base is not taken for done."""
    base = tmp_path / "base.toml"
    with open(EXAMPLES / "box.toml", "rb") as fh:
        d = tomllib.load(fh)
    base.write_text(tomli_w.dumps(d))
    path = tmp_path / "sweep.toml"
    path.write_text(
        tomli_w.dumps(
            {
                "base": "base.toml",
                "set": {"simulation.duration": 0.02},
                "grid": {"walls.0.angular_velocity": [0.5, 1.0]},
            }
        )
    )
    first = millsim.sweep.run_sweep(path, tmp_path / "out", workers=1, progress=False)
    d["materials"][0]["restitution"] = 0.7
    base.write_text(tomli_w.dumps(d))
    again = millsim.sweep.run_sweep(path, tmp_path / "out", workers=1, progress=False)
    assert set(first["case"]).isdisjoint(again["case"]) and (again["status"] == "ok").all()


def test_an_unreachable_scheduler_is_refused_in_one_line(tmp_path, capsys):
    path = write_sweep(tmp_path, seeds=(1,))
    rc = main(
        [
            "sweep",
            str(path),
            "--out",
            str(tmp_path / "out"),
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--quiet",
        ]
    )
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and "error" in ln]
    assert rc == 2 and len(err) == 1 and "--scheduler" in err[0], err


def test_the_example_sweeps_are_valid():
    """Every sweep in examples/sweeps expands and validates (the runs are too long here)."""
    paths = sorted((EXAMPLES / "sweeps").glob("*.toml"))
    assert paths
    for path in paths:
        assert millsim.sweep.load_sweep(path).cases


def test_a_sweep_runs_on_a_cluster_given_by_its_address(tmp_path):
    """--scheduler: the cases go to an existing cluster's workers (here a LocalCluster
    started beside the sweep, reached by its tcp:// address on loopback)."""
    from dask.distributed import LocalCluster

    path = write_sweep(tmp_path, seeds=(1,))
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        table = millsim.sweep.run_sweep(
            path, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False
        )
        assert len(cluster.scheduler.workers) == 1  # the cluster outlives the sweep
    assert len(table) == 5 and (table["status"] == "ok").all()
