"""Energy and momentum conservation (issue 2, check 3)."""

import numpy as np
import pytest
from helpers import INTEGRATORS, box, scenario, steel

from millsim import Particle, Simulation


def gas(integrator, steps_per_contact, walls=True, gravity=(0.0, -9.81), seed=1):
    rng = np.random.default_rng(seed)
    ps = []
    for ix in range(6):
        for iy in range(5):
            r = 0.01 * (0.8 + 0.4 * rng.random())
            ps.append(
                Particle(
                    "steel",
                    r,
                    (-0.15 + ix * 0.06, -0.15 + iy * 0.06),
                    tuple(rng.normal(0.0, 0.5, 2)),
                    float(rng.normal(0, 10)),
                )
            )
    mats = [steel(e=1.0, mu=0.0), steel("wall", e=1.0, mu=0.0)]
    return Simulation(
        scenario(
            mats,
            ps,
            [box()] if walls else [],
            gravity=gravity,
            integrator=integrator,
            rolling="none",
            steps_per_contact=steps_per_contact,
            max_speed=3.0,
        )
    )


@pytest.mark.parametrize(
    ("integrator", "steps_per_contact"), [("newmark-iterative", 20), ("velocity-verlet", 20)]
)
def test_energy_conserved_in_closed_box(integrator, steps_per_contact):
    """Undamped, frictionless particles under gravity in a box, 1 s: |ΔE|/E below 0.5 %.

    E = kinetic + rotational + gravitational + Hertz elastic; measured: 3.2e-4
    (newmark) and 3.0e-4 (verlet) at the default t_c/20.
    """
    sim = gas(integrator, steps_per_contact)
    worst, collisions = energy_error(sim, 1.0)
    assert collisions > 50  # the particles did collide (sampled contacts)
    assert worst < 0.005


def energy_error(sim, duration, samples=100):
    """Largest abs(E(t) - E(0)) / (E(0) - E_floor) over the run, and the contacts seen.

    E_floor is the energy of every particle at rest on the floor (y = -0.2 + r): the
    denominator is the energy the system can exchange, independent of where the
    potential energy has its zero.
    """
    s = sim.state
    e_floor = float(np.sum(s.mass * 9.81 * (-0.2 + s.radius)))
    e0 = sim.sample()["total_energy_J"]
    assert e0 - e_floor > 0
    worst, collisions = 0.0, 0
    for _ in range(samples):
        sim.advance(round(duration / samples / sim.dt))
        sample = sim.sample()
        worst = max(worst, abs(sample["total_energy_J"] - e0) / (e0 - e_floor))
        collisions += sample["contacts"]
    return worst, collisions


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_momentum_conserved_in_free_collisions(integrator):
    """No walls, no gravity: total linear momentum kept to round-off."""
    sim = gas(integrator, 20, walls=False, gravity=(0.0, 0.0))
    s = sim.state

    def momenta():
        p = (s.mass[:, None] * s.v).sum(axis=0)
        lz = np.sum(s.mass * (s.x[:, 0] * s.v[:, 1] - s.x[:, 1] * s.v[:, 0]) + s.inertia * s.w)
        return p, lz

    s.v[:] = -s.x * 10.0 + s.v * 0.2  # converge on the centre so that they collide
    p0, l0 = momenta()
    scale = float(np.sum(s.mass * np.hypot(s.v[:, 0], s.v[:, 1])))
    hits = 0
    for _ in range(100):
        sim.advance(round(0.001 / sim.dt))
        hits += sim.outputs.diag[0]
    p1, l1 = momenta()
    assert hits > 0
    np.testing.assert_allclose(p1, p0, atol=1e-12 * scale)
    # Angular momentum is conserved by the contact laws (lever arms add up to the
    # centre distance) but by neither integrator exactly with tangential forces: O(dt²).
    lscale = float(np.sum(s.mass * np.hypot(*s.x.T) * np.hypot(*s.v.T) + s.inertia * abs(s.w)))
    assert abs(l1 - l0) < 1e-5 * lscale
