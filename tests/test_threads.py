"""Two threads give the single-thread results to round-off (issue 5)."""

import copy

import numpy as np
import pytest
from helpers import box, scenario, steel
from hypothesis import given, settings
from hypothesis import strategies as st

from millsim import Particle, Simulation
from millsim.config import PARALLEL_MIN_PARTICLES
from millsim.contact.forces import range_start


def crowd(integrator, n=2500, seed=3, shuffled=False):
    """A grid of particles with random velocities; ``shuffled``: stored in random order,
    so that a thread's pairs reach particles all over the other's range."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    ps = [
        Particle(
            "steel",
            0.004 * rng.uniform(0.8, 1.0),
            (-0.25 + 0.0081 * (k % side), -0.25 + 0.0081 * (k // side)),
            tuple(rng.normal(0, 1.0, 2)),
            float(rng.normal(0, 5)),
        )
        for k in range(n)
    ]
    if shuffled:
        ps = [ps[k] for k in rng.permutation(n)]
    wall = box(half=0.27)  # (the grid's first 61 columns and rows fit)
    if side > 61:
        mid = -0.25 + 0.0081 * (side - 1) / 2
        wall = box(half=0.02 + 0.0081 * side / 2, center=(mid, mid))
    mats = [steel(e=0.5, mu=0.3, mu_r=5e-4), steel("wall", e=0.5, mu=0.3, mu_r=5e-4)]
    return Simulation(
        scenario(mats, ps, [wall], gravity=(0.0, -9.81), integrator=integrator, max_speed=2.0)
    )


@pytest.mark.parametrize(
    "integrator, n, shuffled",
    [
        ("velocity-verlet", 2500, False),
        ("newmark-iterative", 2500, False),
        # the other thread's particles spread over more than SPILL_SERIAL rows: their
        # spill buffers are added in by a parallel loop
        ("velocity-verlet", 9000, True),
    ],
)
def test_two_threads_equal_one_to_round_off(integrator, n, shuffled):
    base = crowd(integrator, n, shuffled=shuffled)
    assert base.n_particles >= PARALLEL_MIN_PARTICLES
    base.advance(round(0.01 / base.dt))  # let a crowd of contacts form
    one, two = copy.deepcopy(base), copy.deepcopy(base)
    one.settings.threads, two.settings.threads = 1, 2
    assert one.kernel_threads() == 1 and two.kernel_threads() == 2
    one.advance(1)
    two.advance(1)
    scale = float(np.abs(one.outputs.force).max())
    assert one.outputs.diag[0] > 300  # many contacts
    np.testing.assert_allclose(two.outputs.force, one.outputs.force, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(
        two.outputs.torque, one.outputs.torque, rtol=0, atol=1e-12 * scale * 0.004
    )
    np.testing.assert_allclose(two.outputs.pstat, one.outputs.pstat, rtol=1e-12)  # Σ coupling, Σ|F|
    np.testing.assert_allclose(two.books.acc, one.books.acc, rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(two.books.imp_hist, one.books.imp_hist)
    began = one.books.imp_hist.sum()
    one.advance(50)
    two.advance(50)
    np.testing.assert_allclose(two.state.x, one.state.x, rtol=0, atol=1e-12)
    # the spectrum (its bins cleared and added only in steps where contacts began) and
    # the wear: steps with and without new contacts on both thread counts
    assert one.books.imp_hist.sum() > began
    np.testing.assert_array_equal(two.books.imp_hist, one.books.imp_hist)
    np.testing.assert_allclose(two.books.seg_wear, one.books.seg_wear, rtol=1e-9, atol=1e-300)
    np.testing.assert_allclose(two.books.acc, one.books.acc, rtol=1e-9, atol=1e-18)


@settings(max_examples=50, deadline=None)
@given(
    rows=st.lists(st.integers(0, 12), min_size=1, max_size=60),
    walls=st.lists(st.integers(0, 3), min_size=60, max_size=60),
    nt=st.integers(1, 8),
)
def test_thread_ranges_split_the_work_evenly(rows, walls, nt):
    """The force loop's ranges (``forces.range_start``) are contiguous, cover every
    particle once, and give each thread its share of pairs plus wall candidates to
    within one particle's."""
    n = len(rows)
    nb_start = np.concatenate([[0], np.cumsum(rows)]).astype(np.int64)
    wnb_start = np.concatenate([[0], np.cumsum(walls[:n])]).astype(np.int64)
    starts = [range_start(nb_start, wnb_start, c, nt) for c in range(nt + 1)]
    assert starts[0] == 0 and starts[-1] == n and starts == sorted(starts)
    work = nb_start + wnb_start
    biggest = int(np.max(np.diff(work))) if n else 0
    for c in range(nt):
        share = work[starts[c + 1]] - work[starts[c]]
        assert abs(share - work[n] / nt) <= biggest + 1
