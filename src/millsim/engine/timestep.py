"""The time step from the contact time (docs/model.md §4).

The normal law gives the duration t_c of an impact (``models.contact_time``): Hertz
t_c = 2.87 (m*² / (R* E*² v))^{1/5} at speed v (Johnson 1985, §11.4), Hooke
π sqrt(m*/k_n) at any speed.  The automatic step is t_c / ``steps_per_contact`` for the
shortest contact the scene can meet: the smallest particle of each material
against the smallest of every other and against every wall material, at the
highest expected speed.  A given dt above t_c/10 cannot resolve contacts and is
refused.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from millsim.contact.models import contact_time, max_overlap
from millsim.contact.pairs import effective_young
from millsim.errors import ScenarioError
from millsim.scenario.choices import NORMAL
from millsim.scenario.materials import Material

MIN_STEPS_PER_CONTACT = 10.0


HERTZ = NORMAL["hertz"]


def hertz_contact_time(mstar: float, rstar: float, estar: float, v: float) -> float:
    """t_c = 2.87 (m*²/(R* E*² v))^{1/5} [s]; m* [kg], R* [m], E* [Pa], v [m/s]."""
    return contact_time(HERTZ, mstar, rstar, estar, 0.0, v)


def hertz_max_overlap(mstar: float, rstar: float, estar: float, v: float) -> float:
    """δ_max = (15 m* v² / (16 E* sqrt(R*)))^{2/5} [m] of an undamped Hertz impact."""
    return max_overlap(HERTZ, mstar, rstar, estar, 0.0, v)


@dataclass(frozen=True)
class ShortestContact:
    """The contact that sets the time step."""

    t_c: float  # s
    what: str  # e.g. "steel (r = 0.01 m) against steel (r = 0.01 m)"
    speed: float  # m/s


def contact_cases(materials: list[Material], smallest: dict[int, float],
                  wall_materials: set[int]) -> Iterator[tuple[float, float, float, float, str]]:
    """(m* [kg], R* [m], E* [Pa], smaller radius [m], description) of every contact the
    scene can meet between its smallest particles of each material (index → smallest
    radius), and between them and every wall material (R* = r, m* = m)."""
    for a, ra in smallest.items():
        ma = 4.0 / 3.0 * math.pi * materials[a].density * ra**3
        for b, rb in smallest.items():
            mb = 4.0 / 3.0 * math.pi * materials[b].density * rb**3
            yield (ma * mb / (ma + mb), ra * rb / (ra + rb),
                   effective_young(materials[a], materials[b]), min(ra, rb),
                   f"{materials[a].name} (r = {ra:g} m) against "
                   f"{materials[b].name} (r = {rb:g} m)")  # fmt: skip
        for w in wall_materials:
            yield (ma, ra, effective_young(materials[a], materials[w]), ra,
                   f"{materials[a].name} (r = {ra:g} m) against wall {materials[w].name}")


def shortest_contact(materials: list[Material], smallest: dict[int, float],
                     wall_materials: set[int], speed: float, normal: int = HERTZ,
                     kn: float = 0.0) -> ShortestContact:  # fmt: skip
    """Shortest contact among particle materials (index → smallest radius) and walls
    under the normal law ``normal`` (``scenario.choices.NORMAL``; Hooke's stiffness
    ``kn`` [N/m])."""
    best = ShortestContact(math.inf, "no contact", speed)
    for mstar, rstar, estar, _, what in contact_cases(materials, smallest, wall_materials):
        tc = contact_time(normal, mstar, rstar, estar, kn, speed)
        if tc < best.t_c:
            best = ShortestContact(tc, what, speed)
    return best


@dataclass(frozen=True)
class DeepestImpact:
    """The impact the scene can press deepest, as a fraction of the smaller radius."""

    ratio: float  # δ_max / min(r_i, r_j) [-]
    what: str


def deepest_impact(materials: list[Material], smallest: dict[int, float],
                   wall_materials: set[int], speed: float, normal: int = HERTZ,
                   kn: float = 0.0) -> DeepestImpact:  # fmt: skip
    """The largest undamped overlap δ_max (``models.max_overlap``) over the smaller
    radius among the contacts of ``contact_cases`` at ``speed`` [m/s]."""
    best = DeepestImpact(0.0, "no contact")
    for mstar, rstar, estar, r, what in contact_cases(materials, smallest, wall_materials):
        ratio = max_overlap(normal, mstar, rstar, estar, kn, speed) / r
        if ratio > best.ratio:
            best = DeepestImpact(ratio, what)
    return best


def choose_dt(requested: float | str, shortest: ShortestContact, steps_per_contact: float) -> float:
    """The step [s]: t_c/steps_per_contact for "auto"; a given step is checked against t_c/10."""
    if requested == "auto":
        if not math.isfinite(shortest.t_c):
            raise ScenarioError("simulation.dt", "auto",
                                "no particles to choose a step from; give dt in s")  # fmt: skip
        return shortest.t_c / steps_per_contact
    dt = float(requested)
    if dt > shortest.t_c / MIN_STEPS_PER_CONTACT:
        raise ScenarioError(
            "simulation.dt", dt,
            f"cannot resolve contacts: the shortest contact, {shortest.what} at "
            f"{shortest.speed:.3g} m/s, lasts t_c = {shortest.t_c:.3g} s, so dt must be at most "
            f"t_c/{MIN_STEPS_PER_CONTACT:g} = {shortest.t_c / MIN_STEPS_PER_CONTACT:.3g} s "
            f"(use dt = \"auto\" for t_c/{steps_per_contact:g})",
        )  # fmt: skip
    return dt
