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
