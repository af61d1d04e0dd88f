"""The reference models of millsim.reference against tables computed by hand (issue 20).

Inputs of every check: D = 0.5 m, J = 0.3, φ = 0.75 of critical, ρ_b = 4600 kg/m³,
g = 9.81 m/s².  The hand computation (to 6 digits):
    n_c = √(2·9.81/0.5)/(2π) = 6.26418/6.28319 = 0.996975 rev/s,  N = 0.747731 rev/s
    φ_c = 0.35 (3.364 − 0.3) = 1.07240
    θ_T = 2.5307·0.9796·(1 − e^{−6.261008}) + π/2 = 2.479074·0.998091 + 1.570796
        = 4.045137 rad (231.77°)
    θ_S = π/2 − 2.474340·(0.3386 + 0.1041·0.75 + (1.54 − 2.5673·0.75)·0.3)
        = 1.570796 − 2.474340·0.301033 = 0.825939 rad (47.32°)
    segment half-angle θ for J = 0.3: 2θ − sin 2θ = 0.6π = 1.884956 → θ = 1.245392 rad
"""

import math

import pytest

from millsim import reference

D, J, PHI, RHO, G = 0.5, 0.3, 0.75, 4600.0, 9.81


def test_critical_speed():
    assert reference.critical_rev_per_s(D) == pytest.approx(0.996975, rel=1e-6)
    assert reference.critical_rev_per_s(1.0) * 60 == pytest.approx(42.3, rel=1e-3)  # 42.3/√D rpm


def test_morrell_toe_and_shoulder():
    toe, shoulder = reference.morrell_angles(J, PHI)
    assert toe == pytest.approx(4.045137, abs=1e-6)
    assert shoulder == pytest.approx(0.825939, abs=1e-6)


def test_segment_half_angle():
    theta = reference.segment_half_angle(J)
    assert theta == pytest.approx(1.245392, abs=1e-6)
    assert (2 * theta - math.sin(2 * theta)) / (2 * math.pi) == pytest.approx(J, abs=1e-14)


def test_hogg_fuerstenau_torque_arm():
    """P/L = 2πN · M g r_g sin α with the segment's mass per metre and centroid (by hand:
    area R²(2θ − sin 2θ)/2 = 0.0589049 m², r_g = 4R sin³θ/(3(2θ − sin 2θ)) = 0.150434 m)."""
    theta = 1.2453924
    r = D / 2
    area = r**2 * (2 * theta - math.sin(2 * theta)) / 2
    assert area == pytest.approx(J * math.pi * r**2, rel=1e-6)
    r_g = 4 * r * math.sin(theta) ** 3 / (3 * (2 * theta - math.sin(2 * theta)))
    assert r_g == pytest.approx(0.150434, rel=1e-5)
    n = 0.7477319
    by_hand = 2 * math.pi * n * RHO * area * G * r_g * math.sin(math.radians(40.0))
    assert reference.hogg_fuerstenau_power(D, J, PHI, RHO, repose_deg=40.0) == pytest.approx(
        by_hand, rel=1e-5
    )
    # the default angle of repose: the chord from Morrell's toe to his shoulder
    alpha = 0.5 * (4.045137 + 0.825939) - 0.5 * math.pi
    assert reference.hogg_fuerstenau_power(D, J, PHI, RHO) == pytest.approx(
        by_hand * math.sin(alpha) / math.sin(math.radians(40.0)), rel=1e-5
    )


def test_morrell_power_step_by_step():
    """The C-model's net power, each intermediate written out (docstring of
    ``reference.morrell_power``), from the hand values of the angles."""
    rm, n = D / 2, 0.7477319
    toe, shoulder = 4.045137, 0.825939
    span = 2 * math.pi + shoulder - toe  # 3.064 rad of charge
    rbar = rm / 2 * (1 + math.sqrt(1 - 2 * math.pi * J / span))
    tc = (2 * math.pi - toe + shoulder) / (math.pi * n)
    tf = math.sqrt(2 * rbar * (math.sin(shoulder) - math.sin(toe)) / G)
    beta = tc / (tf + tc)
    ri = rm * math.sqrt(1 - 2 * math.pi * beta * J / span)
    z = 0.7**0.4532
    assert (rbar, tc, tf, beta, ri, z) == pytest.approx(
        (0.202541, 1.304341, 0.250588, 0.838843, 0.173916, 0.850743), rel=1e-5
    )
    lever = rm - z * ri
    pot = (
        math.pi
        * G
        * n
        * rm
        * RHO
        / (3 * lever)
        * (2 * rm**3 - 3 * z * rm**2 * ri + ri**3 * (3 * z - 2))
        * (math.sin(shoulder) - math.sin(toe))
    )
    kin = RHO * (math.pi * n * rm / lever) ** 3 * (lever**4 - ri**4 * (z - 1) ** 4)
    assert reference.morrell_power(D, J, PHI, RHO) == pytest.approx(pot + kin, rel=1e-5)
    assert pot + kin == pytest.approx(938.9, rel=1e-3)


def test_power_scales_with_bulk_density_and_peaks_below_critical():
    p = [reference.morrell_power(D, J, phi, RHO) for phi in (0.5, 0.75, 0.9, 1.0)]
    assert p[0] < p[1] < p[2] and p[3] < p[2]
    assert reference.morrell_power(D, J, PHI, 2 * RHO) == pytest.approx(2 * p[1], rel=1e-12)


def test_slice_bulk_density():
    assert reference.slice_bulk_density(10.0, 0.02, 0.5, 0.3) == pytest.approx(
        10.0 / (0.02 * 0.3 * math.pi * 0.0625), rel=1e-12
    )
