"""Breakage results an engineer can trust (docs/model.md §6): growth that stores no
energy at any stiffness, elastic impacts whose energy never rises through breakage,
Vogel & Peukert's law with its size effect, and the ore's energy books."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import box, scenario, steel

from millsim import Particle, Simulation
from millsim.breakage.laws import bond_energy, vogel_peukert_probability
from millsim.cli import ore_line
from millsim.engine.events import ContactEndFilter
from millsim.engine.observers import energies
from millsim.runner import run_simulation
from millsim.scenario.breakage import Breakage


def ore_material(E: float = 5e7, e: float = 0.5, mu: float = 0.3, **bk):
    spec = {"min_energy": 0.01, "selection": 50.0, "min_size": 0.006, **bk}
    if spec.get("model") == "vogel-peukert":
        spec = {k: v for k, v in spec.items() if k not in ("min_energy", "selection")}
    return dataclasses.replace(
        steel("ore", e=e, mu=mu, rho=2700.0, E=E, nu=0.25), breakage=Breakage(**spec)
    )


def crowd(E: float, duration: float = 0.06, frames: float | None = None, **bk) -> Simulation:
    """20 ore balls of 20 mm flying about at 3 m/s in a box without gravity (a frame
    every ``frames`` s if given)."""
    rng = np.random.default_rng(0)
    ps = [
        Particle(
            "ore",
            0.01,
            (-0.12 + 0.06 * (k % 5), -0.12 + 0.06 * (k // 5)),
            tuple(rng.normal(0, 3.0, 2)),
        )
        for k in range(20)
    ]
    scn = scenario(
        [ore_material(E, **bk), steel("wall", E=E)], ps, [box(half=0.16)], duration=duration
    )
    if frames is not None:
        scn = dataclasses.replace(
            scn, output=dataclasses.replace(scn.output, frame_interval=frames)
        )
    return Simulation(scn)


def kinetic(sim: Simulation) -> float:
    s = sim.state
    return 0.5 * float(np.sum(s.mass * np.sum(s.v**2, axis=1)) + np.sum(s.inertia * s.w**2))


@pytest.mark.parametrize("E", [5e7, 5e9])
def test_growth_stores_no_energy_at_softened_and_real_stiffness(E):
    """The daughters grow into free space only: the energy the growth stores stays
    below 1e-6 of the crowd's kinetic energy whether the moduli are 5e7 or 5e9 Pa
    (the measured shares are 0 to round-off), and the daughters do grow."""
    sim = crowd(E)
    ke0 = kinetic(sim)
    run_simulation(sim)
    b = sim.plugins["breakage"]
    assert len(b.events["time"]) > 20
    assert abs(b.growth_energy_J) <= 1e-6 * ke0, (b.growth_energy_J, ke0)
    born = len(b.daughter_ids)
    assert len(b.growing["id"]) < 0.7 * born  # most daughters have reached their size


def test_elastic_impacts_on_an_anvil_never_raise_the_energy():
    """Rows of ore particles thrown at a stiff anvil, restitution 1, no friction, no
    gravity: kinetic + elastic energy plus what the events took out (fines, the
    parent's contacts: ``removed_energy``) never rises above its start by more than
    1e-4 of itself, through every breakage event and every growth step."""
    ps = [
        Particle(
            "ore", 0.01, (-0.12 + 0.03 * (k % 9), -0.05 + 0.03 * (k // 9)), (0.0, -1.0 - 0.04 * k)
        )
        for k in range(27)
    ]
    mats = [
        ore_material(5e8, e=1.0, mu=0.0, min_energy=0.2, selection=5.0),
        steel("anvil", e=1.0, mu=0.0, E=5e9),
    ]
    # (the default contact models, with no friction and no rolling friction: no other
    # kernel to compile)
    sim = Simulation(scenario(mats, ps, [box("anvil", half=0.16)], duration=0.2))
    e0 = sum(energies(sim))
    worst = -math.inf
    while sim.time < 0.2:
        sim.advance(25)
        worst = max(worst, sum(energies(sim)) + sim.removed_energy - e0)
    assert len(sim.plugins["breakage"].events["time"]) > 10
    assert worst <= 1e-4 * e0, worst / e0


def impacts(x: float, w: float, n: int, seed: int, **bk) -> int:
    """How many of n fresh ore particles of diameter ``x`` [m] one stressing event of
    specific energy ``w`` [J/kg] each breaks."""
    r = 0.5 * x
    ps = [
        Particle("ore", r, (-0.14 + 0.028 * (k % 11), -0.14 + 0.028 * (k // 11))) for k in range(n)
    ]
    mat = ore_material(model="vogel-peukert", min_size=0.5 * x, **bk)
    sim = Simulation(scenario([mat, steel("wall")], ps, [box(half=0.16)], seed=seed))
    sim.advance(1)
    s = sim.state
    i = np.arange(n)
    sim.plugins["breakage"].on_contact_end(
        sim, {"particle": i, "id": s.ids[i], "energy_J": w * s.mass[i]}
    )
    return len(sim.plugins["breakage"].events["time"])


@pytest.mark.parametrize("x", [0.01, 0.02])
def test_vogel_peukert_fractions_for_two_sizes_follow_the_law(x):
    """At one specific energy (60 J/kg) the larger particle breaks more often (its
    threshold x_w_min/x is lower, its f_mat x higher): each fraction within the
    binomial 3 σ of P = 1 − exp(−f_mat x (W − x_w_min/x))."""
    kw = {"f_mat": 1.0, "x_w_min": 0.3}
    n, w = 121, 60.0
    broken = sum(impacts(x, w, n, seed, **kw) for seed in range(3))
    p = vogel_peukert_probability(Breakage(model="vogel-peukert", **kw), x, w)
    assert p == pytest.approx(-math.expm1(-1.0 * x * (w - 0.3 / x)))
    total = 3 * n
    sigma = math.sqrt(total * p * (1 - p))
    assert abs(broken - total * p) <= 3 * sigma, (broken, total * p, sigma)


def test_vogel_peukert_events_below_their_threshold_never_break():
    """Many stressing events below W_min = x_w_min / x add nothing (the seed's
    exponential law would sum them and break every particle)."""
    kw = {"f_mat": 1.0, "x_w_min": 0.3}  # W_min = 30 J/kg at 10 mm
    assert sum(impacts(0.01, 29.0, 121, seed, **kw) for seed in range(5)) == 0
    sim = crowd(5e7, duration=0.03, model="vogel-peukert", f_mat=1.0, x_w_min=1e6)
    run_simulation(sim)
    assert sim.plugins["breakage"].events["time"] == [] and sim.state.damage.sum() > 0


def test_bond_energy_and_the_ore_books():
    # W = 10 Wi (1/sqrt(P80) - 1/sqrt(F80)), sizes in µm
    assert bond_energy(12.8, 0.012, 0.006) == pytest.approx(
        10 * 12.8 * (1 / math.sqrt(6000) - 1 / math.sqrt(12000)), rel=1e-12
    )
    sim = crowd(5e7, duration=0.04, bond_work_index=12.8)
    s = run_simulation(sim)
    b = sim.plugins["breakage"]
    feed = s["ore_feed_mass_kg"]
    assert s["f80_m"] <= 0.02 and s["p80_m"] < s["f80_m"]
    assert s["bond_energy_kWh_per_t"] == pytest.approx(bond_energy(12.8, s["f80_m"], s["p80_m"]))
    # absorbed: the ore's share of every ended contact, the broken parents' included
    absorbed = float(sim.state.damage.sum()) + b.absorbed_broken_J
    assert s["ore_absorbed_kWh_per_t"] == pytest.approx(absorbed / 3.6e6 / (feed / 1e3))
    assert b.absorbed_broken_J >= sum(b.events["energy_J"]) - 1e-15 > 0
    # a static box does no work: no energy per tonne, no fraction
    assert s["specific_energy_kWh_per_t"] == 0.0 and s["breakage_energy_fraction"] is None
    text = ore_line(s)
    assert text.startswith(f"ore: {s['breakage_events']} events, P80 20.0 → ")
    assert "Bond" in text and "Wi 12.8" in text


def test_top_size_kinetics_fits_first_order_decay(tmp_path):
    """The mass left in the top size class, from the frames, and its first-order rate
    S by least squares on ln m through the origin (m(0) = 1)."""
    import millsim
    from millsim.viz.plot import top_size_kinetics

    sim = crowd(5e7, duration=0.05, frames=0.005)
    run_simulation(sim, out=tmp_path / "run")
    res = millsim.results.load(tmp_path / "run")
    fig, rate = top_size_kinetics(res, tmp_path / "k.png")
    assert fig.exists() and rate > 0
    t = np.array([fr.time - res.frames[0].time for fr in res.frames])
    left = []
    for fr in res.frames:
        d = np.cbrt(6.0 * fr.masses / (np.pi * 2700.0))
        left.append(fr.masses[d >= 0.02 / math.sqrt(2.0) * (1 - 1e-9)].sum())
    left = np.array(left) / left[0]
    ok = left > 0
    assert rate == pytest.approx(-np.sum(t[ok] * np.log(left[ok])) / np.sum(t[ok] ** 2))
    assert left[-1] < 1.0


def test_books_that_do_not_close_carry_warnings():
    """An energy balance off by more than 3 % of the shell's work, and a growth energy
    above 1e-3 of the walls' work, each give a warning naming the figure; books that
    close give none."""
    from millsim.runner.summary import book_warnings as warn

    assert (
        warn({"energy_balance_error": -0.029, "breakage_growth_energy_J": 1e-4, "wall_work_J": 1.0})
        == []
    )
    (w,) = warn({"energy_balance_error": -0.83})
    assert "-83.0 %" in w and "newmark-iterative" in w
    (w,) = warn({"breakage_growth_energy_J": 2.1, "wall_work_J": 0.9})
    assert "2.1 J" in w and "0.001" in w
    assert (
        warn({"energy_balance_error": None, "wall_work_J": 0.0, "breakage_growth_energy_J": 1.0})
        == []
    )


def test_the_vogel_peukert_gate_changes_nothing_but_the_stops():
    """The kernel sends Python only the contact ends above x_w_min / x; with the gate
    lifted every ore contact end comes, and the run is the same bit for bit."""
    runs = []
    for lift in (False, True):
        sim = crowd(5e7, duration=0.06, model="vogel-peukert", f_mat=50.0, x_w_min=0.02)
        seen: list[int] = []
        # a subscription of its own to the ore lifts the gate (every end comes); one to
        # no material sees what the breakage law's gate lets through
        ore = [mat.breakage is not None for mat in sim.scenario.materials]
        which = ContactEndFilter.every(ore if lift else [False] * len(ore))
        sim.on_contact_end(lambda s_, ended, seen=seen: seen.append(len(ended["id"])), which)
        run_simulation(sim)
        runs.append((sim, sum(seen)))
    (a, ends_a), (b, ends_b) = runs
    assert len(a.plugins["breakage"].events["time"]) > 5 and ends_b > ends_a
    assert a.plugins["breakage"].events == b.plugins["breakage"].events
    for k in ("ids", "x", "v", "radius", "mass", "damage"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k


def test_velocity_verlet_with_breakage_resolves_the_nip_of_the_smallest_daughter():
    """dt "auto" with velocity Verlet and breakage covers a daughter of min_size nipped
    between two of the heaviest particles: half the period π √(m / 2k) of the daughter
    between two Hertz springs as stiff as the heavy pair's overlap makes them;
    newmark-iterative keeps the impact time."""
    from millsim.engine.timestep import hertz_max_overlap, hertz_nip_time

    m, M, R, E, v = 1e-4, 0.25, 0.0018, 2e9, 3.0
    delta = (15 * (M / 2) * v**2 / (16 * E * math.sqrt(R))) ** 0.4
    assert hertz_max_overlap(M / 2, R, E, v) == pytest.approx(delta, rel=1e-12)
    k = 2 * E * math.sqrt(R * delta)
    assert hertz_nip_time(m, R, E, M, v) == pytest.approx(math.pi * math.sqrt(m / (2 * k)))
    ball = steel("ball", E=5e8)
    ps = [
        Particle("ball", 0.02, (-0.05, 0.0)),
        Particle("ball", 0.02, (0.05, 0.0)),
        Particle("ore", 0.005, (0.0, 0.0)),
    ]
    sims = {}
    for integrator in ("velocity-verlet", "newmark-iterative"):
        sims[integrator] = Simulation(
            scenario(
                [ore_material(5e8), ball, steel("wall")],
                ps,
                [box(half=0.16)],
                integrator=integrator,
            )
        )
    vv, nm = sims["velocity-verlet"], sims["newmark-iterative"]
    assert "nipped between two ball" in vv.settings.shortest.what
    assert "nipped" not in nm.settings.shortest.what and vv.dt < nm.dt


def test_a_nip_too_deep_for_the_contact_laws_is_warned_of_before_the_run():
    """The smallest daughter nipped between two of the heaviest balls at the expected
    speed: pressed deeper than 25 % of its radius at soft moduli (a warning naming the
    nip), not at stiff ones."""
    from millsim.contact.pairs import effective_young
    from millsim.engine.timestep import hertz_max_overlap, nip_overlap

    ps = [
        Particle("ball", 0.03, (-0.06, 0.0)),
        Particle("ball", 0.03, (0.07, 0.0)),
        Particle("ore", 0.005, (0.0, 0.0)),
    ]
    found = {}
    for E in (5e6, 5e10):
        mats = [ore_material(E), steel("ball", E=E), steel("wall", E=E)]
        sim = Simulation(scenario(mats, ps, [box(half=0.16)], gravity=(0.0, -9.81)))
        found[E] = [w for w in sim.settings.warnings if "nipped between two ball" in w]
        deep = nip_overlap(
            sim.scenario.materials, {0: 0.003}, {1: 0.03}, sim.settings.expected_speed
        )
        m_ball = 4 / 3 * math.pi * 7800.0 * 0.03**3
        e_star = effective_young(mats[0], mats[1])
        assert deep.ratio == pytest.approx(
            hertz_max_overlap(m_ball / 2, 0.003 * 0.03 / 0.033, e_star, sim.settings.expected_speed)
            / 0.003
        )
    assert len(found[5e6]) == 1 and "of its radius" in found[5e6][0]
    assert found[5e10] == []
