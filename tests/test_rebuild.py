"""The list check (``integrators.check_lists``): when the pair and wall lists must be
rebuilt so that no contact can be missed within a step, and what a build needs.

The lists hold every pair closer than the skin at the build; they stay valid while
twice the largest displacement since the build plus this step's largest motion
(v dt + a dt²) stays below the skin, and while that plus the walls' travel
(rotation since the build times their farthest point) does.  Thresholds tested on
both sides.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import collide, head_on, overlap_pair

import millsim.engine.integrators as integ
from millsim.engine.records import Motion, Rebuild

SKIN = 1e-3
DT = 1e-4


def check(
    x, v, a, x_build, *, t=0.0, wall_w=(), rmax=(), bounds=(-1.0, 1.0, -1.0, 1.0), exact=False
):
    n_w = len(wall_w)
    stats = np.zeros(integ.N_STATS)
    watch = np.zeros(integ.N_WATCH)
    none = np.zeros(0)
    R = Rebuild(
        SKIN,
        x_build,
        np.zeros(n_w),
        np.array(bounds),
        np.array(rmax, float),
        none,
        none.astype(np.int64),
        none.astype(np.int64),
        none.astype(np.int64),
    )
    n, z1 = len(x), np.zeros(len(x))
    S = Motion(x, v, a, np.zeros_like(x), z1, z1, z1, z1, z1, z1, z1, np.zeros(n, np.int64))
    status = integ.check_lists(
        t, DT, S, R, np.array(wall_w, float), np.zeros(n_w), stats, watch, exact
    )
    return status, stats, watch


def state(n=4):
    x = np.stack([np.linspace(0.0, 0.1, n), np.zeros(n)], axis=1)
    return x, np.zeros((n, 2)), np.zeros((n, 2)), x.copy()


def test_at_rest_the_lists_stay():
    x, v, a, xb = state()
    assert check(x, v, a, xb)[0] == integ.OK


@pytest.mark.parametrize("frac, expected", [(0.49, integ.OK), (0.5, integ.REBUILD)])
def test_displacement_of_half_the_skin_rebuilds(frac, expected):
    x, v, a, xb = state()
    x[2, 1] += frac * SKIN  # two particles moving towards each other by this much meet
    assert check(x, v, a, xb)[0] == expected


@pytest.mark.parametrize("frac, expected", [(0.49, integ.OK), (0.5, integ.REBUILD)])
def test_motion_within_the_step_counts(frac, expected):
    x, v, a, xb = state()
    v[1, 0] = 0.5 * frac * SKIN / DT  # v dt + a dt² = frac skin
    a[1, 0] = 0.5 * frac * SKIN / DT**2
    status, _, watch = check(x, v, a, xb)
    assert status == expected
    # a build now widens the skin to 2.5 times the step's motion where that is larger
    assert watch[integ.W_SKIN] == pytest.approx(max(SKIN, 2.5 * frac * SKIN))


@pytest.mark.parametrize("frac, expected", [(0.49, integ.OK), (0.5, integ.REBUILD)])
def test_positions_already_drifted_count_as_they_are(frac, expected):
    """``exact`` (velocity Verlet, whose x are those of the evaluation): the step's motion
    is not added, only the displacement since the build counts; the skin a build needs
    still grows with the step's motion."""
    x, v, a, xb = state()
    x[2, 1] += frac * SKIN
    v[1, 0] = 0.4 * SKIN / DT  # would make it a rebuild if added (0.49 + 0.4 > 0.5)
    status, _, watch = check(x, v, a, xb, exact=True)
    assert status == expected
    assert check(x, v, a, xb)[0] == integ.REBUILD
    assert watch[integ.W_SKIN] == pytest.approx(max(SKIN, 2.5 * 0.4 * SKIN))


def test_a_particle_faster_than_the_skin_widens_the_next_build():
    x, v, a, xb = state()
    v[3, 1] = 2.0 * SKIN / DT  # two skins in one step
    status, _, watch = check(x, v, a, xb)
    assert status == integ.REBUILD
    assert watch[integ.W_SKIN] == pytest.approx(2.5 * 2.0 * SKIN)


def test_wall_travel_rebuilds():
    x, v, a, xb = state()
    omega, rmax = 2.0, 0.25
    t_ok = 0.99 * SKIN / (omega * rmax) - DT  # the wall's far end moves < skin by t + dt
    assert check(x, v, a, xb, t=t_ok, wall_w=[omega], rmax=[rmax])[0] == integ.OK
    t_far = 1.01 * SKIN / (omega * rmax) - DT
    assert check(x, v, a, xb, t=t_far, wall_w=[omega], rmax=[rmax])[0] == integ.REBUILD


def test_not_finite_and_escaped_name_the_particle():
    x, v, a, xb = state()
    x[2, 0] = np.nan
    status, stats, _ = check(x, v, a, xb)
    assert status == integ.NOT_FINITE and stats[integ.S_BAD] == 2
    x, v, a, xb = state()
    x[1, 1] = 5.0
    status, stats, _ = check(x, v, a, xb)
    assert status == integ.ESCAPED and stats[integ.S_BAD] == 1


@pytest.mark.parametrize("integrator", ["velocity-verlet", "newmark-iterative"])
def test_a_skin_far_thinner_than_a_step_misses_no_contact(integrator):
    """Two balls closing at 1 m/s with a skin of 1e-8 m (a step moves them ~1000 skins):
    each build widens the skin to 2.5 steps of motion, so the contact is found and
    the impact rebounds with its restitution (3 %), one rebuild a step."""
    sim = head_on(e=0.5, v=1.0, integrator=integrator, skin=1e-8)
    assert 1.0 * sim.dt > 100 * 1e-8
    r0, s0 = sim.books.stats[integ.S_REBUILDS], sim.state.step
    collide(sim, overlap_pair)
    assert sim.state.v[1, 0] - sim.state.v[0, 0] == pytest.approx(0.5, rel=0.03)
    assert sim.books.stats[integ.S_REBUILDS] - r0 >= 0.9 * (sim.state.step - s0)
