"""Both integrators converge to the same answers as dt shrinks (issue 2, check 7).

Observed orders (docs/integrators.md has the tables):
* smooth contact (a ball pressed on a floor, damped normal oscillation, sticking
  Mindlin spring, no rolling resistance): newmark-iterative order 2.0 in the normal
  coordinate, velocity-verlet 2.0;
* the tangential and rolling springs are incremental with the stiffness at the end
  of the step, which is first order (error ∝ dδ/dt · dθ/dt · dt, 1e-12 m here);
* an impact (contact beginning inside a step) with friction: first order, noisy.
"""

import math

import numpy as np
import pytest
from helpers import INTEGRATORS, box, on_wall, scenario, steel
from test_friction import R, resting_height

from millsim import Particle, Simulation


def pressed_ball(integrator, dt, T=0.02):
    mat = steel(e=0.5, mu=0.5)
    ps = [Particle("steel", R, (0.0, resting_height(mat)), (0.002, -0.005), 0.0)]
    sim = Simulation(
        scenario(
            [mat, steel("wall", e=0.5, mu=0.5)],
            ps,
            [box("wall", half=2.0, center=(0.0, 2.0))],
            gravity=(0.0, -9.81),
            integrator=integrator,
            dt=dt,
            rolling="none",
            rtol=1e-12,
            atol=0.0,
        )
    )
    sim.advance(round(T / dt))
    return sim.state.x[0].copy()


def test_order_on_smooth_contact():
    ref = pressed_ball("newmark-iterative", 3.125e-7)
    dts = [8e-5, 4e-5, 2e-5, 1e-5]
    for integrator in ("newmark-iterative", "velocity-verlet"):
        err = [abs(pressed_ball(integrator, dt)[1] - ref[1]) for dt in dts]
        orders = [math.log2(a / b) for a, b in zip(err, err[1:], strict=False)]
        assert min(orders) > 1.8, (integrator, err, orders)  # observed 1.99–2.36


def oblique(integrator, spc):
    sim = on_wall(e=0.5, v=1.0, vt=0.5, mu=0.3, integrator=integrator, steps_per_contact=spc)
    sim.advance(round(2e-3 / sim.dt))  # the contact lasts 1.5 ms
    s = sim.state
    return np.array([s.v[0, 0], s.v[0, 1], s.w[0] * R])


def test_oblique_impact_converges_to_same_answer():
    """Rebound velocity and spin of an oblique frictional impact, against a fine reference."""
    ref = oblique("newmark-iterative", 1280)
    for integrator in ("newmark-iterative", "velocity-verlet"):
        coarse = np.abs(oblique(integrator, 20) - ref).max()
        fine = np.abs(oblique(integrator, 160) - ref).max()
        assert coarse < 0.02  # m/s, against speeds of 0.3–0.5 m/s
        assert fine < 1e-3
        assert fine < coarse
    assert np.abs(oblique("velocity-verlet", 160) - oblique("newmark-iterative", 160)).max() < 1e-3


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_iterations_reported(integrator):
    sim = on_wall(e=0.5, v=1.0, integrator=integrator)
    sim.advance(2000)
    from millsim.runner.summary import iteration_stats

    st = iteration_stats(sim.books.stats, sim.state.step)
    if integrator == "velocity-verlet":
        assert st["mean_iterations"] == 1.0 and st["max_iterations"] == 1
    else:
        # free flight converges at the first evaluation, contact steps need 2-4
        assert 1.0 <= st["mean_iterations"] < 3.0
        assert 2 <= st["max_iterations"] <= 6
        assert st["unconverged_steps"] == 0
