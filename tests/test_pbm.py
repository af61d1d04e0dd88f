"""The batch grinding equation: the matrix exponential against Reid's analytic
solution, mass conservation, the first-order top class, the size statistics, and
bad input refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from millsim.pbm import BatchGrinding, fraction_below, reid, size_passing, sqrt2_classes


def austin_case(n: int = 12):
    """n classes from 16 mm on a √2 series, Austin's rates S_i = a x^α / (1 + (x/μ)^Λ)
    (a = 1/min at 1 mm, α = 1, μ = 4 mm, Λ = 2.5: a maximum below the top), the sink's
    0, and a normalised breakage function, the share of class j's product finer than
    x_i, B_ij = φ (x_i/x_{j+1})^γ + (1 − φ)(x_i/x_{j+1})^β (φ = 0.5, γ = 0.8, β = 3.5;
    B_{j+1,j} = 1: all of it leaves class j), its fractions b_ij = B_ij − B_{i+1,j},
    the sink taking what is left."""
    x = sqrt2_classes(0.016, n)
    xm = x * 1e3
    s = (1.0 / 60.0) * xm / (1.0 + (xm / 4.0) ** 2.5)
    s[-1] = 0.0
    b = np.zeros((n, n))
    for j in range(n - 1):
        r = x / x[j + 1]
        big_b = 0.5 * r**0.8 + 0.5 * r**3.5
        for i in range(j + 1, n - 1):
            b[i, j] = big_b[i] - big_b[i + 1]
        b[n - 1, j] = big_b[n - 1]
    return x, s, b


def test_the_exponential_equals_reids_solution_on_twelve_classes():
    """exp(A t) m(0) against Reid's sum of exponentials, 12 classes, a feed in the top
    three, over 30 min: equal to 1e-8 (of the feed's mass)."""
    x, s, b = austin_case(12)
    feed = np.zeros(12)
    feed[:3] = [0.5, 0.3, 0.2]
    t = np.linspace(0.0, 1800.0, 31)
    exact = reid(s, b, feed, t)
    got = BatchGrinding(x, s, b).mass_fractions(feed, t)
    assert np.max(np.abs(got - exact)) < 1e-8
    assert got[-1, -1] > 0.3  # (it ground: a third in the sink after 30 min)


def test_mass_is_conserved_and_stays_non_negative():
    x, s, b = austin_case(12)
    feed = np.full(12, 1.0 / 12)
    m = BatchGrinding(x, s, b).mass_fractions(feed, np.geomspace(1.0, 1e5, 40))
    assert np.max(np.abs(m.sum(axis=1) - 1.0)) < 1e-12
    assert m.min() > -1e-12


def test_the_top_class_decays_at_first_order():
    """Nothing breaks into the top class: m_1(t) = m_1(0) exp(−S_1 t)."""
    x, s, b = austin_case(12)
    feed = np.zeros(12)
    feed[0] = 1.0
    t = np.array([0.0, 30.0, 120.0, 600.0])
    m = BatchGrinding(x, s, b).mass_fractions(feed, t)
    np.testing.assert_allclose(m[:, 0], np.exp(-s[0] * t), rtol=1e-12)


def test_size_statistics_of_a_known_distribution():
    """Passing 1, 0.9, 0.7, 0.4, 0.1 at the upper sizes 16, 16/√2, 8, 8/√2, 4 mm: P80
    lies between 16/√2 and 8 mm at a third of the log interval, P50 between 8 and 8/√2
    at a third too; the fraction below 8 mm is 0.7."""
    x = sqrt2_classes(0.016, 5)
    m = np.array([0.1, 0.2, 0.3, 0.3, 0.1])
    third = math.exp(math.log(x[1]) + (0.9 - 0.8) / 0.2 * (math.log(x[2]) - math.log(x[1])))
    assert size_passing(x, m, 0.8) == pytest.approx(third, rel=1e-12)
    p50 = math.exp(math.log(x[2]) + (0.7 - 0.5) / 0.3 * (math.log(x[3]) - math.log(x[2])))
    assert size_passing(x, m, 0.5) == pytest.approx(p50, rel=1e-12)
    assert fraction_below(x, m, x[2]) == pytest.approx(0.7, rel=1e-12)
    # rows of a grinding curve at once
    both = size_passing(x, np.vstack([m, m]), 0.8)
    assert both.shape == (2,) and both[1] == pytest.approx(third, rel=1e-12)


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda x, s, b: (x[::-1], s, b), "falling"),
        (lambda x, s, b: (x, np.where(np.arange(len(s)) == len(s) - 1, 0.1, s), b), "sink"),
        (lambda x, s, b: (x, -s, b), "rates ≥ 0"),
        (lambda x, s, b: (x, s, b * 0.9), "adds up to"),
        (lambda x, s, b: (x, s, b + np.triu(np.ones_like(b), 1)), "finer classes"),
        (lambda x, s, b: (x, s[:-1], b), "one per class"),
    ],
)
def test_bad_input_is_refused_naming_what(change, words):
    x, s, b = austin_case(6)
    with pytest.raises(ValueError, match=words):
        BatchGrinding(*change(x, s, b))


