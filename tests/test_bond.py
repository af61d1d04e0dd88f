"""The virtual Bond test: the locked cycles against the steady state worked by hand,
the capture model's rates against their formula, the recorded collisions against the
impact energy of a known collision, and ``millsim bond`` as a user runs it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_breakage import TAVARES

from millsim.breakage.laws import tavares_probability, vogel_peukert_probability
from millsim.pbm.batch import BatchGrinding
from millsim.pbm.bond import bond_classes, gaudin_feed, locked_cycle, work_index
from millsim.pbm.capture import capture_rates, law_probability
from millsim.scenario.breakage import Breakage

VP = {"model": "vogel-peukert", "f_mat": 0.273, "x_w_min": 0.34}


def test_the_locked_cycles_reach_the_steady_state_worked_by_hand():
    """Two classes (oversize, and the undersize as the sink), first-order breakage S of
    the oversize: at steady state the mill holds M = O0 + u U at a cycle's start (u the
    feed's undersize share, U = M / 3.5 the undersize taken off), grinds O0 down to
    M − U in t = ln(O0 / (M − U)) / S, so Gbp = (1 − u) U / (t rpm / 60).  The cycles
    converge to it within their 0.5 % tolerance, at 250 % circulating load."""
    sizes = np.array([0.3e-3, 0.15e-3])
    s = 0.02  # 1/s
    g = BatchGrinding(sizes, [s, 0.0], [[0.0, 0.0], [1.0, 0.0]])
    u, m = 0.2, 1000.0
    lc = locked_cycle(g, [1 - u, u], m, 0.15e-3)
    under = m / 3.5
    t = math.log((m - u * under) / (m - under)) / s
    want = (1 - u) * under / (t * 70.0 / 60.0)
    assert lc.converged and abs(lc.gbp_g / want - 1) < 0.005, (lc.gbp_g, want)
    assert lc.circulating_load[-1] == pytest.approx(2.5, rel=0.01)


def test_the_bond_classes_and_feed():
    x = bond_classes(150e-6)
    assert x[0] >= 3.36e-3 > x[1] and np.any(np.isclose(x, 150e-6, rtol=1e-12))
    np.testing.assert_allclose(x[:-1] / x[1:], math.sqrt(2), rtol=1e-12)
    f = gaudin_feed(x)
    assert f.sum() == pytest.approx(1.0) and np.all(f >= 0)
    # the feed passes (x / 3.36 mm)^0.5: 21 % below 150 µm
    assert f[np.flatnonzero(np.isclose(x, 150e-6))[0] :].sum() == pytest.approx(
        math.sqrt(150 / 3360), rel=1e-9
    )


def test_work_index_in_imperial_and_metric():
    """Bond's formula gives short-ton work indices; the metric one is 1.1023 times it."""
    short = 44.5 / (150**0.23 * 1.5**0.82 * (10 / math.sqrt(110) - 10 / math.sqrt(2200)))
    assert work_index(150e-6, 1.5, 110e-6, 2200e-6) == pytest.approx(1.1023 * short, rel=1e-12)


def test_law_probability_is_each_laws_own():
    rng = np.random.default_rng(1)
    x = rng.uniform(1e-4, 1e-2, 300)
    e = rng.uniform(0, 5000, 300)
    for params, one in ((VP, vogel_peukert_probability), (TAVARES, tavares_probability)):
        spec = Breakage(**params)
        want = [one(spec, xx, ee) for xx, ee in zip(x, e, strict=True)]
        np.testing.assert_allclose(law_probability(spec, e, x), want, rtol=1e-9, atol=1e-12)


