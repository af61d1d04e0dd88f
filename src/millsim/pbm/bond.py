"""The virtual Bond ball-mill grindability test (docs/model.md §7, docs/mill.md "The
virtual Bond test").

The test (Bond 1961): a 305 mm × 305 mm mill
with a smooth shell at 70 rpm, 285 balls of 15.5–44.4 mm (20.1 kg), 700 mL of ore
below 3.36 mm; locked cycles closed by a test screen P100: after each cycle the
undersize is screened off and replaced by as much fresh feed, and the next cycle's
revolutions are set so that the undersize equals the fresh feed at a 250 % circulating
load; at steady state Gbp, the net grams of undersize per revolution, gives the work
index by Bond's formula (metric, Doll & Nikolić):

    Wi = 1.1023 × 44.5 / (P100^0.23 Gbp^0.82 (10/√P80 − 10/√F80))   [kWh/t, µm, g]

Here the mill is a 2D slice (``bond_scenario``): the standard charge's sizes by mass at
the test's ball filling, the slice as deep as the mean ball, every ball collision
recorded; the ore is not in it (3.36 mm to 38 µm beside 44 mm balls), its rates by
class come from those collisions and the ore's own law by the capture model
(``pbm.capture``), and ``locked_cycle`` runs the test's cycles on the population
balance (``sweep.bond`` runs it all for ``millsim bond``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from millsim.pbm.batch import SQRT2, BatchGrinding, size_passing

MILL_DIAMETER = 0.305  # m, inside
MILL_RPM = 70.0
# the standard charge: 285 balls, sizes [m] and counts (Bond 1961)
BALLS_M = (0.04445, 0.02972, 0.0254, 0.01905, 0.01549)
BALL_COUNTS = (43, 67, 10, 71, 94)
BALL_FILLING = 0.19  # the charge's bed: 20.1 kg of steel at 40 % porosity in 22.3 L
ORE_VOIDS_FILLING = 0.41  # 700 mL of ore in the 1.7 L of voids of that bed
FEED_VOLUME_M3 = 700e-6  # the ore's bulk volume
FEED_POROSITY = 0.4  # of the lightly packed feed (its bulk density: (1 − 0.4) ρ)
FEED_TOP_M = 3.36e-3  # the feed passes 6 mesh
CIRCULATING_LOAD = 2.5
# The slice's shell friction: a 2D slice has no end walls, whose drag lifts the real
# test's charge; on steel's 0.3 its 21 balls slip on the smooth shell (shoulder 23-85°
# below the horizontal, almost none in flight) and the collisions are too soft for a
# steady state.  1.0 stands in for that drag: the charge rises (shoulder -4° to -27°,
# 4-5 % in flight) and the seeds agree (docs/mill.md, The virtual Bond test).
SHELL_FRICTION = 1.0
MAX_REVOLUTIONS = 1e5  # a cycle longer than a day at 70 rpm: the ore is too hard for it


def ball_mass_fractions() -> np.ndarray:
    """The standard charge's mass fractions by size (∝ count × d³)."""
    m = np.asarray(BALL_COUNTS) * np.asarray(BALLS_M) ** 3
    return m / m.sum()


def work_index(p100_m: float, gbp_g: float, p80_m: float, f80_m: float) -> float:
    """Bond's work index [kWh/t] from the test's result (metric form, Doll & Nikolić):
    sizes in m (the formula's µm inside), Gbp in g per revolution."""
    p100, p80, f80 = p100_m * 1e6, p80_m * 1e6, f80_m * 1e6
    reduction = 10.0 / math.sqrt(p80) - 10.0 / math.sqrt(f80)
    return 1.1023 * 44.5 / (p100**0.23 * gbp_g**0.82 * reduction)


def bond_classes(screen_m: float, top_m: float = FEED_TOP_M, below: int = 4) -> np.ndarray:
    """√2 upper sizes from the first at or above ``top_m`` down to ``below`` classes
    under the screen, one edge on ``screen_m`` (the ideal screen cuts between classes),
    and the sink."""
    up = math.ceil(math.log(top_m / screen_m) / math.log(SQRT2) - 1e-9)
    return screen_m * SQRT2 ** np.arange(up, -below - 1, -1, dtype=float)


def gaudin_feed(sizes_m: np.ndarray, top_m: float = FEED_TOP_M, slope: float = 0.5) -> np.ndarray:
    """Mass fractions by class of a feed passing P(x) = (x / top)^slope (a crushed feed,
    Gates–Gaudin–Schuhmann; slope 0.5 puts F80 at 0.64 top, 2.15 mm for the test)."""
    cum = np.minimum(np.asarray(sizes_m, float) / top_m, 1.0) ** slope  # passing each upper size
    frac = cum - np.concatenate([cum[1:], [0.0]])
    return frac / frac.sum()


@dataclass
class LockedCycles:
    """The locked cycles of a Bond test on a population balance (masses in g)."""

    revolutions: list[float] = field(default_factory=list)
    undersize_g: list[float] = field(default_factory=list)  # screened off each cycle
    net_g_per_rev: list[float] = field(default_factory=list)  # Gbp of each cycle
    circulating_load: list[float] = field(default_factory=list)  # oversize / undersize
    product: np.ndarray | None = None  # (n,) the last cycles' undersize by class
    gbp_g: float = math.nan  # the last three cycles' mean
    p80_m: float = math.nan  # the product's
    f80_m: float = math.nan  # the feed's
    converged: bool = False