def test_bad_feed_and_times_are_refused():
    g = BatchGrinding(*austin_case(6))
    for feed, times, words in (
        (np.zeros(6), [0.0], "add up to 0"),
        (np.ones(5), [0.0], "6 mass fractions"),
        (np.ones(6), [-1.0], "times ≥ 0"),
    ):
        with pytest.raises(ValueError, match=words):
            g.mass_fractions(feed, times)


# ------------------------------------------------------------------ rates from events
class FrameList(list):
    """Frames in memory with the reader's ``times`` (``io.results.Frames``)."""

    @property
    def times(self) -> np.ndarray:
        return np.array([fr.time for fr in self])


def synthetic_run(tmp_path):
    """A run's results by hand: ore of ρ = 6000/π kg/m³ (m = 1000 d³), two 16 mm
    particles at t = 0; at 0.5 s one breaks into four (each 1.024 g, class 2), at 1.5 s
    one of those into three of 0.3 g (class 3) and 0.124 g of fines; frames at 0, 1,
    2 s."""
    from millsim.io.results import Frame, Results

    def frame(t, masses):
        m = np.asarray(masses, float)
        n = len(m)
        return Frame(
            time=t,
            ids=np.arange(n),
            positions=np.zeros((n, 2)),
            velocities=np.zeros((n, 2)),
            spins=np.zeros(n),
            angles=np.zeros(n),
            radii=0.5 * np.cbrt(m / 1000.0),
            materials=np.array(["ore"] * n, dtype=object),
            wall_angles=np.zeros(0),
            masses=m,
        )

    big, piece = 4.096e-3, 1.024e-3
    frames = FrameList(
        [
            frame(0.0, [big, big]),
            frame(1.0, [big] + [piece] * 4),
            frame(2.0, [big] + [piece] * 3 + [0.3e-3] * 3),
        ]
    )
    breakage = {
        "time": np.array([0.5, 1.5]),
        "parent_diameter_m": np.array([0.016, np.cbrt(piece / 1000.0)]),
        "fines_kg": np.array([0.0, 0.124e-3]),
        "daughter_start": np.array([0, 4, 7]),
        "daughter_mass_kg": np.array([piece] * 4 + [0.3e-3] * 3),
    }
    scenario = {
        "materials": [{"name": "ore", "density": 6000.0 / math.pi, "breakage": {"min_size": 0.004}}]
    }
    return Results(
        path=tmp_path,
        summary={"power_W": 2.0},
        series={},
        frames=frames,
        material_names=["ore"],
        walls={},
        scenario=scenario,
        collisions={},
        wear={},
        mill={},
        breakage=breakage,
    )


def test_rates_and_breakage_function_of_a_run_by_hand(tmp_path):
    """S_1 = 4.096 g broken / 10.24 g s exposure = 0.4 /s, S_2 = 1.024 g / 5.632 g s;
    b_21 = 1, b_32 = 0.9/1.024, the sink 0.124/1.024; Garwood's interval of one event;
    S^E = S H / P with H = 8.192 g and P = 2 W."""
    from scipy import stats

    from millsim.pbm.rates import fit

    r = fit(synthetic_run(tmp_path))
    np.testing.assert_allclose(r.sizes_m[:5], 0.016 / np.sqrt(2.0) ** np.arange(5), rtol=1e-8)
    assert len(r.sizes_m) == 5  # (the sink's upper size is min_size, 4 mm)
    assert r.rate_per_s[0] == pytest.approx(0.4, rel=1e-9)
    assert r.rate_per_s[1] == pytest.approx(1.024 / 5.632, rel=1e-9)
    assert list(r.events) == [1, 1, 0, 0, 0] and r.rate_per_s[2:].tolist() == [0, 0, 0]
    assert r.b[1, 0] == pytest.approx(1.0) and r.b[2, 1] == pytest.approx(0.9 / 1.024)
    assert r.b[4, 1] == pytest.approx(0.124 / 1.024)
    np.testing.assert_allclose(r.b.sum(axis=0)[:2], 1.0, rtol=1e-12)
    lo, hi = stats.chi2.ppf(0.025, 2) / 2, stats.chi2.ppf(0.975, 4) / 2
    np.testing.assert_allclose(r.ci95_per_s[0], [0.4 * lo, 0.4 * hi], rtol=1e-9)
    assert r.rate_t_per_kwh[0] == pytest.approx(0.4 * 3600 * 8.192e-3 / 2.0, rel=1e-9)
    np.testing.assert_allclose(r.feed, [1.0, 0, 0, 0, 0])
    assert r.austin is None  # (two classes with events: too few for four parameters)