def test_capture_rates_follow_their_formula():
    """1 000 collisions of 0.05 J with R* = 10 mm over 2 s on a class 1 mm wide to
    1e-4: S = catch Σ m_c P(E / m_c, x) / (T H share), m_c = 2π R* x² (1 − ε) ρ, every
    daughter of an equal split leaving the narrow class (f = 1)."""
    n = 1000
    coll = {
        "event_time": np.linspace(0.002, 2.0, n),
        "event_impact_J": np.full(n, 0.05),
        "event_r_star_m": np.full(n, 0.01),
    }
    spec = Breakage(**VP, split="equal", fragments_sd=0.0, min_size=1e-5)
    sizes = np.array([1.0001e-3, 1.0e-3, 0.5e-3])
    r = capture_rates(coll, spec, 2700.0, sizes, 1.0, 0.1, 0.4, span_s=(0.0, 2.0))
    m_c = 2 * math.pi * 0.01 * 1e-6 * 0.6 * 2700.0
    p = vogel_peukert_probability(spec, 1e-3, 0.05 / m_c)
    want = 0.4 * n * m_c * p / (2.0 * 1.0 * 0.1)
    assert p > 0 and r.rate_per_s[0] == pytest.approx(want, rel=1e-3)
    assert r.ci95_per_s[0, 0] <= r.rate_per_s[0] <= r.ci95_per_s[0, 1]
    np.testing.assert_allclose(r.b[:, 0].sum(), 1.0, rtol=1e-12)


def test_capture_with_damage_breaks_more_than_one_stress_would():
    """Tavares: captures of 1 mm particles that each carry 9 % of the median strength
    (2 000 of 2 mJ, R* = 10 mm) would break 3e-5 of the particles at a time without
    damage; weakening them first (the renewal replay), the share of captures that break
    is over ten times that."""
    n = 2000
    coll = {
        "event_time": np.linspace(0.001, 2.0, n),
        "event_impact_J": np.full(n, 2e-3),
        "event_r_star_m": np.full(n, 0.01),
    }
    sizes = np.array([1.0001e-3, 1.0e-3, 0.5e-3])
    spec = Breakage(**TAVARES)
    r = capture_rates(coll, spec, 2700.0, sizes, 1.0, 0.1, 0.4, span_s=(0.0, 2.0))
    m_c = 2 * math.pi * 0.01 * 1e-6 * 0.6 * 2700.0
    captures = 0.4 * n * m_c / (2.0 * 1.0 * 0.1)  # ν [1/s]: how often a particle is caught
    one = tavares_probability(spec, 1e-3, 2e-3 / m_c)
    assert r.rate_per_s[0] / captures > 10 * one > 0


def test_a_recorded_collision_has_its_impact_energy(tmp_path):
    """Two 20 mm balls meeting head-on at 1 m/s each, and one hitting a wall at 1 m/s:
    the rows hold ½ m* v_n² (m v² for the pair, ½ m v² for the wall) to 0.5 % and R*."""
    from helpers import box, scenario, steel

    from millsim import Particle, Simulation
    from millsim.runner import run_simulation

    ps = [
        Particle("steel", 0.01, (-0.05, 0.0), (1.0, 0.0)),
        Particle("steel", 0.01, (0.05, 0.0), (-1.0, 0.0)),
        Particle("steel", 0.01, (0.0, 0.1), (0.0, 1.0)),
    ]
    # (the impact speed is read at the contact's first step: 200 steps a contact)
    scn = scenario(
        [steel(), steel("wall")], ps, [box(half=0.15)], duration=0.1, steps_per_contact=200
    )
    scn = dataclasses.replace(
        scn, output=dataclasses.replace(scn.output, record_collisions=["steel"])
    )
    sim = Simulation(scn)
    run_simulation(sim, out=tmp_path / "run")
    rows = sim.plugins["collisions"].rows
    m = float(sim.state.mass[0])
    first: dict = {}
    for k, (a, b) in enumerate(zip(rows["id_a"], rows["id_b"], strict=True)):
        first.setdefault((int(a), int(b)), k)
    pair = first[(0, 1)]
    wall = first[(2, -1)]
    assert rows["impact_J"][pair] == pytest.approx(m * 1.0**2, rel=5e-3)
    assert rows["r_star_m"][pair] == pytest.approx(0.005, rel=1e-12)
    assert rows["impact_J"][wall] == pytest.approx(0.5 * m * 1.0**2, rel=5e-3)
    assert rows["r_star_m"][wall] == pytest.approx(0.01, rel=1e-12)
    import millsim

    res = millsim.results.load(tmp_path / "run")
    assert len(res.collisions["event_time"]) == len(rows["time"]) >= 2