def locked_cycle(
    grinding: BatchGrinding,
    feed: np.ndarray,
    charge_g: float,
    screen_m: float,
    rpm: float = MILL_RPM,
    first_revolutions: float = 100.0,
    circulating_load: float = CIRCULATING_LOAD,
    max_cycles: int = 40,
    tolerance: float = 0.005,
) -> LockedCycles:
    """Bond's locked cycles on ``grinding`` (rates per second; the mill turns at ``rpm``):
    ``charge_g`` of ``feed`` (mass fractions by class) ground ``first_revolutions``, the
    undersize of ``screen_m`` (an edge of the classes) replaced by fresh feed, each next
    cycle's revolutions N = (M / (1 + CL) − u F) / Gbp (u the feed's undersize share, F
    the fresh feed just added, Gbp the last cycle's net undersize per revolution), until
    Gbp of three cycles in a row differs by less than ``tolerance`` (and at least six);
    a mill that makes no undersize, or needs over MAX_REVOLUTIONS for a cycle, ends
    the test unconverged."""
    sizes = grinding.sizes
    cut = int(np.flatnonzero(np.isclose(sizes, screen_m, rtol=1e-9))[0])  # first under
    feed = np.asarray(feed, float) / float(np.sum(feed))
    under_feed = float(feed[cut:].sum())
    mass = charge_g * feed
    fresh_under = under_feed * charge_g  # undersize the charge came in with
    out = LockedCycles(f80_m=float(size_passing(sizes, feed, 0.8)))
    revs = first_revolutions
    for _ in range(max_cycles):
        t = revs * 60.0 / rpm
        # (round-off of the exponential over very many revolutions: no negative mass)
        ground = charge_g * np.maximum(grinding.mass_fractions(mass / charge_g, [t])[0], 0.0)
        under = float(ground[cut:].sum())
        gbp = (under - fresh_under) / revs
        out.revolutions.append(revs)
        out.undersize_g.append(under)
        out.net_g_per_rev.append(gbp)
        out.circulating_load.append((charge_g - under) / max(under, 1e-300))
        product = ground.copy()
        product[:cut] = 0.0
        out.product = product
        mass = ground.copy()
        mass[cut:] = 0.0
        mass += under * feed  # the fresh feed, as much as was taken out
        fresh_under = under_feed * under
        g = out.net_g_per_rev
        if len(g) >= 6 and (max(g[-3:]) - min(g[-3:])) <= tolerance * abs(np.mean(g[-3:])):
            out.converged = True
            break
        if gbp <= 0.0 or revs >= MAX_REVOLUTIONS:
            break  # (the mill makes (next to) no undersize: no test can be run on it)
        revs = min(
            max((charge_g / (1.0 + circulating_load) - fresh_under) / gbp, 1.0), MAX_REVOLUTIONS
        )
    out.gbp_g = float(np.mean(out.net_g_per_rev[-3:]))
    total = float(out.product.sum())
    out.p80_m = float(size_passing(sizes, out.product / total, 0.8)) if total > 0 else math.nan
    return out


def mean_ball_diameter() -> float:
    """The standard charge's number-mean ball diameter [m]: the depth of the 2D slice, a
    layer of balls (its power per metre times the test mill's 0.305 m is its power)."""
    return float(np.dot(BALL_COUNTS, BALLS_M) / np.sum(BALL_COUNTS))


def bond_scenario(
    duration: float = 5.0,
    seed: int = 1,
    softening: float = 1.0,
    frame_interval: float = 0.05,
    shell_friction: float = SHELL_FRICTION,
) -> dict:
    """The scenario (a TOML table) of the Bond mill's 2D slice: the smooth 305 mm shell
    at 70 rpm, the standard charge's ball sizes by mass at its filling (21 balls), the
    slice as deep as the mean ball, every collision of a ball recorded (its energy and
    R*, for the capture model ``pbm.capture``); steel's Young's modulus times
    ``softening``; the ore is not in it (its rates come from the balls' collisions)."""
    steel = {
        "density": 7800.0,
        "youngs_modulus": 2.0e11 * softening,
        "poisson_ratio": 0.3,
        "restitution": 0.5,
        "sliding_friction": 0.3,
        "rolling_friction": 0.0005,
    }
    return {
        "simulation": {"duration": duration, "seed": seed},
        "contact": {"tangential": "mindlin", "rolling": "constant"},
        "materials": [
            {"name": "bond_balls", **steel},
            {"name": "bond_shell", **steel, "sliding_friction": shell_friction},
        ],
        "mill": {
            "diameter": MILL_DIAMETER,
            "rpm": MILL_RPM,
            "material": "bond_shell",
            "length": mean_ball_diameter(),
        },
        "charge": [
            {
                "material": "bond_balls",
                "fill_fraction": BALL_FILLING,
                "diameters": list(BALLS_M),
                "mass_fractions": ball_mass_fractions().tolist(),
            }
        ],
        "output": {"frame_interval": frame_interval, "record_collisions": ["bond_balls"]},
    }
