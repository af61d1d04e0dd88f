"""Hardening, round 2: run folders that cannot be mixed, damaged checkpoints, sweeps'
failures, honest plots and summaries.  Each test failed before its fix."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomli_w
from helpers import assert_refused as refused
from helpers import box_example, cli
from test_bad_inputs import small_mill as bad_inputs_mill

from millsim.cli import main
from millsim.io import checkpoint
from millsim.runner import run_simulation

EXAMPLES = Path(__file__).parent.parent / "examples"


pytestmark = pytest.mark.usefixtures("millsim_cache")


def box(duration: float = 0.05) -> dict:
    return box_example(duration, checkpoints=True)


def write(path: Path, d: dict) -> Path:
    path.write_text(tomli_w.dumps(d))
    return path


def files_of(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def small_mill(duration: float = 0.1) -> dict:
    """A 0.3 m mill with 6 lifters and ~25 balls (its observers have state to damage),
    with four frames and four checkpoints."""
    d = bad_inputs_mill()
    d["simulation"]["duration"] = duration
    d["mill"].update(ramp_time=0.05, settle_time=0.3)
    d["output"] = {"frame_interval": duration / 4, "checkpoint_interval": duration / 4}
    return d


def interrupted(out: Path) -> Path:
    summary = json.loads((out / "summary.json").read_text())
    summary["status"] = "interrupted"
    (out / "summary.json").write_text(json.dumps(summary))
    return out


@pytest.fixture(scope="module")
def stopped_mill(tmp_path_factory):
    """A small mill run with checkpoints, marked interrupted: resumable."""
    base = tmp_path_factory.mktemp("stopped_mill")
    out = base / "run"
    scn = write(base / "mill.toml", small_mill())
    assert main(["run", str(scn), "--out", str(out), "--quiet"]) == 0
    return interrupted(out)


@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    """A box run with checkpoints whose summary says it was interrupted: resumable."""
    base = tmp_path_factory.mktemp("stopped")
    out = base / "run"
    assert main(["run", str(write(base / "box.toml", box())), "--out", str(out), "--quiet"]) == 0
    return interrupted(out)


def copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# ------------------------------------------------------------------ 2: damaged checkpoints
MILL_OBS = "observers/2"  # (the MillObserver of a mill run)


def damage(ck: Path, kind: str, keep_digest: bool) -> None:
    """Damage checkpoint.h5 one way, its header left intact."""
    if kind == "zeros in the middle":
        data = bytearray(ck.read_bytes())
        n = min(64 * 1024, len(data) // 2)
        mid = len(data) // 2 - n // 2
        data[mid : mid + n] = bytes(n)
        ck.write_bytes(bytes(data))
        return
    if kind == "header only":
        with h5py.File(ck, "r") as f:
            attrs = dict(f.attrs)
        ck.unlink()
        with h5py.File(ck, "w") as f:
            f.attrs.update(attrs)
        return
    with h5py.File(ck, "a") as f:
        if kind == "missing dataset":
            del f["state/v"]
        elif kind == "unequal lengths":
            v = f["state/v"][()]
            del f["state/v"]
            f["state/v"] = v[:-1]
        elif kind == "observer entry renamed":
            f.move(f"{MILL_OBS}/prev_t", f"{MILL_OBS}/previous_t")
        elif kind == "observer entry of the wrong kind":
            del f[f"{MILL_OBS}/occ"]
            g = f[MILL_OBS].create_group("occ")
            g.attrs.update({"kind": "scalar", "type": "str", "value": "nonsense"})
        elif kind == "observer of another class":
            f[MILL_OBS].attrs["class"] = "ContactObserver"
        elif kind == "one number changed":
            x = f["state/x"]
            x[0, 0] = x[0, 0] + 1e-3
        if not keep_digest:
            del f.attrs[checkpoint.DIGEST]


DAMAGE = [
    "zeros in the middle",
    "header only",
    "missing dataset",
    "unequal lengths",
    "observer entry renamed",
    "observer entry of the wrong kind",
    "observer of another class",
    "one number changed",
]


@pytest.mark.parametrize("keep_digest", [True, False], ids=["with digest", "without"])
@pytest.mark.parametrize("kind", DAMAGE)
def test_a_damaged_checkpoint_is_refused_in_one_line(
    kind, keep_digest, stopped_mill, tmp_path, capsys
):
    if not keep_digest and kind in ("zeros in the middle", "header only", "one number changed"):
        pytest.skip("damage of the file itself, not of one entry")
    run = copy(stopped_mill, tmp_path / "run")
    with h5py.File(run / checkpoint.NAME, "r") as f:
        assert f[MILL_OBS].attrs["class"] == "MillObserver"
    damage(run / checkpoint.NAME, kind, keep_digest)
    if kind != "zeros in the middle":
        assert checkpoint.header_of(run / checkpoint.NAME) is not None  # (header intact)
    before = files_of(run)
    rc, err = cli(capsys, "run", "--resume", run, "--quiet")
    refused(rc, err, "--resume", "rerun it from the start")
    assert files_of(run) == before  # nothing written


def test_the_digest_covers_every_entry(stopped, tmp_path):
    """Without its digest, one changed number is taken (a file of an earlier version):
    that is what the digest is for; with it, the same change is named."""
    run = copy(stopped, tmp_path / "run")
    with h5py.File(run / checkpoint.NAME, "r") as f:
        assert f.attrs[checkpoint.DIGEST] == checkpoint.content_digest(f)
    damage(run / checkpoint.NAME, "one number changed", keep_digest=True)
    with pytest.raises(ValueError, match="does not match its digest"):
        checkpoint.read(run / checkpoint.NAME)
    with h5py.File(run / checkpoint.NAME, "a") as f:
        del f.attrs[checkpoint.DIGEST]
    checkpoint.read(run / checkpoint.NAME)


def test_a_checkpoint_of_another_run_is_named_as_such(stopped, tmp_path, capsys):
    """A checkpoint copied in from another run of the same scenario is not "an edited
    scenario.toml": the run ids differ."""
    other = tmp_path / "other"
    rc, _ = cli(capsys, "run", stopped / "scenario.toml", "--out", other, "--quiet")
    assert rc == 0
    run = copy(stopped, tmp_path / "run")
    shutil.copy(other / checkpoint.NAME, run / checkpoint.NAME)
    rc, err = cli(capsys, "run", "--resume", run, "--quiet")
    refused(rc, err, "--resume", "of another run")
    assert "edited" not in err[0]


