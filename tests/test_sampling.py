"""Series sampled inside the compiled loop equal those sampled from Python (issue 21)."""

import h5py
import numpy as np
import pytest
from helpers import INTEGRATORS
from test_restart import small_mill as restart_mill

from millsim import Simulation
from millsim.runner import run_simulation


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MILLSIM_CACHE", str(tmp_path_factory.getbasetemp() / "millsim-cache"))


class FromPython:
    """A default observer behind an object without ``from_rows``: the run then samples
    from Python, returning at every sample."""

    def __init__(self, obs):
        self.obs = obs

    def sample(self, sim):
        return self.obs.sample(sim)

    def summary(self, sim, status):  # (the run's summary asks the observers)
        return self.obs.summary(sim, status) if hasattr(self.obs, "summary") else {}


def small_mill(integrator):
    """test_restart's small mill for 0.4 s, averaged from 0.15 s, frames every 40 ms and
    series every 2 ms."""
    scn = restart_mill(integrator)
    scn.simulation.duration = 0.4
    scn.mill.average_after = 0.15
    scn.output.frame_interval = 0.04
    scn.output.series_interval = 0.002
    return scn


def contents(path):
    with h5py.File(path) as f:
        return (
            {k: f["series"][k][:] for k in f["series"]},
            {k: f["frames"][k][:] for k in f["frames"]},
        )


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_samples_taken_in_the_loop_equal_those_taken_from_python(integrator, tmp_path):
    """Bit for bit: series, frames and summary (the loop stops its Verlet step at a
    sample as it does at a return, and both paths call ``sampling.sample_row``)."""
    a = Simulation(small_mill(integrator))
    sa = run_simulation(a, out=tmp_path / "loop")
    b = Simulation(small_mill(integrator))
    b.observers = [FromPython(o) for o in b.observers]
    sb = run_simulation(b, out=tmp_path / "python")
    (series_a, frames_a), (series_b, frames_b) = (
        contents(tmp_path / "loop" / "results.h5"),
        contents(tmp_path / "python" / "results.h5"),
    )
    assert series_a.keys() == series_b.keys() and len(series_a["time"]) > 150
    for k in series_a:
        assert np.array_equal(series_a[k], series_b[k]), k
    for k in frames_a:
        assert np.array_equal(frames_a[k], frames_b[k]), k
    for k in sa:
        if k not in ("wall_time_s", "particle_steps_per_s"):
            assert sa[k] == sb[k], k
    assert sa["shoulder_angle_deg"] is not None and sa["fraction_in_flight"] is not None


def _states_at(scn, steps, handler=None):
    """The state read from Python after each of ``steps`` (a fresh simulation advanced
    from one to the next; ``handler`` scheduled as in the run)."""
    sim = Simulation(scn)
    if handler is not None:
        sim.schedule(*handler)
    out = []
    for k in steps:
        sim.advance(int(k) - sim.state.step)
        s = sim.state
        out.append(
            {
                "id": s.ids.copy(),
                "position": s.x.copy(),
                "velocity": s.v.copy(),
                "spin": s.w.copy(),
                "angle": s.th.copy(),
                "radius": s.radius.copy(),
                "damage": s.damage.copy(),
                "mass": s.mass.copy(),
            }
        )
    return out


def _drop_one(sim):
    sim.remove_particles(np.arange(sim.n_particles) == 3)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("per_call", ["one frame", "many frames"])
def test_frames_kept_by_the_loop_are_the_states_at_their_steps(
    integrator, per_call, tmp_path, monkeypatch
):
    """Each frame the time loop keeps equals, bit for bit, the state read from Python
    after that step, whether the loop returns at every frame or keeps many (the
    buffer made anew when a scheduled handler removes a particle between two frames,
    mid-stretch); the frames' time, step and offsets agree."""
    import millsim.runner.driver as driver

    monkeypatch.setattr(driver, "STRETCH_S", 0.0 if per_call == "one frame" else 1e9)
    scn = small_mill(integrator)
    scn.output.frame_interval = 0.02
    handler = (0.131, _drop_one)  # (between the frames at 0.12 and 0.14 s)
    sim = Simulation(scn)
    sim.schedule(*handler)
    run_simulation(sim, out=tmp_path / "run")
    _, frames = contents(tmp_path / "run" / "results.h5")
    steps, off = frames["step"], frames["offset"]
    assert len(steps) == 21 and np.array_equal(frames["time"], steps * sim.dt)
    ref = _states_at(small_mill(integrator), steps, handler)
    for f, want in enumerate(ref):
        rows = slice(off[f], off[f + 1])
        for key, val in want.items():
            assert np.array_equal(frames[key][rows], val), (f, key)
    # (the frame at 0.12 s holds all, the one at 0.14 s one less)
    assert off[7] - off[6] == off[6] - off[5] == off[8] - off[7] + 1


