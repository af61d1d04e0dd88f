"""Reference models of a tumbling mill, to set beside a simulation.

Both give the net power of the charge per metre of mill length, P/L [W/m], of a mill
of inner diameter D [m] filled to J (bed volume at rest over the mill volume) with a
charge of bulk density ρ_b [kg/m³] (voids included), turning at φ of the critical
speed n_c = (1/2π) √(2g/D) rev/s.  A 2D slice compares with them per metre: its
power over its length, with ρ_b its charge mass over (length × J π D²/4): the
summary's ``power_W_per_m`` against ``bulk_density`` of ``slice_bulk_density``.

* ``hogg_fuerstenau_power``: the torque-arm model of Hogg & Fuerstenau (1972): the
  charge as a circular segment of fill J whose free surface lies at the dynamic angle
  of repose α; its weight M g acts at the segment's centroid, r_g = 4 R sin³θ /
  (3(2θ − sin 2θ)) from the axis (θ the segment's half-angle), so T = M g r_g sin α
  and P = 2π N T:  P/L = (4π/3) N ρ_b g R³ sin³θ sin α.
* ``morrell_power`` and ``morrell_angles``: Morrell's C-model (Morrell 1996; the
  "power draw of wet tumbling mills and its relationship to charge dynamics"): the
  toe θ_T and shoulder θ_S from his regressions, the charge's inner surface r_i from
  the time balance of the flowing and falling charge, and the net power from the
  potential and kinetic energy given to it.  The dry ball charge only (no slurry
  pool), no no-load power, no calibration factor k.

Angles are in radians, counter-clockwise from the +x axis for a mill turning
counter-clockwise: the convention of millsim's shoulder and toe (docs/mill.md),
which is Morrell's.

Sources: Hogg R., Fuerstenau D.W. (1972) Power relationships for tumbling mills.
Trans. SME-AIME 252, 418–423.  Morrell S. (1996) Power draw of wet tumbling mills and
its relationship to charge dynamics, part 2: an empirical approach to modelling of
mill power draw. Trans. IMM C105, C54–C62.  Morrell S. (1993) The prediction of
power draw in wet tumbling mills, PhD thesis, University of Queensland.
"""

from __future__ import annotations

import math

G = 9.81


def critical_rev_per_s(diameter: float, g: float = G) -> float:
    """n_c = (1/2π) √(2g/D) [rev/s] (42.3/√D rpm): the speed at which a particle at the
    shell just centrifuges."""
    return math.sqrt(2.0 * g / diameter) / (2.0 * math.pi)


def segment_half_angle(fill: float) -> float:
    """The half-angle θ [rad] of a circular segment covering ``fill`` of the circle:
    (2θ − sin 2θ)/(2π) = J, solved by bisection (monotonic in θ on (0, π))."""
    if not 0.0 < fill < 1.0:
        raise ValueError(f"fill = {fill}: must be in (0, 1)")
    lo, hi = 0.0, math.pi
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if (2.0 * mid - math.sin(2.0 * mid)) / (2.0 * math.pi) < fill:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def hogg_fuerstenau_power(
    diameter: float,
    fill: float,
    speed_fraction: float,
    bulk_density: float,
    repose_deg: float | None = None,
    g: float = G,
) -> float:
    """P/L [W/m] of the torque-arm model (module docstring).  ``repose_deg``: the
    dynamic angle of repose α of the charge surface; by default the inclination of
    the chord from Morrell's toe to his shoulder at this fill and speed,
    α = (θ_S + θ_T)/2 − π/2."""
    r = 0.5 * diameter
    n = speed_fraction * critical_rev_per_s(diameter, g)
    theta = segment_half_angle(fill)
    if repose_deg is None:
        toe, shoulder = morrell_angles(fill, speed_fraction)
        alpha = 0.5 * (shoulder + toe) - 0.5 * math.pi
    else:
        alpha = math.radians(repose_deg)
    return (
        4.0 * math.pi / 3.0 * n * bulk_density * g * r**3 * math.sin(theta) ** 3 * math.sin(alpha)
    )