def test_a_resumed_run_names_the_checkpoints_particles_and_time(stopped, tmp_path, capsys):
    run = copy(stopped, tmp_path / "run")
    head = checkpoint.header_of(run / checkpoint.NAME)
    assert head["particles"] == 4 and head["time"] > 0
    rc, err = cli(capsys, "run", "--resume", run, "--quiet")
    assert rc == 0, err
    assert f"resuming at t = {head['time']:.4g} s with 4 particles" in err[0], err


# ------------------------------------------------------------------ 3, 7: readers' messages
def test_a_truncated_results_file_is_named_truncated_not_locked(stopped, tmp_path, capsys):
    run = copy(stopped, tmp_path / "run")
    with open(run / "results.h5", "r+b") as fh:
        fh.truncate(100000)
    for command in (
        ["plot"],
        ["export-vtk", "--quiet"],
        ["report", "--no-animation"],
        ["animate", "--quiet"],
        ["run", "--resume"],
    ):
        rc, err = cli(capsys, *command, run)
        assert rc == 2 and len(err) == 1, (command, err)
        assert "truncated" in err[0] and "locked" not in err[0], (command, err)


# ------------------------------------------------------------------ 1: one run, one folder
def test_a_second_run_into_a_running_folder_is_refused(tmp_path, capsys):
    """Two real processes: while the first runs into D, a second ``run --out D`` and a
    ``--resume D`` are refused naming the holder and D's files stay the first run's;
    once the first is killed the folder is free."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from millsim.io.outdir import LOCK_NAME

    d = box(30.0)
    d["output"]["checkpoint_interval"] = 0.05
    first = write(tmp_path / "first.toml", d)
    second = write(tmp_path / "second.toml", box(0.02))
    out = tmp_path / "D"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "millsim", "run", str(first), "--out", str(out), "--quiet"],
        env=env,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                if (
                    json.loads((out / LOCK_NAME).read_text())["pid"] == proc.pid
                    and (out / "results.h5").exists()
                ):  # (locked, then written)
                    break
            except (OSError, ValueError, KeyError):
                pass
            assert proc.poll() is None, "the first run ended early"
            time.sleep(0.1)
        else:
            pytest.fail("the first run never locked its folder")
        scenario_before = (out / "scenario.toml").read_bytes()
        rc, err = cli(capsys, "run", second, "--out", out, "--quiet")
        refused(rc, err, "--out", "in use by another run", f"process {proc.pid}", str(out))
        rc, err = cli(capsys, "run", "--resume", out, "--quiet")
        refused(rc, err, "--resume", "in use by another run", f"process {proc.pid}")
        assert (out / "scenario.toml").read_bytes() == scenario_before
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    rc, err = cli(capsys, "run", second, "--out", out, "--quiet")  # a dead holder holds nothing
    assert rc == 0, err
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


def test_the_lock_is_held_for_the_runs_life_in_one_process_too(tmp_path):
    """The Python API: a folder held by a RunLock refuses a run into it (the same
    process), and is free once the lock is released."""
    from millsim import Scenario, Simulation
    from millsim.errors import ScenarioError
    from millsim.io.outdir import RunLock

    out = tmp_path / "D"
    out.mkdir()
    scn = Scenario.from_dict(box(0.01))
    with RunLock(out, "out"):
        with pytest.raises(ScenarioError, match="in use by another run"):
            run_simulation(Simulation(scn), out=out)
        assert not (out / "results.h5").exists()
    assert run_simulation(Simulation(scn), out=out)["status"] == "ok"


# ------------------------------------------------------------------ 4: sweeps
def mill_sweep(tmp: Path, grid: dict, count: bool = False, **top) -> Path:
    base = small_mill(0.05)
    base["output"] = {"frame_interval": 0.025}
    if count:  # (the charge by count instead of fill)
        base["charge"][0] = {"material": "steel", "count": 10, "diameters": [0.02]}
    path = tmp / "sweep.toml"
    path.write_text(tomli_w.dumps({"base": base, "grid": grid, **top}))
    return path


def test_a_case_whose_charge_cannot_be_made_fails_with_its_reason_once(tmp_path, capsys):
    """A charge that does not fit is refused by ``millsim run`` (exit 2); in a sweep the
    case is ``failed`` with the same reason (not a lost task, ``error``), the sweep
    exits 0 and a rerun does not try it again."""
    import millsim.sweep

    path = mill_sweep(tmp_path, {"charge.0.count": [10, 400]}, count=True)
    out = tmp_path / "out"
    rc, err = cli(capsys, "sweep", path, "--out", out, "--workers", "1", "--quiet")
    assert rc == 0, err
    table = millsim.sweep.load(out).set_index("charge.0.count")
    assert table.loc[10, "status"] == "ok"
    assert table.loc[400, "status"] == "failed"
    assert "does not fit in the mill" in table.loc[400, "error"]
    failed = out / "cases" / table.loc[400, "case"] / "summary.json"
    stamp = failed.stat().st_mtime_ns
    rc, err = cli(capsys, "sweep", path, "--out", out, "--workers", "1", "--quiet")
    assert rc == 0, err
    assert failed.stat().st_mtime_ns == stamp  # not run again


@pytest.mark.parametrize(
    "address, words",
    [
        ("not-a-url", "is not a scheduler's address"),
        ("http://127.0.0.1:8786", "is not a scheduler's address"),
        ("tcp://127.0.0.1:1", "no Dask scheduler answers there"),
    ],
)
def test_a_bad_scheduler_is_refused_at_once_before_anything_is_written(
    address, words, tmp_path, capsys
):
    import time

    path = mill_sweep(tmp_path, {"mill.speed_fraction": [0.5]})
    out = tmp_path / "out"
    t0 = time.monotonic()
    rc, err = cli(capsys, "sweep", path, "--out", out, "--scheduler", address, "--quiet")
    refused(rc, [e for e in err if "error" in e], "--scheduler", words)
    assert time.monotonic() - t0 < 5
    assert not out.exists()


def test_workers_beyond_the_cores_are_capped_with_a_warning(capsys):
    import os

    from millsim.errors import ScenarioError
    from millsim.sweep.runner import check_workers

    cores = os.cpu_count() or 1
    assert check_workers(1000, None) == cores
    assert "--workers = 1000 is more than the" in capsys.readouterr().err
    assert check_workers(1, None) == 1 and check_workers(None, None) is None
    with pytest.raises(ScenarioError, match="a --scheduler's has its own"):
        check_workers(2, "tcp://127.0.0.1:8786")


@pytest.mark.parametrize("where", ["set", "grid", "cases"])
def test_a_case_seed_beside_the_sweeps_seeds_is_refused(where, tmp_path):
    from millsim.errors import ScenarioError
    from millsim.sweep import load_sweep

    top = {"seeds": [1, 2], "grid": {"mill.speed_fraction": [0.5, 0.6]}}
    if where == "set":
        top["set"] = {"simulation.seed": 7}
    elif where == "grid":
        top["grid"]["simulation.seed"] = [7, 8]
    else:
        top["cases"] = [{"mill.speed_fraction": 0.7, "simulation.seed": 7}]
    grid = top.pop("grid")
    with pytest.raises(ScenarioError, match="is set by the sweep's seeds"):
        load_sweep(mill_sweep(tmp_path, grid, **top))
    top.pop("seeds")  # without seeds, a case's own seed is the case's
    assert load_sweep(mill_sweep(tmp_path, grid, **top)).cases


def test_one_value_given_as_int_and_float_is_one_case(tmp_path):
    from millsim.errors import ScenarioError
    from millsim.sweep import load_sweep

    with pytest.raises(ScenarioError, match="one value twice"):
        load_sweep(mill_sweep(tmp_path, {"mill.speed_fraction": [1, 1.0]}))
    with pytest.raises(ScenarioError, match="is the same scenario as case 0"):
        load_sweep(
            mill_sweep(tmp_path, {"mill.speed_fraction": [1]}, cases=[{"mill.speed_fraction": 1.0}])
        )


# ------------------------------------------------------------------ 5: colours by material
def test_material_colours_are_by_name_the_same_in_every_frame(stopped, tmp_path, capsys):
    """Once one material is gone from a frame the others keep their colours (the old
    colouring by each frame's own sorted set turned the steel balls another colour
    when the ore had become fines), and the figure carries a legend of names."""
    import dataclasses

    import matplotlib.pyplot as plt

    import millsim.results
    from millsim.viz.plot import draw_frame, material_colors

    res = millsim.results.load(stopped)
    fr = res.frames[-1]
    mixed = dataclasses.replace(
        fr, materials=np.array(["liner"] + ["steel"] * (len(fr.ids) - 1), dtype=object)
    )
    only = dataclasses.replace(fr, materials=np.array(["steel"] * len(fr.ids), dtype=object))
    steel = []
    for frame in (mixed, only):
        fig, ax = plt.subplots()
        coll = draw_frame(ax, res, frame, "material")
        steel.append(tuple(coll.get_facecolors()[-1]))
        plt.close(fig)
    assert steel[0] == steel[1] == tuple(material_colors(res)["steel"])
    assert material_colors(res)["steel"] != material_colors(res)["liner"]
    rc, err = cli(capsys, "plot", stopped, "--color", "material", "--out", tmp_path / "m.png")
    assert rc == 0, err
    rc, err = cli(
        capsys,
        "animate",
        stopped,
        "--color",
        "material",
        "--out",
        tmp_path / "m.gif",
        "--quiet",
        "--size",
        "120",
    )
    assert rc == 0 and (tmp_path / "m.gif").stat().st_size > 0, err


def test_the_snapshot_by_material_has_a_legend_of_names(stopped, tmp_path, monkeypatch):
    import matplotlib.figure

    from millsim.viz.plot import snapshot

    seen = {}
    real = matplotlib.figure.Figure.savefig

    def spy(fig, *a, **kw):
        seen["legend"] = [
            t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()
        ]
        seen["axes"] = len(fig.axes)
        return real(fig, *a, **kw)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    snapshot(stopped, tmp_path / "s.png", color_by="material")
    assert seen["legend"] == ["steel"] and seen["axes"] == 1  # names, no numeric colour bar


# ------------------------------------------------------------------ 6: silent nonsense
def emptied_mill() -> dict:
    """A mill of ore only, every daughter below min_size: the first breakage of each
    ball sends all of it to the fines, and the mill is soon empty."""
    d = small_mill(0.3)
    d["materials"].append(
        {
            "name": "ore",
            "density": 2700.0,
            "youngs_modulus": 1e8,
            "poisson_ratio": 0.25,
            "restitution": 0.3,
            "sliding_friction": 0.3,
            "breakage": {"min_energy": 0.0, "selection": 1e6, "min_size": 0.019},
        }
    )
    d["charge"] = [{"material": "ore", "fill_fraction": 0.2, "diameters": [0.02]}]
    d["output"] = {"frame_interval": 0.05}
    return d


def test_an_emptied_mill_has_no_regime_shoulder_or_toe_and_says_why(tmp_path, capsys):
    import warnings

    out = tmp_path / "E"
    rc, err = cli(
        capsys, "run", write(tmp_path / "e.toml", emptied_mill()), "--out", out, "--quiet"
    )
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["n_particles"] == 0 and s["fines_mass_kg"] > 0
    for key in ("regime", "shoulder_angle_deg", "toe_angle_deg", "top_to_bottom_occupancy"):
        assert s[key] is None, key
        assert "the mill is empty" in s["undefined"][key], (key, s["undefined"][key])
        assert "centrifuging" not in s["undefined"][key]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (a NumPy RuntimeWarning leaked from the report)
        rc, err = cli(capsys, "report", out, "--no-animation")
    assert rc == 0 and not err, err


def test_tavares_refuses_the_keys_it_does_not_use():
    from test_breakage import TAVARES as tavares

    from millsim import Scenario
    from millsim.errors import ScenarioError

    def scene(**extra) -> dict:
        return {
            "materials": [
                {
                    "name": "ore",
                    "density": 2700.0,
                    "youngs_modulus": 5e7,
                    "poisson_ratio": 0.25,
                    "restitution": 0.3,
                    "breakage": {**tavares, **extra},
                }
            ],
            "particles": [{"material": "ore", "radius": 0.01, "position": [0.0, 0.0]}],
        }

    Scenario.from_dict(scene())
    for key, value in (("split", "random"), ("inherit_damage", True)):
        with pytest.raises(
            ScenarioError, match=f"breakage.{key} = .*is not used by model 'tavares'"
        ):
            Scenario.from_dict(scene(**{key: value}))


@pytest.mark.parametrize(
    "entry, key",
    [
        ({"fill_fraction": 1e-6}, "charge[0].fill_fraction"),
        ({"mass": 1e-9}, "charge[0].mass"),
        ({"mass": 0.003}, "charge[0].mass"),  # (a quarter of one 20 mm ball)
    ],
)
def test_a_charge_of_less_than_half_a_particle_is_refused(entry, key, tmp_path, capsys):
    d = small_mill()
    d["charge"] = [{"material": "steel", "diameters": [0.02], **entry}]
    out = tmp_path / "out"
    rc, err = cli(capsys, "run", write(tmp_path / "s.toml", d), "--out", out, "--quiet")
    refused(rc, err, key, "particles of the entry's mean size", "one particle needs")
    assert not out.exists()
    d["charge"] = [{"material": "steel", "diameters": [0.02], "count": 1}]  # (one, asked for)
    from millsim import Scenario

    Scenario.from_dict(d)


# ------------------------------------------------------------------ 7: messages
def test_resume_beside_a_scenario_speaks_plainly(stopped, tmp_path, capsys):
    run = copy(stopped, tmp_path / "run")
    rc, err = cli(capsys, "run", EXAMPLES / "box.toml", "--resume", run, "--quiet")
    refused(rc, err, "--resume", "do not give a scenario file with it")
    assert "give no a" not in err[0]


def test_readers_refuse_with_exit_2_like_the_rest_of_the_cli(tmp_path, capsys):
    for command in (["plot"], ["report"], ["export-vtk"], ["animate"]):
        rc, err = cli(capsys, *command, tmp_path / "nowhere")
        assert rc == 2 and len(err) == 1 and err[0].startswith("millsim: error: "), err


def test_a_speed_scan_holds_its_folder_too(tmp_path, capsys):
    """``regimes`` and ``scan`` write their table beside the speeds' runs: a second one
    into a folder held by a run is refused before it builds anything."""
    from millsim.io.outdir import RunLock

    out = tmp_path / "scan"
    out.mkdir()
    scn = write(tmp_path / "mill.toml", small_mill())
    with RunLock(out, "--out"):
        for command in ("regimes", "scan"):
            rc, err = cli(capsys, command, scn, "--speeds", "0.5", "--out", out, "--quiet")
            refused(rc, err, "--out", "in use by another run")
    assert sorted(p.name for p in out.iterdir()) == [".millsim.lock"]