class Count:
    """An observer of the user's: how many samples it saw."""

    def __init__(self):
        self.n = 0

    def sample(self, sim):
        self.n += 1
        return {"count": float(self.n)}


def test_a_python_observer_beside_the_default_ones_is_sampled(tmp_path):
    """One observer without ``from_rows``: every sample is taken from Python, and the
    default observers' series are those of a run sampled in the loop."""
    sim = Simulation(small_mill("velocity-verlet"))
    sim.observers.append(Count())
    run_simulation(sim, out=tmp_path / "run")
    run_simulation(Simulation(small_mill("velocity-verlet")), out=tmp_path / "loop")
    series, _ = contents(tmp_path / "run" / "results.h5")
    loop, _ = contents(tmp_path / "loop" / "results.h5")
    assert np.array_equal(series["count"], np.arange(1, len(series["time"]) + 1))
    assert np.array_equal(series["kinetic_energy_J"], loop["kinetic_energy_J"])


def test_an_observer_passed_in_joins_the_mill_observers(tmp_path):
    """Passing an observer never drops the defaults (the mill's measurements among them)."""
    sim = Simulation(small_mill("velocity-verlet"), observers=[Count()])
    names = [type(o).__name__ for o in sim.observers]
    assert names == ["EnergyObserver", "ContactObserver", "MillObserver", "Count"]
    assert sim.row_observer is sim.observers[2]
    bare = Simulation(small_mill("velocity-verlet"), default_observers=False)
    assert bare.observers == [] and bare.row_observer is None


def polygon_segments(cx, cy, r, k, phase=0.0):
    """The k sides of a regular polygon about (cx, cy) as (k, 4) segments x0, y0, x1, y1."""
    ang = phase + 2.0 * np.pi * np.arange(k + 1) / k
    px, py = cx + r * np.cos(ang), cy + r * np.sin(ang)
    return np.column_stack([px[:-1], py[:-1], px[1:], py[1:]])


def test_isolated_equals_the_brute_force_test():
    """``forces.isolated`` (cell grid for pairs, each wall's segment grid in its body
    frame for segments) marks the same particles free as testing every pair and every
    segment: a 96-gon shell and a square obstacle with its own centre, both turning and
    seen at t = 0.37 s, 600 particles inside and outside both, some touching a wall."""
    from millsim.contact.cells import wall_segment_grid
    from millsim.contact.forces import isolated
    from millsim.contact.walls import place_segments, segment_distance2
    from millsim.engine.records import ForceModel, Rebuild

    rng = np.random.default_rng(3)
    seg_local = np.vstack(
        [polygon_segments(0.0, 0.0, 0.25, 96), polygon_segments(0.0, 0.0, 0.03, 4, 0.3)]
    )
    seg_wall = np.array([0] * 96 + [1] * 4, np.int64)
    center = np.array([[0.0, 0.0], [0.08, -0.05]])
    wall_w, wall_ramp, t = np.array([4.0, -7.0]), np.array([0.1, 0.0]), 0.37
    seg = np.zeros_like(seg_local)
    place_segments(t, seg_local, seg_wall, center, wall_w, wall_ramp, seg)
    n = 600
    x = rng.uniform(-0.3, 0.3, (n, 2))
    radius = rng.uniform(0.002, 0.008, n)
    # a few placed on the walls: touching, or just out of reach
    x[:20] = seg[rng.integers(0, 100, 20), :2] * rng.uniform(0.92, 1.08, (20, 1))
    gap = 0.004
    model = ForceModel(
        **dict.fromkeys(ForceModel._fields, 0.0)
        | {"seg_world": seg, "wall_center": center, "wall_w": wall_w, "wall_ramp": wall_ramp}
    )
    grid = Rebuild(
        0.0,
        x,
        np.zeros(2),
        np.zeros(4),
        np.zeros(2),
        *wall_segment_grid(seg_local, seg_wall, 2, 2 * radius.max() + gap),
    )
    got = isolated(t, x, radius, gap, model, grid)
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    cut = radius[:, None] + radius[None, :] + gap
    near = (d2 < cut**2) & ~np.eye(n, dtype=bool)
    want = ~near.any(1)
    for i in range(n):
        if want[i] and any(
            segment_distance2(x[i, 0], x[i, 1], seg, s) < (radius[i] + gap) ** 2
            for s in range(len(seg))
        ):
            want[i] = False
    assert 0 < want.sum() < n and (~want[:20]).any() and want[:20].any()
    np.testing.assert_array_equal(got, want)
