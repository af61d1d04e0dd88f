"""Ore breakage (docs/model.md §6): the books of every event, the statistics of the
decision and of the fragments, reproducibility, and the refusal of bad parameters."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import INTEGRATORS, box, scenario, steel

from millsim import Material, Particle, Scenario, ScenarioError, Simulation
from millsim.breakage.laws import count_distribution, probability
from millsim.engine.events import ContactEndFilter
from millsim.runner import run_simulation
from millsim.scenario.breakage import Breakage

# 99.9 % quantiles of the chi-square distribution by degrees of freedom
CHI2_999 = {1: 10.83, 2: 13.82, 3: 16.27, 4: 18.47, 5: 20.52, 6: 22.46}


def ore(**bk) -> Material:
    spec = {"min_energy": 0.01, "selection": 50.0, "min_size": 0.006, **bk}
    if spec.get("model") == "tavares":
        spec = {k: v for k, v in spec.items() if k not in ("min_energy", "selection")}
    return dataclasses.replace(
        steel("ore", e=0.5, mu=0.3, rho=2700.0, E=5e7, nu=0.25), breakage=Breakage(**spec)
    )


def crowd(
    n=20, speed=3.0, duration=0.1, seed=0, integrator="newmark-iterative", **bk
) -> Simulation:
    """``n`` ore balls flying about in a box without gravity: hundreds of breakage events
    in 0.1 s (a low threshold, a high selection)."""
    rng = np.random.default_rng(0)
    ps = [
        Particle(
            "ore",
            0.01,
            (-0.12 + 0.06 * (k % 5), -0.12 + 0.06 * (k // 5)),
            tuple(rng.normal(0, speed, 2)),
        )
        for k in range(n)
    ]
    return Simulation(
        scenario(
            [ore(**bk), steel("wall")],
            ps,
            [box(half=0.16)],
            duration=duration,
            seed=seed,
            integrator=integrator,
        )
    )


def books(sim: Simulation) -> tuple[float, np.ndarray, float]:
    """(particle mass + fines [kg], particle momentum + the fines' [kg m/s], kinetic +
    elastic energy [J]) now."""
    s, b = sim.state, sim.plugins["breakage"]
    ke = 0.5 * float(np.sum(s.mass * np.sum(s.v**2, axis=1)) + np.sum(s.inertia * s.w**2))
    return (
        float(s.mass.sum()) + float(b.fines_kg.sum()),
        s.mass @ s.v + b.fines_momentum,
        ke + sim.elastic_energy(),
    )


def test_every_event_keeps_mass_and_momentum_and_creates_no_energy(monkeypatch):
    sim = crowd()
    b = sim.plugins["breakage"]
    seen = []
    replace = type(b).replace

    def checked(self, sim_, i, rng, e_k=math.nan):
        before = books(sim_)
        replace(self, sim_, i, rng, e_k)
        after = books(sim_)
        seen.append((before, after))

    monkeypatch.setattr(type(b), "replace", checked)
    m0 = books(sim)[0]
    run_simulation(sim)
    assert len(seen) > 100
    for (m_a, p_a, e_a), (m_b, p_b, e_b) in seen:
        assert abs(m_b - m_a) <= 1e-15 * m_a
        assert np.abs(p_b - p_a).max() <= 1e-12 * max(np.abs(p_a).max(), 1e-3)
        assert e_b <= e_a + 1e-9 + 1e-12 * e_a
    assert abs(books(sim)[0] - m0) <= 1e-12 * m0
    ev = b.events
    assert len(ev["time"]) == len(seen)
    # ids never repeat; every daughter id is a new one
    ids = sim.state.ids.tolist()
    assert len(set(ids)) == len(ids) and len(set(b.daughter_ids)) == len(b.daughter_ids)
    assert min(b.daughter_ids) >= 20
    assert sum(ev["fines"]) > 0 and b.fines_kg[0] > 0


def impacts(spec_kw: dict, energy: float, n: int = 121, seed: int = 0) -> Simulation:
    """n fresh ore particles of 20 mm (far apart, at rest) given the accumulated specific
    energy ``energy`` [J/kg] and one contact end each of that specific energy."""
    ps = [
        Particle("ore", 0.01, (-0.14 + 0.028 * (k % 11), -0.14 + 0.028 * (k // 11)))
        for k in range(n)
    ]
    sim = Simulation(scenario([ore(**spec_kw), steel("wall")], ps, [box(half=0.16)], seed=seed))
    sim.advance(1)
    s = sim.state
    s.damage[:] = energy * s.mass
    i = np.arange(n)
    sim.plugins["breakage"].on_contact_end(
        sim, {"particle": i, "id": s.ids[i], "energy_J": energy * s.mass[i]}
    )
    return sim


def decide(spec_kw: dict, energy: float, n: int, seed: int = 0) -> int:
    """How many of ``impacts``' particles break."""
    return len(impacts(spec_kw, energy, n, seed).plugins["breakage"].events["time"])


