"""Checkpoints: a run stopped and resumed equals, bit for bit, the run never stopped."""

import subprocess
import sys

import h5py
import numpy as np
import pytest
from helpers import INTEGRATORS

import millsim
from millsim import Material, Scenario, Simulation, SimulationSettings
from millsim.runner import run_simulation
from millsim.scenario.mill import Charge, Lifters, MillSpec


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MILLSIM_CACHE", str(tmp_path_factory.getbasetemp() / "millsim-cache"))


def small_mill(integrator):
    scn = Scenario(
        materials=[Material("steel", 7800.0, 1e8, 0.3, 0.5, 0.3, 5e-4)],
        simulation=SimulationSettings(duration=0.6, integrator=integrator),
        mill=MillSpec(
            0.3,
            "steel",
            0.8,
            ramp_time=0.1,
            lifters=Lifters(count=6, height=0.02, width=0.02, face_angle=5.0),
        ),
        charge=[Charge("steel", fill_fraction=0.2, diameters=[0.02])],
    )
    scn.output.frame_interval = 0.05
    scn.output.checkpoint_interval = 0.2
    return scn


def read_frames(path):
    with h5py.File(path) as f:
        return {k: f["frames"][k][:] for k in f["frames"]}, {
            k: f["series"][k][:] for k in f["series"]
        }


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_stopped_and_resumed_run_is_identical(tmp_path, integrator):
    full = Simulation(small_mill(integrator))
    s_full = run_simulation(full, out=tmp_path / "full")

    def stop(t, t_end, rate):
        if t > 0.45:
            raise KeyboardInterrupt

    part = Simulation(small_mill(integrator))
    with pytest.raises(KeyboardInterrupt):
        run_simulation(part, out=tmp_path / "part", progress=stop)
    # the interrupted run left a readable file and a valid checkpoint
    assert len(millsim.results.load(tmp_path / "part").frames) >= 9
    assert millsim.results.load(tmp_path / "part").summary["status"] == "interrupted"
    again = Simulation(Scenario.from_toml(tmp_path / "part" / "scenario.toml"))
    s_part = run_simulation(again, out=tmp_path / "part", resume=True)
    assert again.state.step == full.state.step
    for k in ("x", "v", "a", "w", "th"):
        assert np.array_equal(getattr(again.state, k), getattr(full.state, k)), k
    fa, sa = read_frames(tmp_path / "full" / "results.h5")
    fb, sb = read_frames(tmp_path / "part" / "results.h5")
    assert fa.keys() == fb.keys() and sa.keys() == sb.keys()
    for k in fa:
        assert np.array_equal(fa[k], fb[k]), k
    for k in sa:
        assert np.array_equal(sa[k], sb[k]), k
    for k, v in s_full.items():
        if k not in ("wall_time_s", "particle_steps_per_s", "steps"):
            assert s_part[k] == v or (v != v and s_part[k] != s_part[k]), k


def test_cli_resume(tmp_path):
    scn = small_mill("velocity-verlet")
    from tomli_w import dumps

    path = tmp_path / "mill.toml"
    path.write_text(dumps(scn.to_dict()))
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "millsim.cli", "run", str(path), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "checkpoint.h5").exists()
    proc = subprocess.run(
        [sys.executable, "-m", "millsim.cli", "run", "--resume", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr  # resuming a finished run changes nothing
    assert millsim.results.load(out).summary["status"] == "ok"
    # a checkpoint of another format: one clear message, exit 2, nothing touched
    import h5py

    with h5py.File(out / "checkpoint.h5", "a") as f:
        f.attrs["format"] = "millsim-checkpoint-1"
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    proc = subprocess.run(
        [sys.executable, "-m", "millsim.cli", "run", "--resume", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "millsim-checkpoint-1" in proc.stderr and "rerun it from the start" in proc.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_killed_run_is_readable_and_resumes_to_the_same_result(tmp_path):
    """SIGKILL in the middle of a run: the results file reads, --resume finishes the run
    and gives the summary of a run that was never killed.  With a cold Numba cache (as
    on CI) the reference run uses freshly compiled kernels and the resumed one those
    loaded from the cache: this also checks that both compute alike, bit for bit
    (config.jit_update)."""
    import os
    import signal
    import time

    from tomli_w import dumps

    scn = small_mill("velocity-verlet")
    scn.simulation.duration = 1.5
    scn.output.checkpoint_interval = 0.1
    path = tmp_path / "mill.toml"
    path.write_text(dumps(scn.to_dict()))
    ref = run_simulation(Simulation(Scenario.from_toml(path)), out=tmp_path / "ref")
    out = tmp_path / "killed"
    env = {**os.environ, "MILLSIM_CACHE": os.environ["MILLSIM_CACHE"]}
    proc = subprocess.Popen(
        [sys.executable, "-m", "millsim.cli", "run", str(path), "--out", str(out), "--quiet"],
        env=env,
    )
    ck = out / "checkpoint.h5"
    deadline = time.time() + 120
    first = None
    while time.time() < deadline and proc.poll() is None:  # wait for the third checkpoint
        if ck.exists():
            m = ck.stat().st_mtime_ns
            first = first or [m]
            if m not in first:
                first.append(m)
            if len(first) >= 3:
                break
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    res = millsim.results.load(out)  # readable after the kill
    assert 0 < len(res.frames) < 31 and res.summary == {}
    again = subprocess.run(
        [sys.executable, "-m", "millsim.cli", "run", "--resume", str(out), "--quiet"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert again.returncode == 0, again.stderr
    s = millsim.results.load(out).summary
    for k in (
        "torque_Nm",
        "power_W",
        "toe_angle_deg",
        "energy_balance_error",
        "time_s",
        "collisions_particle_particle",
    ):
        assert s[k] == ref[k] or (s[k] != s[k] and ref[k] != ref[k]), k


def test_checkpoint_restores_a_changed_set_and_its_accumulators(tmp_path):
    """A run whose set changed (a particle removed, one appended, reordered) and that
    tracks its contacts resumes from a checkpoint bit for bit, ids and damage too."""
    from millsim.io import checkpoint

    def change(sim):
        sim.remove_particles(sim.state.ids == 5)
        sim.append_particles(sim.model.material_names[0], [[0.0, 0.05]], 0.005)
        sim.reorder(np.arange(sim.n_particles)[::-1])

    full = Simulation(small_mill("newmark-iterative"))
    full.track_contacts = True
    full.advance(500)
    change(full)
    full.advance(500)
    path = tmp_path / "checkpoint.h5"
    checkpoint.save(full, path, {"start": 0, "nested": {"a": [1.0, 2.0], "b": None}})
    again = Simulation(small_mill("newmark-iterative"))
    again.track_contacts = True
    extra = checkpoint.restore(again, path)
    assert extra == {"start": 0, "nested": {"a": [1.0, 2.0], "b": None}}
    full.advance(1000)
    again.advance(1000)
    for k in ("ids", "x", "v", "w", "damage"):
        assert np.array_equal(getattr(again.state, k), getattr(full.state, k)), k
    assert again.state.next_id == full.state.next_id and full.state.damage.sum() > 0
    assert again.removed_energy == full.removed_energy != 0.0
    for k in ("imp_hist", "seg_wear", "acc"):
        assert np.array_equal(getattr(again.books, k), getattr(full.books, k)), k
