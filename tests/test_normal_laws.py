"""The normal and damping slots: Hooke's linear spring and the damping laws against
the damped linear oscillator, elastic contacts, and the same law for pairs and walls."""

import math

import numpy as np
import pytest
from helpers import (
    INTEGRATORS,
    box,
    collide,
    contact_duration,
    head_on,
    mass,
    on_wall,
    overlap_pair,
    steel,
)

from millsim import Particle, Simulation
from millsim.contact.models import contact_time, damping_factor, max_overlap
from millsim.contact.pairs import damping_ratio, effective_young
from millsim.errors import ScenarioError
from millsim.scenario import Scenario
from millsim.scenario.choices import DAMPING, NORMAL

R = 0.01
KN = 2.0e5  # N/m: a contact of 2 balls of 1 cm lasts π sqrt(m*/k) ≈ 4.5 ms


def wall_overlap(sim):
    return float(sim.state.radius[0] - (sim.state.x[0, 1] + 0.2))


def hooke(e=1.0, v=1.0, integrator="newmark-iterative", damping="auto", **kw):
    return head_on(
        e=e, v=v, integrator=integrator, normal="hooke", normal_stiffness=KN, damping=damping, **kw
    )


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_undamped_hooke_impact(integrator):
    """Duration within 1 % of π sqrt(m*/k), δ_max within 1 % of v sqrt(m*/k), rebound
    0.5 %; at the deepest point the spring holds ½ m* v² (½ k δ², 1 %)."""
    v = 1.0
    sim = hooke(v=v, integrator=integrator, steps_per_contact=200)
    mstar = mass(7800.0, R) / 2
    deepest = []

    def overlap_and_energy(s):
        deepest.append(s.elastic_energy())
        return overlap_pair(s)

    ts, ds = collide(sim, overlap_and_energy)
    assert contact_duration(ts, ds) == pytest.approx(math.pi * math.sqrt(mstar / KN), rel=0.01)
    assert ds.max() == pytest.approx(v * math.sqrt(mstar / KN), rel=0.01)
    assert max(deepest) == pytest.approx(0.5 * mstar * v * v, rel=0.01)
    assert sim.state.v[1, 0] - sim.state.v[0, 0] == pytest.approx(v, rel=0.005)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("e", [0.3, 0.7])
def test_hooke_restitution_pair_and_wall(e, integrator):
    """The viscous law (auto for Hooke) gives the damped oscillator's restitution, e
    itself: within 1 % for a pair and against a wall, and the same at 10x the speed.
    (Hooke's dashpot force does not vanish at δ = 0 as Hertz's does: it stops within
    the last step, an error of about ζ ω dt in e, 5 % for e = 0.3 at the automatic
    20 steps a contact; hence 400 here.)"""
    for v in (0.1, 1.0):
        sim = hooke(e=e, v=v, integrator=integrator, max_speed=2.0, steps_per_contact=400)
        collide(sim, overlap_pair)
        assert (sim.state.v[1, 0] - sim.state.v[0, 0]) / v == pytest.approx(e, rel=0.01)
    sim = on_wall(
        e=e,
        v=1.0,
        integrator=integrator,
        normal="hooke",
        normal_stiffness=KN,
        steps_per_contact=400,
    )
    collide(sim, wall_overlap)
    assert sim.state.v[0, 1] / 1.0 == pytest.approx(e, rel=0.01)


def test_damping_none_is_elastic_and_tsuji_is_hertz_exact():
    """damping = "none": a Hertz impact of e = 0.5 materials rebounds at full speed
    (0.5 %); "tsuji" (auto for Hertz) gives e (2 %); "viscous" on a Hertz spring
    damps by the linear oscillator's ratio, not Hertz's, and misses e by more than 5 %."""
    got = {}
    for damping in ("none", "tsuji", "auto", "viscous"):
        sim = head_on(e=0.5, v=1.0, damping=damping)
        collide(sim, overlap_pair)
        got[damping] = sim.state.v[1, 0] - sim.state.v[0, 0]
    assert got["none"] == pytest.approx(1.0, rel=0.005)
    assert got["tsuji"] == pytest.approx(0.5, rel=0.02)
    assert got["auto"] == got["tsuji"]
    assert abs(got["viscous"] / 0.5 - 1.0) > 0.05