def test_a_frame_without_ore_left_keeps_the_fines_booked(tmp_path):
    """All the ore ground to fines: the last frame holds no ore particle, and its class
    masses are the fines in the sink, not zero (bincount of nothing is integer)."""
    import dataclasses

    from millsim.pbm.rates import _class_masses, size_classes

    res = synthetic_run(tmp_path)
    last = dataclasses.replace(
        res.frames[0],
        time=3.0,
        ids=np.zeros(0, np.int64),
        positions=np.zeros((0, 2)),
        velocities=np.zeros((0, 2)),
        spins=np.zeros(0),
        angles=np.zeros(0),
        radii=np.zeros(0),
        materials=np.zeros(0, dtype=object),
        masses=np.zeros(0),
    )
    frames = FrameList([*res.frames, last])
    ev = {**res.breakage, "time": np.array([0.5, 1.5, 2.5])}
    ev["fines_kg"] = np.array([0.0, 0.124e-3, 8.068e-3])
    res = dataclasses.replace(res, frames=frames, breakage=ev)
    sizes = size_classes(0.016 * (1 + 1e-9), 0.004)
    _, m = _class_masses(res, sizes, "ore", 6000.0 / math.pi, 0.0, 3.0)
    assert m[-1, -1] == pytest.approx(8.192e-3) and m[-1, :-1].sum() == 0.0


@pytest.fixture(scope="module")
def crowd_run(tmp_path_factory):
    """20 ore balls of 20 mm in a box without gravity for 0.1 s, frames every 5 ms
    (tests/test_breakage_trust.py's crowd)."""
    from test_breakage_trust import crowd

    import millsim
    from millsim.runner import run_simulation

    out = tmp_path_factory.mktemp("crowd") / "run"
    run_simulation(crowd(5e7, duration=0.1, frames=0.005), out=out)
    return millsim.results.load(out)


def test_the_fitted_balance_follows_the_runs_top_class_within_its_interval(crowd_run):
    """Fitted on the first 50 ms, the top class's first-order decay exp(−S t) brackets
    the run's own top-class mass at 50 ms between the ends of S's 95 % interval, and the
    balance's masses add up to 1."""
    from millsim.pbm.grind import predict
    from millsim.pbm.rates import class_history, fit

    r = fit(crowd_run, until_s=0.05)
    assert r.events[0] >= 5 and np.all(np.abs(r.b.sum(axis=0)[r.rate_per_s > 0] - 1) < 1e-12)
    times, masses = class_history(crowd_run, r)
    k = int(np.argmin(np.abs(times - 0.05)))
    left = masses[k, 0] / masses[0, 0]
    t = times[k] - times[0]
    lo, hi = r.ci95_per_s[0]
    assert math.exp(-hi * t) <= left <= math.exp(-lo * t)
    curve = predict(r, np.array([0.0, t, 0.2]))
    np.testing.assert_allclose(curve["fractions"].sum(axis=1), 1.0, rtol=1e-12)
    assert curve["p80_m"][0] > curve["p80_m"][-1] and curve["fines"][-1] >= curve["fines"][0]


def test_a_fit_names_the_classes_it_could_not_measure(crowd_run):
    """Over the crowd's first 20 ms its second class (14.1 mm) holds daughters but none
    of them broke: the fit says so, with the rate's 95 % upper bound; by 50 ms it had an
    event and nothing is said.  A box has no revolutions to count."""
    from millsim.pbm.rates import fit

    early = fit(crowd_run, until_s=0.02)
    assert early.events[1] == 0 and early.exposure_kg_s[1] > 0
    (said,) = early.warnings
    high = 60.0 * early.ci95_per_s[1, 1]
    assert "no breakage event" in said and f"14.1 mm (up to {high:.2g} /min)" in said
    assert fit(crowd_run, until_s=0.05).warnings == []


