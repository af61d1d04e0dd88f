"""Two-body impacts against Hertz theory (issue 2, checks 1 and 2)."""

import pytest
from helpers import (
    INTEGRATORS,
    collide,
    contact_duration,
    head_on,
    mass,
    on_wall,
    overlap_pair,
    steel,
)

from millsim.contact.forces import impact_bin
from millsim.contact.pairs import effective_young
from millsim.engine.timestep import hertz_contact_time, hertz_max_overlap


def wall_overlap(sim):
    return float(sim.state.radius[0] - (sim.state.x[0, 1] + 0.2))


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_undamped_hertz_impact(integrator):
    """Duration within 2 % of 2.87 (m*²/(R* E*² v))^{1/5}, δ_max within 2 %, rebound 0.5 %."""
    v, r = 1.0, 0.01
    sim = head_on(e=1.0, v=v, r=r, steps_per_contact=400, integrator=integrator)
    ts, ds = collide(sim, overlap_pair)
    mstar, rstar = mass(7800.0, r) / 2, r / 2
    es = effective_young(steel(), steel())
    assert contact_duration(ts, ds) == pytest.approx(
        hertz_contact_time(mstar, rstar, es, v), rel=0.02
    )
    assert ds.max() == pytest.approx(hertz_max_overlap(mstar, rstar, es, v), rel=0.02)
    rebound = sim.state.v[1, 0] - sim.state.v[0, 0]
    assert rebound == pytest.approx(v, rel=0.005)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("e", [0.3, 0.5, 0.7, 0.9])
def test_restitution_particle_particle(e, integrator):
    """Measured normal restitution within 3 % of the input (auto dt = t_c/20)."""
    sim = head_on(e=e, v=1.0, integrator=integrator)
    collide(sim, overlap_pair)
    rebound = sim.state.v[1, 0] - sim.state.v[0, 0]
    assert rebound / 1.0 == pytest.approx(e, rel=0.03)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("e", [0.3, 0.5, 0.7, 0.9])
def test_restitution_particle_wall(e, integrator):
    sim = on_wall(e=e, v=2.0, integrator=integrator)
    collide(sim, wall_overlap)
    assert sim.state.v[0, 1] / 2.0 == pytest.approx(e, rel=0.03)


@pytest.mark.parametrize("speed", [0.1, 3.0])
def test_restitution_independent_of_speed(speed):
    sim = head_on(e=0.5, v=speed, max_speed=3.0)
    collide(sim, overlap_pair)
    assert (sim.state.v[1, 0] - sim.state.v[0, 0]) / speed == pytest.approx(0.5, rel=0.01)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("v", [0.3, 1.0, 3.0])
def test_impact_counted_once_in_its_energy_bin(v, integrator):
    """A head-on impact at relative speed v is one entry of the particle-particle
    collision spectrum, in the bin of ½ m* v² (bins of log10 E, 10 per decade), and
    none in the particle-wall row."""
    sim = head_on(e=0.7, v=v, integrator=integrator)
    collide(sim, overlap_pair)
    energy = 0.5 * (mass(7800.0, 0.01) / 2) * v * v
    want = impact_bin(energy)
    assert impact_bin(energy * 1.001) == impact_bin(energy * 0.999) == want  # not at an edge
    assert sim.books.imp_hist[0].sum() == 1 and sim.books.imp_hist[0, want] == 1
    assert sim.books.imp_hist[1].sum() == 0
