"""Rates from collision spectra (``millsim.pbm.spectra``): each stress's breakage
probability against its law (Vogel & Peukert in closed form; Tavares replayed, against a
slow obvious replay), the two routes on one run, an ore that does not break, and the
refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_breakage import TAVARES

from millsim.breakage.laws import (
    tavares_damage,
    tavares_probability,
    tavares_strength,
    vogel_peukert_probability,
)
from millsim.pbm.spectra import hazards
from millsim.scenario.breakage import Breakage

VP = {"model": "vogel-peukert", "f_mat": 8.0, "x_w_min": 0.01}


def test_vogel_peukert_hazards_are_its_probability_per_stress():
    spec = Breakage(**VP)
    rng = np.random.default_rng(3)
    size = rng.uniform(0.004, 0.02, 500)
    e = rng.uniform(0.0, 20.0, 500)
    h = hazards(spec, np.arange(500), e, size)
    want = [vogel_peukert_probability(spec, x, w) for x, w in zip(size, e, strict=True)]
    np.testing.assert_allclose(h, want, rtol=1e-12, atol=0)
    assert (h == 0).any() and (h > 0).any()  # (both sides of the threshold)


@pytest.mark.parametrize("energy", [10.0, 30.0, 150.0])
def test_one_tavares_stress_breaks_as_its_strength_distribution(energy):
    """2 000 particles of 20 mm stressed once: the mean hazard is P(E_m ≤ E) of the
    truncated log-normal, within 4 standard errors of 2 000 × 64 draws."""
    spec = Breakage(**TAVARES)
    n = 2000
    h = hazards(spec, np.arange(n), np.full(n, energy), np.full(n, 0.02), seed=1)
    p = tavares_probability(spec, 0.02, energy)
    assert abs(h.mean() - p) <= 4.0 * math.sqrt(p * (1 - p) / (n * 64)) + 1e-12


def slow_replay(spec, energies, size, draws, rng):
    """The obvious version: one particle at a time, each of ``draws`` strengths walked
    through the stresses with the scalar law (a draw that breaks starts afresh); the
    share that breaks at each stress."""
    broke = np.zeros(len(energies))
    for _ in range(draws):
        s = tavares_strength(spec, size, rng)
        for k, e in enumerate(energies):
            if e >= s:
                broke[k] += 1
                s = tavares_strength(spec, size, rng)
            else:
                s *= 1.0 - tavares_damage(spec, e, s)
    return broke / draws


def test_tavares_replay_with_damage_equals_the_slow_obvious_one():
    """Five stresses below the median strength, in order, on 400 particles of 20 mm
    (25 600 replays): the hazard of each stress equals the slow replay's of 25 600 walks
    within 4 standard errors of both, and the damage shows: later stresses of the same
    energy break more often than the first."""
    spec = Breakage(**TAVARES)
    energies = np.array([20.0, 20.0, 20.0, 20.0, 20.0])
    n = 400
    pid = np.repeat(np.arange(n), len(energies))
    h = hazards(spec, pid, np.tile(energies, n), np.full(pid.shape, 0.02), seed=2).reshape(n, -1)
    fast = h.mean(axis=0)
    slow = slow_replay(spec, energies, 0.02, n * 64, np.random.default_rng(5))
    se = np.sqrt(fast * (1 - fast) / (n * 64) + slow * (1 - slow) / (n * 64))
    assert np.all(np.abs(fast - slow) <= 4.0 * se + 1e-12), (fast, slow)
    assert fast[-1] > fast[0] + 4.0 * se[0]


def test_the_exponential_law_has_no_spectrum():
    with pytest.raises(ValueError, match="accumulated"):
        hazards(Breakage(min_energy=1.0, selection=1.0), np.arange(2), np.ones(2), np.ones(2))


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """The crowd of tests/test_breakage_trust.py (20 ore balls of 20 mm, no gravity)
    breaking by Vogel & Peukert for 0.3 s, every stress recorded (6 events of the top
    class, 52 stresses)."""
    from test_breakage_trust import crowd

    import millsim
    from millsim.runner import run_simulation

    out = tmp_path_factory.mktemp("spectra") / "run"
    sim = crowd(5e7, duration=0.3, frames=0.005, e=1.0, record_stresses=True, **VP)
    run_simulation(sim, out=out)
    return millsim.results.load(out)


def test_the_two_routes_agree_on_one_run(recorded_run):
    """The events route counts the breakages, the spectra route sums the probabilities
    the law gave the same stresses: the top class's rates agree within the events'
    Poisson interval, b_ij of both add up to 1, and the spectra route counts the stresses
    (more than the events)."""
    from millsim.pbm.rates import fit
    from millsim.pbm.spectra import fit_spectra

    ev = fit(recorded_run)
    sp = fit_spectra(recorded_run)
    assert ev.route == "events" and sp.route == "spectra"
    assert ev.events[0] >= 5 and sp.events[0] > ev.events[0]
    lo, hi = ev.ci95_per_s[0]
    assert lo <= sp.rate_per_s[0] <= hi, (sp.rate_per_s[0], ev.ci95_per_s[0])
    assert sp.ci95_per_s[0, 0] <= sp.rate_per_s[0] <= sp.ci95_per_s[0, 1]
    for r in (ev, sp):
        cols = r.rate_per_s > 0
        np.testing.assert_allclose(r.b.sum(axis=0)[cols], 1.0, rtol=1e-12)
        assert np.all(np.triu(r.b) == 0)  # (nothing moves to a coarser class or stays)


def test_an_ore_that_does_not_break_records_its_stresses(tmp_path, capsys):
    """``breaks = false``: the ore keeps its size and its stresses are recorded by
    default; the events route is refused by name, the spectra route predicts."""
    from test_breakage_trust import crowd

    import millsim
    from millsim.cli import main
    from millsim.runner import run_simulation

    out = tmp_path / "run"
    run_simulation(crowd(5e7, duration=0.1, frames=0.005, e=1.0, breaks=False, **VP), out=out)
    res = millsim.results.load(out)
    assert len(res.breakage["time"]) == 0 and len(res.breakage["stress_time"]) > 10
    assert res.summary["p80_m"] == pytest.approx(res.summary["f80_m"])
    assert main(["grind", str(out), "--out", str(tmp_path / "g1")]) == 2
    assert "does not break" in capsys.readouterr().err and not (tmp_path / "g1").exists()
    args = ["grind", str(out), "--route", "spectra", "--minutes", "0.01", "--out"]
    assert main([*args, str(tmp_path / "g2")]) == 0
    printed = capsys.readouterr().out
    assert "by its spectra" in printed and "P80" in printed
    assert (tmp_path / "g2" / "rates.csv").stat().st_size > 0


def test_a_run_without_recorded_stresses_is_refused_for_the_spectra_route(tmp_path, capsys):
    from test_breakage_trust import crowd

    from millsim.cli import main
    from millsim.runner import run_simulation

    out = tmp_path / "run"
    run_simulation(crowd(5e7, duration=0.02, frames=0.005, e=1.0, **VP), out=out)
    assert main(["grind", str(out), "--route", "spectra", "--out", str(tmp_path / "g")]) == 2
    err = capsys.readouterr().err
    assert "record_stresses" in err and not (tmp_path / "g").exists()


@pytest.mark.parametrize(
    "key, value, words",
    [("breaks", "no", "must be true or false"), ("record_stresses", 1, "must be true or false")],
)
def test_bad_flags_are_refused_by_name(key, value, words):
    from millsim.errors import ScenarioError
    from millsim.scenario.spec import read_breakage

    with pytest.raises(ScenarioError) as exc:
        read_breakage({**VP, key: value})
    assert key in str(exc.value) and words in str(exc.value)