def test_millsim_grind_warns_of_a_fit_past_the_run_and_unmeasured_classes(
    crowd_run, tmp_path, capsys
):
    from millsim.cli import main

    args = ["grind", str(crowd_run.path), "--fit-until", "0.02", "--minutes", "0.01"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "millsim: warning:" in err and "14.1 mm" in err and "past the run" not in err
    args[3] = "7"
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "--fit-until 7 s is past the run's end (0.1 s)" in err


def test_millsim_grind_writes_its_tables_and_figures(crowd_run, tmp_path, capsys):
    from millsim.cli import main

    out = tmp_path / "grind"
    assert (
        main(
            [
                "grind",
                str(crowd_run.path),
                "--fit-until",
                "0.05",
                "--minutes",
                "0.01",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "P80" in printed and "fines" in printed and "events that left their class" in printed
    for name in (
        "grind.csv",
        "rates.csv",
        "breakage_function.csv",
        "grind_psd.png",
        "grind_rates.png",
        "grind_top_class.png",
    ):
        assert (out / name).stat().st_size > 0, name
    import pandas as pd

    g = pd.read_csv(out / "grind.csv")
    assert len(g) == 121 and g["time_min"].iloc[-1] == pytest.approx(0.01)
    masses = g[[c for c in g.columns if c.startswith("m_")]].to_numpy()
    np.testing.assert_allclose(masses.sum(axis=1), 1.0, rtol=1e-9)
    rates = pd.read_csv(out / "rates.csv")
    assert (rates["rate_ci95_low_per_min"] <= rates["rate_per_min"]).all()
    assert (rates["rate_per_min"] <= rates["rate_ci95_high_per_min"] + 1e-12).all()


def test_grind_refuses_a_run_without_breakage(tmp_path, capsys):
    from helpers import box_example, run_dict

    from millsim.cli import main

    run = run_dict(box_example(duration=0.02), tmp_path)
    assert main(["grind", str(run), "--out", str(tmp_path / "g")]) == 2
    err = capsys.readouterr().err
    assert "no breakage events" in err and not (tmp_path / "g").exists()


def small_ore_mill(seed: int, duration: float) -> dict:
    """examples/small_ore_mill.toml (a 0.25 m mill whose weak ore grinds in seconds)
    with this seed and duration."""
    import tomllib
    from pathlib import Path

    with open(Path(__file__).parent.parent / "examples" / "small_ore_mill.toml", "rb") as fh:
        d = tomllib.load(fh)
    d["simulation"].update(seed=seed, duration=duration)
    return d


def test_fitted_on_the_first_half_the_balance_predicts_the_second(tmp_path):
    """Three replicas (seeds) of the small mill for 2.6 s: fitted on the first half of
    each run's steady window (from the mill's average_from_s), the population balance
    carries the ore at the midpoint to the run's end; the replicas' mean prediction of
    the P80 and of the fines lies within two standard deviations of the replicas' own
    spread of what the runs measured (docs/mill.md: the same on the ore example)."""
    import millsim
    from millsim.pbm.grind import predict
    from millsim.pbm.rates import fit, window
    from millsim.scenario import Scenario

    pred, meas = [], []
    for seed in (1, 2, 3):
        out = tmp_path / f"run{seed}"
        millsim.run(Scenario.from_dict(small_ore_mill(seed, 2.6)), out=out)
        res = millsim.results.load(out)
        t_a, t_e = float(res.summary["average_from_s"]), float(res.frames.times[-1])
        r = fit(res, until_s=0.5 * (t_a + t_e), from_s=t_a)
        assert r.events[:-1].sum() >= 10
        # (half of a 1.8 s window at 71 rpm: about one revolution, and the fit says so)
        assert any("revolutions of the mill, under 3" in w for w in r.warnings), r.warnings
        w = window(res, from_s=0.5 * (t_a + t_e), sizes=r.sizes_m)
        start, end = (w.masses_kg[k] / w.masses_kg[k].sum() for k in (0, -1))
        c = predict(r, np.array([0.0, w.times_s[-1] - w.times_s[0]]), feed=start)
        pred.append((c["p80_m"][-1], c["fines"][-1]))
        meas.append((float(size_passing(r.sizes_m, end, 0.8)), float(end[-1])))
    pred, meas = np.array(pred), np.array(meas)
    spread = meas.std(axis=0, ddof=1)
    assert np.all(np.abs(pred.mean(axis=0) - meas.mean(axis=0)) <= 2.0 * spread), (pred, meas)
    assert meas[:, 1].mean() > 0.05  # (the second half ground: a test that can fail)