@pytest.mark.parametrize("energy", [0.0, 0.012, 0.02, 0.04, 0.1])
def test_breakage_fraction_is_within_the_binomial_band_of_p(energy):
    kw = {"min_energy": 0.01, "selection": 40.0}
    n = 121
    broken = sum(decide(kw, energy, n, seed) for seed in range(3))
    p = float(probability(Breakage(**kw), energy))
    total = 3 * n
    sigma = math.sqrt(total * p * (1 - p))
    assert abs(broken - total * p) <= 3 * sigma + 1e-9, (broken, total * p, sigma)


def test_fragment_counts_follow_the_configured_distribution():
    kw = {
        "min_energy": 0.0,
        "selection": 1e9,
        "fragments_mean": 4.0,
        "fragments_sd": 1.3,
        "min_size": 0.001,
    }
    counts = np.zeros(8)
    for seed in range(5):
        ev = impacts(kw, 1.0, seed=seed).plugins["breakage"].events
        for k in (np.asarray(ev["daughters"]) + np.asarray(ev["fines"])).astype(int):
            counts[k] += 1
    expected = count_distribution(Breakage(**kw)) * counts.sum()
    use = expected > 0
    assert counts[~use].sum() == 0 and counts.sum() == 605
    chi2 = float(np.sum((counts[use] - expected[use]) ** 2 / expected[use]))
    assert chi2 < CHI2_999[int(use.sum()) - 1], (counts, expected)


