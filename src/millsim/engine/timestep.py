"""The time step from the contact time (docs/model.md §4).

The normal law gives the duration t_c of an impact (``models.contact_time``): Hertz
t_c = 2.87 (m*² / (R* E*² v))^{1/5} at speed v (Johnson 1985, §11.4), Hooke
π sqrt(m*/k_n) at any speed.  The automatic step is t_c / ``steps_per_contact`` for the
shortest contact the scene can meet: the smallest particle of each material
against the smallest of every other and against every wall material, at the
highest expected speed.  A given dt above t_c/10 cannot resolve contacts and is
refused.  With velocity Verlet and breakage, the nip of the smallest daughter between
two of the heaviest particles counts too (``hertz_nip_time``): squeezed by their
mass, a small daughter's contacts stiffen beyond what its own impact time resolves,
and the explicit scheme makes energy there.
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


def contact_cases(
    materials: list[Material], smallest: dict[int, float], wall_materials: set[int]
) -> Iterator[tuple[float, float, float, float, str]]:
    """(m* [kg], R* [m], E* [Pa], smaller radius [m], description) of every contact the
    scene can meet between its smallest particles of each material (index → smallest
    radius), and between them and every wall material (R* = r, m* = m)."""
    for a, ra in smallest.items():
        ma = 4.0 / 3.0 * math.pi * materials[a].density * ra**3
        for b, rb in smallest.items():
            mb = 4.0 / 3.0 * math.pi * materials[b].density * rb**3
            yield (
                ma * mb / (ma + mb),
                ra * rb / (ra + rb),
                effective_young(materials[a], materials[b]),
                min(ra, rb),
                f"{materials[a].name} (r = {ra:g} m) against {materials[b].name} (r = {rb:g} m)",
            )
        for w in wall_materials:
            yield (
                ma,
                ra,
                effective_young(materials[a], materials[w]),
                ra,
                f"{materials[a].name} (r = {ra:g} m) against wall {materials[w].name}",
            )


def shortest_contact(
    materials: list[Material],
    smallest: dict[int, float],
    wall_materials: set[int],
    speed: float,
    normal: int = HERTZ,
    kn: float = 0.0,
) -> ShortestContact:
    """Shortest contact among particle materials (index → smallest radius) and walls
    under the normal law ``normal`` (``scenario.choices.NORMAL``; Hooke's stiffness
    ``kn`` [N/m])."""
    best = ShortestContact(math.inf, "no contact", speed)
    for mstar, rstar, estar, _, what in contact_cases(materials, smallest, wall_materials):
        tc = contact_time(normal, mstar, rstar, estar, kn, speed)
        if tc < best.t_c:
            best = ShortestContact(tc, what, speed)
    return best


def hertz_nip_time(m_small: float, rstar: float, estar: float, m_heavy: float, v: float) -> float:
    """The half period [s] of a small particle (mass ``m_small`` [kg]) nipped between two
    heavy ones (mass ``m_heavy``) that meet at ``v`` [m/s]: the pair's reduced mass
    m_heavy/2 presses it to δ_n = (15 (m_heavy/2) v² / (16 E* √R*))^{2/5}, where each of
    its two Hertz contacts is as stiff as k = dF/dδ = 2 E* √(R* δ_n); between them it
    rings at ω = √(2k/m_small): π/ω.  Deeper than a binary impact's overlap by
    (m_heavy/m_small)^{2/5}, the contact is stiffer and this period shorter than the
    small particle's impact time by about (m_heavy/m_small)^{1/10}."""
    delta = hertz_max_overlap(0.5 * m_heavy, rstar, estar, v)
    k = 2.0 * estar * math.sqrt(rstar * delta)
    return math.pi * math.sqrt(m_small / (2.0 * k))


def nip_cases(
    materials: list[Material], small: dict[int, float], heavy: dict[int, float]
) -> Iterator[tuple[float, float, float, float, float, str]]:
    """(m_small [kg], m_heavy [kg], R* [m], E* [Pa], small radius [m], description) of
    every nip of the particles ``small`` (material → radius) between two of the
    heaviest of each material in ``heavy`` (material → largest radius) heavier than
    them."""
    for a, ra in small.items():
        ma = 4.0 / 3.0 * math.pi * materials[a].density * ra**3
        for b, rb in heavy.items():
            mb = 4.0 / 3.0 * math.pi * materials[b].density * rb**3
            if mb > ma:
                yield (
                    ma,
                    mb,
                    ra * rb / (ra + rb),
                    effective_young(materials[a], materials[b]),
                    ra,
                    f"{materials[a].name} (r = {ra:g} m) nipped between two "
                    f"{materials[b].name} (r = {rb:g} m)",
                )


def nip_contact(
    materials: list[Material], small: dict[int, float], heavy: dict[int, float], speed: float
) -> ShortestContact:
    """The shortest nip (``hertz_nip_time``) among ``nip_cases`` at ``speed`` [m/s]."""
    best = ShortestContact(math.inf, "no nip", speed)
    for ma, mb, rstar, estar, _, what in nip_cases(materials, small, heavy):
        tc = hertz_nip_time(ma, rstar, estar, mb, speed)
        if tc < best.t_c:
            best = ShortestContact(tc, what, speed)
    return best


def nip_overlap(
    materials: list[Material], small: dict[int, float], heavy: dict[int, float], speed: float
) -> DeepestImpact:
    """The deepest nip among ``nip_cases``: the overlap δ_n the heavy pair's reduced mass
    drives at ``speed`` [m/s] (``hertz_nip_time``), over the small radius."""
    best = DeepestImpact(0.0, "no nip")
    for _, mb, rstar, estar, ra, what in nip_cases(materials, small, heavy):
        ratio = hertz_max_overlap(0.5 * mb, rstar, estar, speed) / ra
        if ratio > best.ratio:
            best = DeepestImpact(ratio, what)
    return best


@dataclass(frozen=True)
class DeepestImpact:
    """The impact the scene can press deepest, as a fraction of the smaller radius."""

    ratio: float  # δ_max / min(r_i, r_j) [-]
    what: str


def deepest_impact(
    materials: list[Material],
    smallest: dict[int, float],
    wall_materials: set[int],
    speed: float,
    normal: int = HERTZ,
    kn: float = 0.0,
) -> DeepestImpact:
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
            raise ScenarioError(
                "simulation.dt", "auto", "no particles to choose a step from; give dt in s"
            )
        return shortest.t_c / steps_per_contact
    dt = float(requested)
    if dt > shortest.t_c / MIN_STEPS_PER_CONTACT:
        raise ScenarioError(
            "simulation.dt",
            dt,
            f"cannot resolve contacts: the shortest contact, {shortest.what} at "
            f"{shortest.speed:.3g} m/s, lasts t_c = {shortest.t_c:.3g} s, so dt must be at most "
            f"t_c/{MIN_STEPS_PER_CONTACT:g} = {shortest.t_c / MIN_STEPS_PER_CONTACT:.3g} s "
            f'(use dt = "auto" for t_c/{steps_per_contact:g})',
        )
    return dt
