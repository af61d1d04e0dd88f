"""Sliding and rolling on a flat wall (issue 2, checks 4 to 6)."""

import math

import numpy as np
import pytest
from helpers import box, overlap_pair, scenario, steel

from millsim import Particle, Simulation, Wall
from millsim.contact.models import H_DMAX, H_UT
from millsim.contact.pairs import effective_young

G = 9.81
R = 0.01


def resting_height(E_mat):
    """Centre height above the floor at the equilibrium Hertz overlap under gravity."""
    m = 4 / 3 * math.pi * 7800 * R**3
    es = effective_young(E_mat, E_mat)
    delta = (m * G / (4 / 3 * es * math.sqrt(R))) ** (2 / 3)
    return R - delta


def floor_sim(
    v0, w0, mu, mu_r, tangential="mindlin", rolling="none", integrator="newmark-iterative"
):
    mat = steel(e=0.5, mu=mu, mu_r=mu_r)
    wall = box("wall", half=2.0, center=(0.0, 2.0))
    ps = [Particle("steel", R, (-1.0, resting_height(mat)), (v0, 0.0), w0)]
    mats = [mat, steel("wall", e=0.5, mu=mu, mu_r=mu_r)]
    return Simulation(
        scenario(
            mats,
            ps,
            [wall],
            gravity=(0.0, -G),
            tangential=tangential,
            rolling=rolling,
            integrator=integrator,
            max_speed=1.0,
        )
    )


@pytest.mark.parametrize("tangential", ["mindlin", "coulomb", "mindlin-deresiewicz"])
def test_sliding_becomes_rolling(tangential):
    """Launched sliding without spin: rolls at 5/7 v0 after sliding 12 v0²/(49 μ g)."""
    v0, mu = 1.0, 0.3
    sim = floor_sim(v0, 0.0, mu, 0.0, tangential)
    x0 = sim.state.x[0, 0]
    chunk = max(1, round(1e-4 / sim.dt))
    prev_slip, prev_x = v0, x0
    for _ in range(100000):
        sim.advance(chunk)
        slip = sim.state.v[0, 0] + sim.state.w[0] * R
        if slip < 1e-3 * v0:
            # interpolate the end of sliding within the chunk
            f = (prev_slip - 1e-3 * v0) / (prev_slip - slip)
            x_end = prev_x + f * (sim.state.x[0, 0] - prev_x)
            break
        prev_slip, prev_x = slip, sim.state.x[0, 0]
    else:
        raise AssertionError("never rolled")
    assert x_end - x0 == pytest.approx(12 * v0**2 / (49 * mu * G), rel=0.02)
    sim.advance(round(0.05 / sim.dt))
    assert sim.state.v[0, 0] == pytest.approx(5 / 7 * v0, rel=0.01)
    assert -sim.state.w[0] * R == pytest.approx(5 / 7 * v0, rel=0.01)


@pytest.mark.parametrize("rolling", ["constant", "epsd"])
def test_rolling_friction_deceleration(rolling):
    """A rolling sphere decelerates at 5 μ_r g / (7 r)."""
    v0, mu_r = 0.5, 1e-3
    sim = floor_sim(v0, -v0 / R, 0.5, mu_r, "mindlin", rolling)
    sim.advance(round(0.02 / sim.dt))  # let the contact settle
    t1, v1 = sim.time, sim.state.v[0, 0]
    sim.advance(round(0.3 / sim.dt))
    t2, v2 = sim.time, sim.state.v[0, 0]
    decel = (v1 - v2) / (t2 - t1)
    assert decel == pytest.approx(5 * mu_r * G / (7 * R), rel=0.02)


def test_rolling_ball_stops_without_chatter():
    """Constant rolling resistance brings the ball to rest; it stays at rest."""
    sim = floor_sim(0.05, -0.05 / R, 0.5, 1e-3, "mindlin", "constant")
    sim.advance(round(0.2 / sim.dt))
    assert abs(sim.state.v[0, 0]) < 1e-4
    assert abs(sim.state.w[0]) < 1e-2


