"""The mill's keys ([mill], [mill.lifters], [[charge]]) and what their validation
resolves: the lifters' fit on the shell and every charge entry's particle count
(docs/mill.md)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from millsim.errors import ScenarioError

if TYPE_CHECKING:
    from millsim.scenario.materials import Material

PACKING_2D = 0.84  # area fraction of a settled bed of discs (random close packing)


@dataclass
class Lifters:
    """[mill.lifters]: ``count`` bars of ``height`` [m] and top ``width`` [m]; each face
    is tilted ``face_angle`` [deg] from the bar's centre line (0: rectangular bar)."""

    height: float
    width: float
    count: int = 8
    face_angle: float = 0.0


@dataclass
class MillSpec:
    """[mill]: the drum.  Lengths in m, speeds as a fraction of critical or in rpm."""

    diameter: float
    material: str
    speed_fraction: float | None = None
    rpm: float | None = None
    ramp_time: float = 0.0
    segments: int | str = "auto"
    length: float | str = "auto"
    center: tuple[float, float] = (0.0, 0.0)
    lifters: Lifters | None = None
    liner: list[tuple[float, float]] | None = None
    settle_time: float = 2.0
    average_after: float | str = "auto"


@dataclass
class Charge:
    """[[charge]]: particles of one material, by fill fraction J, count, mass [kg] or
    ore-to-voids ratio U (``voids_filling``: the entry's bed at rest fills U of the voids
    of the other entries' bed), and sizes."""

    material: str
    fill_fraction: float | None = None
    count: int | None = None
    mass: float | None = None
    voids_filling: float | None = None
    diameters: list[float] | None = None
    mass_fractions: list[float] | None = None
    diameter_range: tuple[float, float] | None = None


def check_lifters(spec: MillSpec, path: str) -> None:
    """Lifters must be lower than the radius and must not overlap their neighbours."""
    lf = spec.lifters
    if lf is None:
        return
    radius = 0.5 * spec.diameter
    if lf.height >= radius:
        raise ScenarioError(
            f"{path}.height", lf.height, f"lifters must be lower than the shell radius {radius:g} m"
        )
    base = lf.width + 2 * lf.height * math.tan(math.radians(lf.face_angle))
    if lf.width >= 2 * (radius - lf.height) or base * lf.count >= 2 * math.pi * radius * 0.95:
        raise ScenarioError(
            f"{path}.width",
            lf.width,
            f"{lf.count} lifters this wide do not fit on the shell "
            f"(base width {base:g} m each, circumference "
            f"{2 * math.pi * radius:.4g} m)",
        )


# ------------------------------------------------------------------ charge
def _mean_cube(charge: Charge) -> float:
    """E[d³] [m³] over the entry's particles (by number)."""
    if charge.diameter_range is not None:
        lo, hi = charge.diameter_range
        if hi == lo:
            return lo**3
        return (hi**4 - lo**4) / (4 * (hi - lo))  # d uniform
    d = np.asarray(charge.diameters, float)
    return float(np.sum(_number_fractions(charge) * d**3))


def charge_count(charge: Charge, area: float, density: float = 0.0, bed_area: float = 0.0) -> int:
    """Particles of one charge entry: its count; the fill fraction J of the shell's
    cross-section ``area`` [m²] packed at PACKING_2D with the entry's mean disc area; its
    mass [kg] over the mean sphere's (``density`` [kg/m³]); or with ``voids_filling`` U
    the discs that fill U of the voids of a bed of the other entries' discs (their disc
    area ``bed_area`` [m²], at PACKING_2D: voids (1 - φ)/φ of it, filled by a bed of this
    entry at φ too)."""
    if charge.count is not None:
        return charge.count
    mean_area = _mean_area(charge)
    if charge.mass is not None:
        key, value, per = "mass", charge.mass, density * math.pi / 6 * _mean_cube(charge)
        unit = "kg"
    elif charge.voids_filling is not None:
        key, value, unit = "voids_filling", charge.voids_filling, ""
        per = mean_area / ((1.0 - PACKING_2D) * bed_area) if bed_area > 0 else math.inf
    else:
        key, value, per, unit = (
            "fill_fraction",
            charge.fill_fraction,
            mean_area / (PACKING_2D * area),
            "",
        )
    n = value / per
    if n < 0.5:  # (it would round to no particle; one would be far more than was asked)
        raise ScenarioError(
            key,
            value,
            f"is {n:.3g} particles of the entry's mean size; "
            f"one particle needs {per:.3g}{' ' + unit if unit else ''} (give "
            "at least half that, or count = 1)",
        )
    return round(n)


def _mean_area(charge: Charge) -> float:
    """E[π d²/4] [m²] over the entry's particles (the arithmetic the counts of a given
    fill fraction were always made with: 157.5 balls round to 157 in the lab mill)."""
    if charge.diameter_range is not None:
        lo, hi = charge.diameter_range
        return math.pi / 4 * (lo * lo + lo * hi + hi * hi) / 3  # d uniform
    d = np.asarray(charge.diameters, float)
    return float(np.sum(_number_fractions(charge) * math.pi * d * d / 4))


class _Disc(Protocol):
    radius: float  # [m]


class MillScene(Protocol):
    """What the counts read of a scenario (``spec.Scenario``, which imports this module)."""

    mill: MillSpec
    charge: Sequence[Charge]
    materials: Sequence[Material]
    particles: Sequence[_Disc]


def charge_counts(scn: MillScene) -> list[int]:
    """The particle count of every [[charge]] entry of a mill scenario (those by
    ``voids_filling`` after the others, whose bed they fill)."""
    area = math.pi * (0.5 * scn.mill.diameter) ** 2
    rho = {m.name: m.density for m in scn.materials}

    def count(k: int, bed: float = 0.0) -> int:
        c = scn.charge[k]
        try:
            return charge_count(c, area, rho[c.material], bed)
        except ScenarioError as exc:  # (named by the entry)
            raise ScenarioError(f"charge[{k}].{exc.key}", exc.value, exc.allowed) from None

    counts = [0 if c.voids_filling is not None else count(k) for k, c in enumerate(scn.charge)]
    bed = sum(n * _mean_area(c) for n, c in zip(counts, scn.charge, strict=True))
    return [
        count(k, bed) if c.voids_filling is not None else counts[k]
        for k, c in enumerate(scn.charge)
    ]


def _number_fractions(charge: Charge) -> np.ndarray:
    """Number fractions of the listed diameters (equal numbers unless mass fractions given)."""
    d = np.asarray(charge.diameters, float)
    f = np.asarray(charge.mass_fractions if charge.mass_fractions else [1.0 / len(d)] * len(d))
    if charge.mass_fractions is None and len(d) > 1:
        f = d**3 / np.sum(d**3)  # equal numbers of each size
    num = f / d**3  # number fractions from mass fractions (same density)
    num /= num.sum()
    return num


def particle_diameters(scn: MillScene) -> list[float]:
    """Every diameter [m] a mill scenario's particles can have: the charges' sizes (or
    the ends of their ranges) and the explicit particles'."""
    ds = [2 * p.radius for p in scn.particles]
    for c in scn.charge:
        ds += list(c.diameters) if c.diameters else list(c.diameter_range)
    return ds