def test_random_split_keeps_volume_and_draws_other_sizes():
    sim = crowd(split="random", duration=0.05)
    run_simulation(sim)
    ev = sim.plugins["breakage"].events
    assert len(ev["time"]) > 10
    d, w = sim.plugins["breakage"].ore_sizes(sim)
    assert len(set(np.round(d, 12).tolist())) > 5  # unequal daughters
    feed = float(sim.plugins["breakage"].feed_kg[0])
    assert abs(w.sum() + sim.plugins["breakage"].fines_kg[0] - feed) <= 1e-12 * feed


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_runs_with_breakage_reproduce_and_resume_bit_for_bit(tmp_path, integrator):
    def make():
        return crowd(duration=0.04, integrator=integrator)

    a, b = make(), make()
    sa, sb = run_simulation(a), run_simulation(b)
    assert sa["breakage_events"] == sb["breakage_events"] > 10
    for k in ("ids", "x", "v", "damage", "radius", "mass"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k
    # stopped at a checkpoint and resumed in a fresh simulation
    from millsim.io import checkpoint

    c = make()
    c.advance(round(0.02 / c.dt))
    checkpoint.save(c, tmp_path / "ck.h5", {})
    d = make()
    checkpoint.restore(d, tmp_path / "ck.h5")
    for sim in (c, d):
        sim.advance(round(0.04 / sim.dt) - sim.state.step)
    assert (
        len(c.plugins["breakage"].events["time"]) == len(d.plugins["breakage"].events["time"]) > 5
    )
    for k in ("ids", "x", "v", "damage", "radius"):
        assert np.array_equal(getattr(c.state, k), getattr(d.state, k)), k
    assert c.plugins["breakage"].growing == d.plugins["breakage"].growing


def test_a_run_with_breakage_writes_its_events_and_summary(tmp_path):
    import h5py

    import millsim

    sim = crowd(duration=0.05)
    s = run_simulation(sim, out=tmp_path / "run")
    for key in (
        "breakage_events",
        "ore_mass_kg",
        "fines_mass_kg",
        "p80_m",
        "p50_m",
        "specific_energy_kWh_per_t",
    ):
        assert key in s
    assert s["p50_m"] <= s["p80_m"] <= 0.02
    assert abs(s["ore_mass_kg"] + s["fines_mass_kg"] - s["ore_feed_mass_kg"]) < 1e-12
    with h5py.File(tmp_path / "run" / "results.h5") as f:
        g = f["breakage"]
        assert len(g["parent_id"]) == s["breakage_events"]
        assert g["daughter_start"][-1] == len(g["daughter_ids"])
        parents = g["parent_id"][:]
    res = millsim.results.load(tmp_path / "run")
    last = res.frames[-1]
    assert len(set(last.ids.tolist())) == len(last.ids)  # ids never repeat
    assert not set(last.ids.tolist()) & set(parents.tolist())  # parents are gone
    assert set(res.frames[0].ids.tolist()) == set(range(20))
    assert res.series["breakage_events"][-1] <= s["breakage_events"]
    assert np.all(np.diff(res.series["breakage_events"]) >= 0)


BAD = [
    ({"min_energy": -1.0}, "breakage.min_energy"),
    ({"selection": 0.0}, "breakage.selection"),
    ({"fragments_min": 1}, "breakage.fragments_min"),
    ({"fragments_max": 8}, "breakage.fragments_max"),
    ({"fragments_min": 5, "fragments_max": 3}, "breakage.fragments_min"),
    ({"model": "weibull"}, "breakage.model"),
    ({"min_size": 0.05}, "breakage.min_size"),
    ({"split": "halves"}, "breakage.split"),
    ({"colour": 1}, "breakage"),
    # Vogel & Peukert's law and Bond's work index (the other law's keys dropped)
    ({"model": "vogel-peukert", "f_mat": 1.0}, "breakage.x_w_min"),
    ({"model": "vogel-peukert", "f_mat": 0.0, "x_w_min": 1.0}, "breakage.f_mat"),
    (
        {"model": "vogel-peukert", "f_mat": 1.0, "x_w_min": 1.0, "min_energy": 2.0},
        "breakage.min_energy",
    ),
    ({"f_mat": 1.0}, "breakage.f_mat"),
    (
        {"model": "vogel-peukert", "f_mat": 1.0, "x_w_min": 1.0, "energy": "absolute"},
        "breakage.energy",
    ),
    ({"bond_work_index": -3.0}, "breakage.bond_work_index"),
]


@pytest.mark.parametrize("change,key", BAD)
def test_bad_breakage_parameters_are_refused_in_one_line(change, key):
    d = {
        "materials": [
            {
                "name": "ore",
                "density": 2700.0,
                "youngs_modulus": 5e7,
                "poisson_ratio": 0.25,
                "restitution": 0.3,
                "breakage": {
                    **(
                        {}
                        if change.get("model") == "vogel-peukert"
                        else {"min_energy": 2.0, "selection": 0.5}
                    ),
                    **change,
                },
            }
        ],
        "particles": [{"material": "ore", "radius": 0.01, "position": [0.0, 0.0]}],
    }
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(d)
    assert key in str(err.value) and "\n" not in str(err.value)


def test_report_shows_the_size_distribution_and_the_breakage_rate(tmp_path):
    from millsim.results import load
    from millsim.viz import plot
    from millsim.viz.report import report

    run_simulation(crowd(duration=0.05), out=tmp_path / "run")
    page = report(tmp_path / "run", animation=False).read_text()
    for caption in ("ore size distribution", "breakage rate by size", "coloured by damage"):
        assert caption in page
    res = load(tmp_path / "run")
    last = res.frames[-1]
    d = np.cbrt(6 * last.masses / (np.pi * 2700.0))
    assert np.all(d >= 0.006 - 1e-12)  # no daughter below min_size stays (fines leave)
    assert np.all(2 * last.radii <= d + 1e-12)  # a growing one is smaller in contact
    plot.size_distribution(res, tmp_path / "psd.png")


def test_ore_by_mass_and_by_ore_to_voids_ratio():
    from millsim.scenario.mill import PACKING_2D, charge_counts

    def mill(ore: dict) -> Scenario:
        return Scenario.from_dict(
            {
                "materials": [
                    {
                        "name": "steel",
                        "density": 7800.0,
                        "youngs_modulus": 2e9,
                        "poisson_ratio": 0.3,
                        "restitution": 0.5,
                    },
                    {
                        "name": "ore",
                        "density": 2700.0,
                        "youngs_modulus": 5e8,
                        "poisson_ratio": 0.25,
                        "restitution": 0.3,
                        "breakage": {"min_energy": 20.0, "selection": 0.05, "min_size": 0.004},
                    },
                ],
                "mill": {"diameter": 0.5, "material": "steel", "speed_fraction": 0.75},
                "charge": [
                    {"material": "steel", "fill_fraction": 0.3, "diameters": [0.02]},
                    {"material": "ore", "diameters": [0.012], **ore},
                ],
            }
        )

    balls, ore = charge_counts(mill({"mass": 0.5}))
    assert ore == round(0.5 / (2700.0 * math.pi / 6 * 0.012**3))
    balls, ore = charge_counts(mill({"voids_filling": 1.0}))
    expected = 1.0 * (1 - PACKING_2D) * balls * 0.02**2 / 0.012**2
    assert ore == round(expected) and ore > 10
    for bad in ({"mass": 0.5, "count": 3}, {}):
        with pytest.raises(ScenarioError, match="exactly one of"):
            mill(bad)
    with pytest.raises(ScenarioError, match="charge\\[0\\].voids_filling"):
        Scenario.from_dict(
            {
                **mill({"count": 3}).to_dict(),
                "charge": [{"material": "ore", "voids_filling": 1.0, "diameters": [0.012]}],
            }
        )


def test_contact_ends_below_the_threshold_do_not_stop_the_loop_and_change_nothing():
    """The loop stops only for contact ends of particles at or above E_min (below it
    P = 0): the same run, bit for bit, as one stopped at every ore contact end."""
    runs = []
    for gate in (True, False):
        sim = crowd(duration=0.06, min_energy=0.5, selection=5.0)
        if not gate:  # (a second subscription to the ore lifts the gate: every end comes)
            ore = [mat.breakage is not None for mat in sim.scenario.materials]
            sim.on_contact_end(lambda s, e: None, ContactEndFilter.every(ore))
        stops = []
        handle = sim._handle_events
        sim._handle_events = lambda h=handle, k=stops: (k.append(1), h())
        sim.advance(round(0.06 / sim.dt))
        runs.append((sim, len(stops)))
    (a, na), (b, nb) = runs
    assert (
        len(a.plugins["breakage"].events["time"]) == len(b.plugins["breakage"].events["time"]) > 5
    )
    assert na < nb
    for k in ("ids", "x", "v", "damage"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k


# ------------------------------------------------------------------ the Tavares law
TAVARES = {
    "model": "tavares",
    "e_inf": 20.0,
    "d0": 0.01,
    "phi": 1.0,
    "sigma": 0.6,
    "e_max_ratio": 8.0,
    "gamma": 2.0,
    "t10_a": 0.45,
    "t10_b": 0.8,
    "min_size": 0.002,
}


@pytest.mark.parametrize("energy", [10.0, 30.0, 60.0, 150.0])
def test_tavares_breaks_within_the_binomial_band_of_its_log_normal(energy):
    from millsim.breakage.laws import tavares_probability

    broken = sum(
        len(impacts(TAVARES, energy, seed=seed).plugins["breakage"].events["time"])
        for seed in range(3)
    )
    p = tavares_probability(Breakage(**TAVARES), 0.02, energy)
    total = 3 * 121
    sigma = math.sqrt(total * p * (1 - p))
    assert 0.0 < p < 1.0
    assert abs(broken - total * p) <= 3 * sigma, (broken, total * p, sigma)


def test_tavares_progeny_passes_t10_at_a_tenth_of_the_size():
    """min_size = d/10: the fines (the family's mass below it) are t10 of the parent."""
    from millsim.breakage.laws import tavares_e50

    spec = Breakage(**TAVARES)
    sim = impacts(TAVARES, 200.0)
    ev = sim.plugins["breakage"].events
    assert len(ev["time"]) > 100
    mass = 2700.0 * math.pi / 6 * 0.02**3
    t10 = 0.45 * (1 - math.exp(-0.8 * 200.0 / tavares_e50(spec, 0.02)))
    np.testing.assert_allclose(ev["t10"], t10, rtol=1e-12)
    share = np.asarray(ev["fines_kg"]) / mass
    whole = np.asarray(ev["fines"]) == 0  # (no daughter of its own fell below min_size)
    assert whole.sum() > 50
    np.testing.assert_allclose(share[whole], t10, rtol=1e-9)
    assert np.all(share[~whole] > t10)


def test_tavares_impacts_below_the_strength_weaken_the_particle():
    from millsim.breakage.laws import tavares_damage

    spec = Breakage(**TAVARES)
    sim = impacts(TAVARES, 1.0)  # far below every strength: none breaks
    s = sim.state
    assert len(sim.plugins["breakage"].events["time"]) == 0 and np.all(s.strength > 0)
    before = s.strength.copy()
    i = np.arange(sim.n_particles)
    sim.plugins["breakage"].on_contact_end(
        sim, {"particle": i, "id": s.ids[i], "energy_J": 2.0 * s.mass}
    )
    for e_m, after in zip(before, s.strength, strict=True):
        d = tavares_damage(spec, 2.0, e_m)
        g = spec.gamma
        assert d == pytest.approx(
            (2 * g / (2 * g - 5 * d + 5) * 2.0 / e_m) ** (2 * g / 5), abs=1e-12
        )
        assert after == pytest.approx(e_m * (1 - d), rel=1e-12) and 0 < d < 1


@pytest.mark.parametrize("gamma,share,impacts_to_break", [(5.0, 0.1, 113), (5.0, 0.05, 450)])
def test_tavares_damage_needs_the_published_number_of_impacts(gamma, share, impacts_to_break):
    """Equal impacts, each of a share of the particle's first fracture energy, weaken it
    by Tavares's damage until one reaches what is left: at γ = 5, the 113th at 10 % and
    the 450th at 5 % (the counts quoted with the real-ore data the breakage is checked
    against, for Tavares & King's 2002 law), where summing the energies would break it
    at the 10th and the 20th."""
    from millsim.breakage.laws import tavares_damage, tavares_damages

    spec = Breakage(**{**TAVARES, "gamma": gamma})
    e_m, n = 1.0, 0
    while True:
        n += 1
        if share >= e_m:
            break
        d = tavares_damage(spec, share, e_m)
        assert d == pytest.approx(float(tavares_damages(spec, np.array([share / e_m]))[0]))
        e_m *= 1.0 - d
    assert n == impacts_to_break


def test_a_run_with_the_tavares_law_keeps_its_books():
    kw = {k: v for k, v in TAVARES.items() if k != "min_size"}
    sim = crowd(
        duration=0.05, min_energy=None, selection=None, min_size=0.006, **{**kw, "e_inf": 0.5}
    )
    m0 = float(sim.state.mass.sum())
    s = run_simulation(sim)
    assert s["breakage_events"] > 10
    assert abs(s["ore_mass_kg"] + s["fines_mass_kg"] - m0) <= 1e-12 * m0


@pytest.mark.parametrize(
    "change,key",
    [
        ({"gamma": 0.0}, "breakage.gamma"),
        ({"gamma": 25.0}, "breakage.gamma"),
        ({"e_max_ratio": 1.0}, "breakage.e_max_ratio"),
        ({"min_energy": 2.0}, "breakage.min_energy"),
        ({"t10_b": None}, "breakage.t10_b"),
        ({"energy": "absolute"}, "breakage.energy"),
    ],
)
def test_bad_tavares_parameters_are_refused_in_one_line(change, key):
    bk = {**TAVARES, **change}
    bk = {k: v for k, v in bk.items() if v is not None}
    d = {
        "materials": [
            {
                "name": "ore",
                "density": 2700.0,
                "youngs_modulus": 5e7,
                "poisson_ratio": 0.25,
                "restitution": 0.3,
                "breakage": bk,
            }
        ],
        "particles": [{"material": "ore", "radius": 0.01, "position": [0.0, 0.0]}],
    }
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(d)
    assert key in str(err.value) and "\n" not in str(err.value)