ORE = """
[[materials]]
name = "ore"
density = 2700.0
youngs_modulus = 5.0e10
poisson_ratio = 0.25
restitution = 0.3
sliding_friction = 0.5
[materials.breakage]
{law}
"""
TAV_TEXT = "\n".join(
    f"{k} = {v!r}" if isinstance(v, str) else f"{k} = {v}" for k, v in TAVARES.items()
).replace("'", '"')


def test_millsim_bond_runs_the_test(tmp_path, capsys):
    """One seed of 0.6 s of the slice (softened): the work index comes out finite with
    its cycles converged, and the files a user reads are written."""
    from millsim.cli import main

    ore = tmp_path / "ore.toml"
    ore.write_text(ORE.format(law=TAV_TEXT))
    out = tmp_path / "bond"
    args = ["bond", str(ore), "--duration", "0.6", "--softening", "0.1", "--seeds", "1"]
    assert main([*args, "--quiet", "--workers", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Bond work index" in printed and "Gbp" in printed and "one seed" in printed
    import json

    r = json.loads((out / "bond.json").read_text())
    assert 0 < r["work_index_kWh_per_t"] < 1e3 and r["gbp_g_per_rev"] > 0
    for name in ("bond.csv", "cycles.csv", "rates.csv"):
        assert (out / name).stat().st_size > 0


@pytest.mark.parametrize(
    "law, words",
    [
        ("min_energy = 1.0\nselection = 1.0", "vogel-peukert or tavares"),
        ("model = 'vogel-peukert'\nf_mat = -1.0\nx_w_min = 0.3", "f_mat"),
    ],
)
def test_millsim_bond_refuses_an_ore_it_cannot_test(tmp_path, capsys, law, words):
    from millsim.cli import main

    ore = tmp_path / "ore.toml"
    ore.write_text(ORE.format(law=law))
    assert main(["bond", str(ore), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert words in err and not (tmp_path / "b").exists()


def test_millsim_bond_refuses_a_file_without_one_ore(tmp_path, capsys):
    from millsim.cli import main

    ore = tmp_path / "ore.toml"
    ore.write_text(ORE.format(law=TAV_TEXT).replace("[materials.breakage]", "[x]"))
    assert main(["bond", str(ore), "--out", str(tmp_path / "b")]) == 2
    assert "exactly one material" in capsys.readouterr().err


def test_balls_and_fine_ore_are_placed_size_tier_by_size_tier():
    """21 balls of 15–44 mm with 300 ore discs of 1.2–3.4 mm do not fit on the grid
    of the largest size: the ore goes on its own finer grid above the balls, every
    disc inside the shell and no two overlapping; a charge that fits on the coarse
    grid is placed as before (one grid)."""
    from millsim.mill.geometry import place_charge, shell_polygon
    from millsim.pbm.bond import BALLS_M
    from millsim.scenario import MillSpec

    rng = np.random.default_rng(3)
    geom = shell_polygon(MillSpec(diameter=0.305, material="steel", rpm=70.0), 0.6e-3)
    balls = 0.5 * np.repeat(BALLS_M, [4, 5, 2, 5, 5])
    ore = 0.5 * rng.uniform(1.2e-3, 3.36e-3, 300)
    radii = np.concatenate([balls, ore])
    pos = place_charge(radii, geom, np.array([0.0, -9.81]), rng=np.random.default_rng(1))
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    gap = d - (radii[:, None] + radii[None])
    np.fill_diagonal(gap, 1.0)
    assert gap.min() > 0
    assert np.all(np.linalg.norm(pos, axis=1) + radii < 0.305 / 2)
    one = place_charge(balls, geom, np.array([0.0, -9.81]), rng=np.random.default_rng(1))
    assert len(one) == len(balls)