def morrell_angles(fill: float, speed_fraction: float) -> tuple[float, float]:
    """(toe θ_T, shoulder θ_S) [rad] of Morrell's regressions (1996):
    φ_c = 0.35 (3.364 − J) (the speed fraction at which centrifuging starts),
    θ_T = 2.5307 (1.2796 − J) (1 − exp(−19.42 (φ_c − φ))) + π/2,
    θ_S = π/2 − (θ_T − π/2) [(0.3386 + 0.1041 φ) + (1.54 − 2.5673 φ) J]."""
    j, phi = fill, speed_fraction
    phi_c = 0.35 * (3.364 - j)
    toe = 2.5307 * (1.2796 - j) * (1.0 - math.exp(-19.42 * (phi_c - phi))) + 0.5 * math.pi
    shoulder = 0.5 * math.pi - (toe - 0.5 * math.pi) * (
        (0.3386 + 0.1041 * phi) + (1.54 - 2.5673 * phi) * j
    )
    return toe, shoulder


def morrell_power(
    diameter: float, fill: float, speed_fraction: float, bulk_density: float, g: float = G
) -> float:
    """P/L [W/m] of Morrell's C-model for the dry ball charge (module docstring):

        r̄   = r_m/2 [1 + (1 − 2πJ/(2π + θ_S − θ_T))^½]       mean radius of the charge
        t_c = (2π − θ_T + θ_S)/(2π N/2)                      time in the charge (its mean
        t_f = (2 r̄ (sin θ_S − sin θ_T)/g)^½                  speed N/2), time of flight
        β   = t_c/(t_f + t_c)
        r_i = r_m (1 − 2πβJ/(2π + θ_S − θ_T))^½              inner surface of the charge
        z   = (1 − J)^0.4532
        P/L = π g N r_m ρ_b (2r_m³ − 3z r_m² r_i + r_i³(3z − 2)) (sin θ_S − sin θ_T)
              / (3(r_m − z r_i))
            + ρ_b (π N r_m/(r_m − z r_i))³ ((r_m − z r_i)⁴ − r_i⁴ (z − 1)⁴)

    with N [rev/s] the mill speed and r_m = D/2."""
    rm = 0.5 * diameter
    n = speed_fraction * critical_rev_per_s(diameter, g)
    toe, shoulder = morrell_angles(fill, speed_fraction)
    span = 2.0 * math.pi + shoulder - toe
    rbar = 0.5 * rm * (1.0 + math.sqrt(1.0 - 2.0 * math.pi * fill / span))
    tc = (2.0 * math.pi - toe + shoulder) / (2.0 * math.pi * 0.5 * n)
    tf = math.sqrt(2.0 * rbar * (math.sin(shoulder) - math.sin(toe)) / g)
    beta = tc / (tf + tc)
    ri = rm * math.sqrt(1.0 - 2.0 * math.pi * beta * fill / span)
    z = (1.0 - fill) ** 0.4532
    lever = rm - z * ri
    potential = (
        math.pi
        * g
        * n
        * rm
        * bulk_density
        / (3.0 * lever)
        * (2.0 * rm**3 - 3.0 * z * rm**2 * ri + ri**3 * (3.0 * z - 2.0))
        * (math.sin(shoulder) - math.sin(toe))
    )
    kinetic = bulk_density * (math.pi * n * rm / lever) ** 3 * (lever**4 - ri**4 * (z - 1.0) ** 4)
    return potential + kinetic


def slice_bulk_density(
    charge_mass: float, slice_length: float, diameter: float, fill: float
) -> float:
    """ρ_b [kg/m³] of a 2D slice: its charge mass over the volume its bed fills at rest,
    length × J π D²/4."""
    return charge_mass / (slice_length * fill * math.pi * 0.25 * diameter**2)
