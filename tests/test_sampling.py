"""Series sampled inside the compiled loop equal those sampled from Python (issue 21)."""

import h5py
import numpy as np
import pytest
from helpers import INTEGRATORS
from test_restart import small_mill as restart_mill

from millsim import Simulation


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
        return ({k: f["series"][k][:] for k in f["series"]},
                {k: f["frames"][k][:] for k in f["frames"]})  # fmt: skip


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_samples_taken_in_the_loop_equal_those_taken_from_python(integrator, tmp_path):
    """Bit for bit: series, frames and summary (the loop stops its Verlet step at a
    sample as it does at a return, and both paths call ``sampling.sample_row``)."""
    a = Simulation(small_mill(integrator))
    sa = a.run(out=tmp_path / "loop")
    b = Simulation(small_mill(integrator))
    b.observers = [FromPython(o) for o in b.observers]
    sb = b.run(out=tmp_path / "python")
    (series_a, frames_a), (series_b, frames_b) = contents(tmp_path / "loop" / "results.h5"), \
        contents(tmp_path / "python" / "results.h5")  # fmt: skip
    assert series_a.keys() == series_b.keys() and len(series_a["time"]) > 150
    for k in series_a:
        assert np.array_equal(series_a[k], series_b[k]), k
    for k in frames_a:
        assert np.array_equal(frames_a[k], frames_b[k]), k
    for k in sa:
        if k not in ("wall_time_s", "particle_steps_per_s"):
            assert sa[k] == sb[k], k
    assert sa["shoulder_angle_deg"] is not None and sa["fraction_in_flight"] is not None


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
    sim.run(out=tmp_path / "run")
    Simulation(small_mill("velocity-verlet")).run(out=tmp_path / "loop")
    series, _ = contents(tmp_path / "run" / "results.h5")
    loop, _ = contents(tmp_path / "loop" / "results.h5")
    assert np.array_equal(series["count"], np.arange(1, len(series["time"]) + 1))
    assert np.array_equal(series["kinetic_energy_J"], loop["kinetic_energy_J"])


def test_an_observer_passed_in_joins_the_mill_observers(tmp_path):
    """Passing an observer never drops the defaults (the mill's measurements among them)."""
    sim = Simulation(small_mill("velocity-verlet"), observers=[Count()])
    names = [type(o).__name__ for o in sim.observers]
    assert names == ["EnergyObserver", "ContactObserver", "MillObserver", "Count"]
    assert sim.mill_observer is sim.observers[2]
    bare = Simulation(small_mill("velocity-verlet"), default_observers=False)
    assert bare.observers == [] and bare.mill_observer is None


def polygon_segments(cx, cy, r, k, phase=0.0):
    """The k sides of a regular polygon about (cx, cy) as (k, 4) segments x0, y0, x1, y1."""
    ang = phase + 2.0 * np.pi * np.arange(k + 1) / k
    px, py = cx + r * np.cos(ang), cy + r * np.sin(ang)
    return np.column_stack([px[:-1], py[:-1], px[1:], py[1:]])


def test_isolated_equals_the_brute_force_test():
    """``forces.isolated`` (cell grid for pairs, each wall skipped when its segments are
    out of reach) marks the same particles free as testing every pair and every segment:
    a 96-gon shell and a square obstacle with its own centre, 600 particles inside and
    outside both, some of them touching a wall."""
    from millsim.contact.forces import isolated
    from millsim.contact.walls import segment_distance2

    rng = np.random.default_rng(3)
    seg = np.vstack([polygon_segments(0.0, 0.0, 0.25, 96), polygon_segments(0.08, -0.05, 0.03, 4,
                                                                          0.3)])  # fmt: skip
    seg_wall = np.array([0] * 96 + [1] * 4, np.int64)
    center = np.array([[0.0, 0.0], [0.08, -0.05]])
    n = 600
    x = rng.uniform(-0.3, 0.3, (n, 2))
    radius = rng.uniform(0.002, 0.008, n)
    # a few placed on the walls: touching, or just out of reach
    x[:20] = seg[rng.integers(0, 100, 20), :2] * rng.uniform(0.92, 1.08, (20, 1))
    gap = 0.004
    got = isolated(x, radius, gap, seg, seg_wall, center)
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    cut = radius[:, None] + radius[None, :] + gap
    near = (d2 < cut**2) & ~np.eye(n, dtype=bool)
    want = ~near.any(1)
    for i in range(n):
        if want[i] and any(segment_distance2(x[i, 0], x[i, 1], seg, s) < (radius[i] + gap) ** 2
                           for s in range(len(seg))):  # fmt: skip
            want[i] = False
    assert 0 < want.sum() < n and (~want[:20]).any() and want[:20].any()
    np.testing.assert_array_equal(got, want)
