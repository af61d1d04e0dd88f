"""Runs, results files, failures, reproducibility and the overflow path."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers import INTEGRATORS, box, scenario, steel

import millsim
import millsim.engine.integrators as integ
from millsim import Particle, Scenario, Simulation, SimulationError
from millsim.engine.scene import ContactLists
from millsim.runner import run_simulation

EXAMPLES = Path(__file__).parent.parent / "examples"
SUMMARY_KEYS = {
    "dt",
    "steps",
    "integrator",
    "mean_iterations",
    "max_iterations",
    "wall_time_s",
    "particle_steps_per_s",
    "kinetic_energy_J",
}


def small_box(duration=0.05, integrator="newmark-iterative", n=12, seed=0):
    rng = np.random.default_rng(seed)
    ps = [
        Particle(
            "steel",
            0.01,
            (-0.188 + 0.022 * (k % 6), -0.188 + 0.022 * (k // 6)),
            tuple(rng.normal(0, 0.3, 2)),
        )
        for k in range(n)
    ]
    return scenario(
        [steel(), steel("wall")],
        ps,
        [box(omega=2.0)],
        gravity=(0, -9.81),
        integrator=integrator,
        duration=duration,
    )


def test_run_writes_results_that_load(tmp_path):
    scn = small_box()
    scn.output.frame_interval = 0.01
    summary = run_simulation(Simulation(scn), out=tmp_path)
    assert SUMMARY_KEYS <= summary.keys()
    res = millsim.results.load(tmp_path)
    assert res.summary == json.loads((tmp_path / "summary.json").read_text())
    assert res.summary["steps"] == summary["steps"] == int(np.ceil(0.05 / summary["dt"] - 1e-9))
    assert len(res.frames) == 6  # t = 0, 0.01, ..., 0.05
    np.testing.assert_allclose(res.frames.times, np.arange(6) * 0.01, atol=summary["dt"])
    last = res.frames[-1]
    assert last.positions.shape == (12, 2) and list(last.ids) == list(range(12))
    assert set(last.materials) == {"steel"}
    ssteps = round(0.001 / summary["dt"])  # series every frame_interval / 10
    expected = len(range(0, summary["steps"], ssteps)) + 1  # and the final state
    assert res.series["time"][0] == 0.0 and len(res.series["time"]) == expected
    assert res.series["time"][-1] == pytest.approx(summary["time_s"])
    # the summary's kinetic energy is that of the final state, as saved in the last frame
    m = 4 / 3 * np.pi * 7800 * 0.01**3
    ekin = 0.5 * m * np.sum(last.velocities**2) + 0.5 * 0.4 * m * 0.01**2 * np.sum(last.spins**2)
    assert summary["kinetic_energy_J"] == pytest.approx(ekin, rel=1e-12)
    # resolved scenario and provenance beside the results
    again = Scenario.from_toml(tmp_path / "scenario.toml")
    assert again.simulation.dt == summary["dt"]
    assert json.loads((tmp_path / "provenance.json").read_text())["seed"] == 0


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_runs_are_reproducible_bit_for_bit(integrator, tmp_path):
    a = Simulation(small_box(0.03, integrator))
    b = Simulation(small_box(0.03, integrator))
    run_simulation(a)
    run_simulation(b)
    assert np.array_equal(a.state.x, b.state.x) and np.array_equal(a.state.w, b.state.w)


def test_overflow_path_grows_buffers_and_changes_nothing():
    big = Simulation(small_box(0.03))
    tiny = Simulation(small_box(0.03))
    tiny.lists = ContactLists.empty(tiny.n_particles, 1, 1)
    run_simulation(big)
    run_simulation(tiny)
    assert len(tiny.lists.nb_j) > 1 and len(tiny.lists.wnb_s) > 1
    assert np.array_equal(big.state.x, tiny.state.x)
    assert np.array_equal(big.state.v, tiny.state.v)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_lists_outgrown_mid_run_change_nothing(integrator):
    """Lists with room for just the first build's entries overflow at a rebuild inside
    the time loop (velocity Verlet then returns mid-step, with the state drifted, and
    goes on from there after Python grew them): the run is the same bit for bit."""
    big = Simulation(small_box(0.2, integrator, n=24))
    tight = Simulation(small_box(0.2, integrator, n=24))
    tight.advance(0)  # the first build
    c = tight.lists
    k, kw = max(int(c.nb_start[-1]), 1), max(int(c.wnb_start[-1]), 1)
    for name in ("nb_j", "hist", "hist_t", "pk"):
        setattr(c, name, getattr(c, name)[:k].copy())
    for name in ("wnb_s", "whist", "whist_t"):
        setattr(c, name, getattr(c, name)[:kw].copy())
    run_simulation(big)
    run_simulation(tight)
    assert len(tight.lists.nb_j) > k or len(tight.lists.wnb_s) > kw  # it did overflow
    assert tight.books.stats[integ.S_DRIFTED] == 0
    for key in ("x", "v", "a", "w", "th"):
        assert np.array_equal(getattr(big.state, key), getattr(tight.state, key)), key


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_calls_of_any_length_give_the_same_run(integrator):
    """A run does not depend on how its steps are split into calls of the time loop
    (velocity Verlet drifts in the pass that kicks the step before, except across a
    return): 400 steps in one call, and in calls of 1, 2, 7, 90 and 300 steps."""
    one = Simulation(small_box(0.03, integrator, n=24))
    many = Simulation(small_box(0.03, integrator, n=24))
    one.advance(400)
    for k in (1, 2, 7, 90, 300):
        many.advance(k)
    assert many.state.step == one.state.step == 400
    for key in ("x", "v", "a", "b", "w", "th", "al"):
        assert np.array_equal(getattr(one.state, key), getattr(many.state, key)), key
    assert np.array_equal(one.books.acc, many.books.acc)


def test_escaping_particle_stops_run_and_keeps_results(tmp_path):
    ps = [Particle("steel", 0.01, (0.0, 0.0)), Particle("steel", 0.01, (0.5, 0.0), (50.0, 0.0))]
    # (stiff steel: soft balls at 50 m/s would press 114 % of a radius, refused up front)
    scn = scenario(
        [steel(E=2e11), steel("wall", E=2e11)], ps, [box(half=0.2)], max_speed=50.0, duration=0.1
    )
    scn.output.frame_interval = 0.002
    with pytest.raises(SimulationError, match=r"particle 1 at .* left the domain"):
        run_simulation(Simulation(scn), out=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and "left the domain" in summary["error"]
    res = millsim.results.load(tmp_path)
    assert len(res.frames) >= 5
    assert res.frames[-1].positions[1, 0] > 0.6  # the frame at the failure is kept


def test_unresolved_impact_is_reported():
    ps = [Particle("steel", 0.01, (0.0, -0.185), (0.0, -40.0))]
    scn = scenario([steel(E=1e6), steel("wall", E=1e6)], ps, [box(half=0.2)], max_speed=0.5)
    with pytest.raises(SimulationError, match="cannot resolve this impact") as err:
        run_simulation(Simulation(scn))
    assert "between particle 0 and wall segment 0 " in str(err.value)  # the floor


def test_unresolved_impact_between_particles_names_them():
    """The force loop keeps only the largest overlap ratio; the pair it belongs to is
    found when the run stops (``forces.largest_overlap``)."""
    ps = [
        Particle("steel", 0.01, (-0.1, 0.0), (0.0, 0.0)),
        Particle("steel", 0.01, (0.0, 0.05), (0.0, 0.0)),  # a bystander
        Particle("steel", 0.008, (0.03, 0.0), (-60.0, 0.0)),
        Particle("steel", 0.01, (0.06, 0.0), (0.0, 0.0)),
    ]
    scn = scenario([steel(E=1e6), steel("wall", E=1e6)], ps, [box(half=0.2)], max_speed=0.5)
    with pytest.raises(SimulationError, match="cannot resolve this impact") as err:
        run_simulation(Simulation(scn))
    assert "between particle 0 and particle 2 " in str(err.value)


def test_file_cut_short_by_a_kill_is_read(tmp_path):
    scn = small_box()
    scn.output.frame_interval = 0.01
    run_simulation(Simulation(scn), out=tmp_path)
    with h5py.File(tmp_path / "results.h5", "a") as f:  # as if killed inside a frame write
        fr = f["frames"]
        n = fr["id"].shape[0]
        for k in ("id", "position", "velocity"):
            fr[k].resize(n - 5, axis=0)
        f["series"]["time"].resize(20, axis=0)
    (tmp_path / "summary.json").unlink()
    res = millsim.results.load(tmp_path)
    assert len(res.frames) == 5 and res.frames[-1].positions.shape == (12, 2)
    assert all(len(v) == 20 for v in res.series.values())
    assert res.summary == {}


def test_python_api_is_as_simple_as_the_file():
    scn = Scenario(
        materials=[millsim.Material("steel", 7800.0, 1e8, 0.3, 0.5)],
        particles=[Particle("steel", 0.01, (0.0, 0.0), (0.0, 1.0))],
    )
    scn.simulation.duration = 0.1
    summary = millsim.run(scn)
    # free flight under gravity: v(t) = v0 - g t
    assert summary["kinetic_energy_J"] == pytest.approx(
        0.5 * 4 / 3 * np.pi * 7800 * 1e-6 * (1.0 - 9.81 * summary["time_s"]) ** 2, rel=1e-9
    )


@pytest.mark.parametrize("example", sorted(p.name for p in EXAMPLES.glob("*.toml")))
def test_examples_run_headless(example, tmp_path):
    scn = Scenario.from_toml(EXAMPLES / example)
    sim = Simulation(scn)
    run_simulation(sim, out=tmp_path, duration=min(scn.simulation.duration, 200 * sim.dt))
    assert millsim.results.load(tmp_path).summary["status"] == "ok"


def test_cli_run(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "millsim.cli",
            "run",
            str(EXAMPLES / "box.toml"),
            "--out",
            str(tmp_path),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "particle-steps/s" in proc.stdout
    assert millsim.results.load(tmp_path).summary["steps"] > 0


@pytest.mark.parametrize("command", ["plot", "animate", "export-vtk", "report"])
def test_commands_on_a_folder_without_results_say_so(command, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "millsim.cli", command, str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2  # (refused: the folder, like every other refusal)
    assert "Traceback" not in proc.stderr and "no results.h5 here" in proc.stderr


def test_resume_without_checkpoint_is_refused(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "millsim.cli", "run", "--resume", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "no checkpoint.h5" in proc.stderr


_WAITS_FOR_THE_LOCK = """
import sys
from millsim import Scenario, Simulation
scn = Scenario.from_toml(sys.argv[1])
print("ready", flush=True)
Simulation(scn).advance(1)  # (its set-up and start load the kernels under the lock)
print("started", flush=True)
"""


def test_a_second_process_loads_its_kernels_after_the_first_is_done():
    """While one process holds ``config.compile_lock`` (a simulation loading or
    compiling its kernels), another one's simulation waits at its set-up: two processes
    never write Numba's cache at once (numba/numba#4807)."""
    import time

    from millsim.config import compile_lock

    with compile_lock():
        proc = subprocess.Popen(
            [sys.executable, "-c", _WAITS_FOR_THE_LOCK, str(EXAMPLES / "box.toml")],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert proc.stdout.readline().strip() == "ready"
            time.sleep(2.0)
            assert proc.poll() is None  # waiting at the lock, not "started" and gone
        except BaseException:
            proc.kill()
            raise
    out, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0 and out.strip() == "started"