def drum(omega, nseg=64, radius=0.2):
    phi = np.linspace(0, 2 * np.pi, nseg, endpoint=False)
    return Wall(
        "wall", [(radius * math.cos(p), radius * math.sin(p)) for p in phi], (0.0, 0.0), omega
    )


@pytest.mark.parametrize("tangential", ["mindlin", "coulomb", "mindlin-deresiewicz"])
@pytest.mark.parametrize("rolling", ["constant", "epsd"])
def test_rigidly_carried_ball_feels_no_friction(tangential, rolling):
    """A ball carried round with the drum (v = Ω × (x - c), ω = Ω) has zero relative velocity."""
    omega, nseg, rd = 3.0, 64, 0.2
    mat = steel(e=0.5, mu=0.5, mu_r=1e-3)
    apothem = rd * math.cos(math.pi / nseg)
    m = 4 / 3 * math.pi * 7800 * R**3
    es = effective_young(mat, mat)
    # overlap whose Hertz force supplies the centripetal force m Ω² ρ
    rho = apothem - R
    for _ in range(20):
        delta = (m * omega**2 * (rho + 0.0) / (4 / 3 * es * math.sqrt(R))) ** (2 / 3)
        rho = apothem - R + delta
    ang = math.pi / nseg  # middle of the first segment
    pos = (rho * math.cos(ang), rho * math.sin(ang))
    vel = (-omega * pos[1], omega * pos[0])
    scn = scenario(
        [mat, steel("wall", mu=0.5, mu_r=1e-3)],
        [Particle("steel", R, pos, vel, omega)],
        [drum(omega, nseg, rd)],
        tangential=tangential,
        rolling=rolling,
    )
    sim = Simulation(scn)
    sim.sample()  # builds the lists and evaluates the forces at t = 0
    f = sim.outputs.force[0]
    n = np.array(pos) / np.linalg.norm(pos)
    t = np.array([-n[1], n[0]])
    assert abs(f @ t) < 1e-9 * abs(f @ n)
    assert abs(sim.outputs.torque[0]) < 1e-9 * abs(f @ n) * R
    assert f @ n == pytest.approx(-m * omega**2 * rho, rel=1e-6)
    sim.advance(round(0.5 / sim.dt))  # a quarter turn
    s = sim.state
    assert s.w[0] == pytest.approx(omega, rel=1e-6)
    assert np.linalg.norm(s.x[0]) == pytest.approx(rho, rel=1e-6)
    assert np.linalg.norm(s.v[0]) == pytest.approx(omega * rho, rel=1e-6)


@pytest.mark.parametrize("integrator", ["velocity-verlet", "newmark-iterative"])
def test_history_of_an_ended_contact_is_zero(integrator):
    """An oblique frictional impact loads the tangential spring; once the spheres part,
    their history row is all zeros, so that a later contact of the same pair starts
    unloaded.  (The force loop stores zeros only into rows whose largest overlap H_DMAX
    is not zero: every contact's H_DMAX is > 0, even one whose overlap rounds to 0.)"""
    r, gap, v = 0.01, 1e-4, 1.0
    ps = [
        Particle("steel", r, (-r - gap, -0.3 * r), (0.5 * v, 0.0)),
        Particle("steel", r, (r + gap, 0.3 * r), (-0.5 * v, 0.0)),
    ]
    sim = Simulation(scenario([steel(e=0.5, mu=0.3, mu_r=1e-4)], ps, integrator=integrator))
    loaded = False
    started = False
    for _ in range(20000):
        sim.advance(1)
        c = sim.lists
        row = c.hist[c.nb_start[0]]
        if overlap_pair(sim) > 0:
            started = True
            assert row[H_DMAX] > 0.0
            loaded = loaded or row[H_UT] != 0.0
        elif started:
            break
    assert started and loaded
    sim.advance(5)
    c = sim.lists
    assert c.nb_start[2] == 1  # the pair is still listed
    np.testing.assert_array_equal(c.hist[0], 0.0)