def test_damping_factors():
    """f(β) of each law: Tsuji -2 sqrt(5/6) β, viscous -2 β (ζ = -β of the oscillator
    whose restitution exp(-π ζ / sqrt(1 - ζ²)) is e), none 0."""
    for e in (0.2, 0.5, 0.9):
        b = damping_ratio(e)
        zeta = damping_factor(DAMPING["viscous"], b) / 2
        assert math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta)) == pytest.approx(e)
        assert damping_factor(DAMPING["tsuji"], b) == pytest.approx(-2 * math.sqrt(5 / 6) * b)
        assert damping_factor(DAMPING["none"], b) == 0.0


def test_auto_step_and_deepest_impact_follow_the_law():
    """dt = "auto" is π sqrt(m*/k) / steps_per_contact for Hooke, whatever E is; the
    impact check uses v sqrt(m*/k)."""
    sim = hooke(steps_per_contact=40)
    mstar = mass(7800.0, R) / 2
    assert sim.settings.shortest.t_c == pytest.approx(math.pi * math.sqrt(mstar / KN), rel=1e-12)
    assert sim.dt <= sim.settings.shortest.t_c / 40 * (1 + 1e-12)
    hz = head_on()
    es = effective_young(steel(), steel())
    assert hz.settings.shortest.t_c == pytest.approx(
        contact_time(NORMAL["hertz"], mstar, R / 2, es, 0.0, hz.settings.shortest.speed), rel=1e-12
    )
    assert max_overlap(NORMAL["hooke"], mstar, R / 2, es, KN, 2.0) == pytest.approx(
        2.0 * math.sqrt(mstar / KN)
    )
    with pytest.raises(ScenarioError, match="contact.normal_stiffness"):
        head_on(v=50.0, normal="hooke", normal_stiffness=10.0, max_speed=50.0)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_hooke_compression_energy_of_an_impact(integrator):
    """The damage accumulator takes the law's energy: ½ k δ_max² = ½ m* v² for an
    elastic head-on Hooke impact (0.5 %), split in halves between equal balls."""
    sim = hooke(v=1.0, integrator=integrator, steps_per_contact=100)
    sim.track_contacts = True
    collide(sim, overlap_pair)
    kinetic = 0.5 * (mass(7800.0, R) / 2) * 1.0
    ea, eb = sim.state.damage
    assert abs(ea + eb - kinetic) < 0.005 * kinetic
    assert ea == pytest.approx(eb, rel=1e-12)


def test_hooke_in_a_box_loses_no_energy_undamped():
    """Twenty undamped, frictionless Hooke balls in a rotating-free box under gravity:
    kinetic + potential + spring energy stays within 0.5 % over 4 000 steps."""
    from millsim.engine.observers import energies

    rng = np.random.default_rng(3)
    mats = [steel(e=1.0, mu=0.0), steel("wall", e=1.0, mu=0.0)]
    xs = [(-0.15 + 0.05 * (k % 7), -0.15 + 0.05 * (k // 7)) for k in range(20)]
    ps = [Particle("steel", R, x, tuple(rng.normal(0, 0.3, 2))) for x in xs]
    from helpers import scenario

    sim = Simulation(
        scenario(
            mats,
            ps,
            [box()],
            gravity=(0.0, -9.81),
            normal="hooke",
            normal_stiffness=KN,
            damping="none",
        )
    )
    e0 = sum(energies(sim))
    sim.advance(4000)
    assert sum(energies(sim)) == pytest.approx(e0, rel=0.005)


def test_bad_normal_and_damping_keys():
    """The keys of the two slots are checked before anything runs, naming the key."""
    base = {
        "materials": [
            {
                "name": "s",
                "density": 7800.0,
                "youngs_modulus": 1e8,
                "poisson_ratio": 0.3,
                "restitution": 0.5,
            }
        ],
        "particles": [{"material": "s", "radius": 0.01, "position": [0.0, 0.0]}],
        "simulation": {"dt": 1e-5, "duration": 0.01},
    }
    cases = [
        ({"normal": "hooke"}, "contact.normal_stiffness = None: required"),
        ({"normal_stiffness": 1e5}, 'contact.normal_stiffness.*normal = "hooke"'),
        ({"normal": "hooke", "normal_stiffness": -1.0}, "contact.normal_stiffness"),
        ({"damping": "rayleigh"}, "contact.damping.*'tsuji'"),
        ({"normal": "jkr"}, "contact.normal.*'hooke'"),
    ]
    for contact, pattern in cases:
        with pytest.raises(ScenarioError, match=pattern):
            Scenario.from_dict({**base, "contact": contact})
    ok = Scenario.from_dict({**base, "contact": {"normal": "hooke", "normal_stiffness": 1e5}})
    assert ok.contact.resolved_damping() == "viscous"
    assert Scenario.from_dict(base).contact.resolved_damping() == "tsuji"
