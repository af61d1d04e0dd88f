"""Materials and the mixing of their properties into pair parameters.

Material properties (density, elastic constants, restitution, friction) live
here; per-contact state (the tangential spring, the rolling spring) lives with
the contact lists.  Pair values follow docs/model.md §2:

    1/E* = (1-ν_i²)/E_i + (1-ν_j²)/E_j
    1/G* = 2(2-ν_i)(1+ν_i)/E_i + 2(2-ν_j)(1+ν_j)/E_j
    β    = ln e / sqrt(ln² e + π²)

Restitution, sliding and rolling friction of a pair are the arithmetic mean of
the two materials' values unless an ``[[interactions]]`` entry sets them.
"""

from __future__ import annotations

import math

import numpy as np

from millsim.contact.models import damping_factor
from millsim.scenario.choices import DAMPING, NORMAL
from millsim.scenario.materials import Interaction, Material

# Columns of the pair-parameter table ``pair[mi, mj, :]``.
P_ESTAR = 0  # effective Young's modulus E* [Pa]
P_GSTAR = 1  # effective shear modulus G* [Pa]
P_MU_S = 2  # sliding friction coefficient μ_s [-]
P_MU_R = 3  # rolling friction length μ_r [m]
P_MD = 4  # E*/(4 G*): δ_t,max = μ_s E*/(4G*) δ_n (Mindlin–Deresiewicz) [-]
P_DF = 5  # the damping law's factor f(β): c = f sqrt(S m*) [-] (``models.damping_factor``)
P_CN = 6  # normal dashpot factor: Hertz f sqrt(2E*), c_n = P_CN sqrt(a m*) [Pa^½];
#           Hooke f sqrt(k_n), c_n = P_CN sqrt(m*) [(N/m)^½]
P_CT = 7  # tangential dashpot factor f sqrt(8G*): c_t = P_CT sqrt(a m*) [Pa^½]
P_KN = 8  # Hooke's normal stiffness k_n [N/m] (0 for Hertz)
P_LAW = 9  # the normal law's code (``scenario.choices.NORMAL``)
N_PAIR = 10


def damping_ratio(e: float) -> float:
    """β = ln e / sqrt(ln² e + π²) (Tsuji et al. 1992); 0 for e = 1."""
    if e >= 1.0:
        return 0.0
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi * math.pi)


def effective_young(a: Material, b: Material) -> float:
    """E* [Pa] of two materials in contact (Hertz)."""
    return 1.0 / (
        (1 - a.poisson_ratio**2) / a.youngs_modulus + (1 - b.poisson_ratio**2) / b.youngs_modulus
    )


def effective_shear(a: Material, b: Material) -> float:
    """G* [Pa] of two materials in contact (Mindlin)."""

    def part(m: Material) -> float:
        return 2 * (2 - m.poisson_ratio) * (1 + m.poisson_ratio) / m.youngs_modulus

    return 1.0 / (part(a) + part(b))


def pair_table(
    materials: list[Material],
    interactions: list[Interaction],
    normal: str = "hertz",
    damping: str = "tsuji",
    normal_stiffness: float = 0.0,
) -> np.ndarray:
    """Build ``pair[nm, nm, N_PAIR]`` (symmetric) from materials and overrides for the
    normal law ``normal`` (``scenario.choices.NORMAL``; Hooke's stiffness ``normal_stiffness``
    [N/m]) and the damping law ``damping`` (``scenario.choices.DAMPING``)."""
    law, dlaw = NORMAL[normal], DAMPING[damping]
    nm = len(materials)
    index = {m.name: k for k, m in enumerate(materials)}
    table = np.zeros((nm, nm, N_PAIR))
    overrides = {}
    for it in interactions:
        i, j = index[it.materials[0]], index[it.materials[1]]
        overrides[(i, j)] = it
        overrides[(j, i)] = it
    for i, a in enumerate(materials):
        for j, b in enumerate(materials):
            e = 0.5 * (a.restitution + b.restitution)
            mu_s = 0.5 * (a.sliding_friction + b.sliding_friction)
            mu_r = 0.5 * (a.rolling_friction + b.rolling_friction)
            it = overrides.get((i, j))
            if it is not None:
                e = it.restitution if it.restitution is not None else e
                mu_s = it.sliding_friction if it.sliding_friction is not None else mu_s
                mu_r = it.rolling_friction if it.rolling_friction is not None else mu_r
            es, gs = effective_young(a, b), effective_shear(a, b)
            table[i, j, P_ESTAR] = es
            table[i, j, P_GSTAR] = gs
            table[i, j, P_MU_S] = mu_s
            table[i, j, P_MU_R] = mu_r
            table[i, j, P_MD] = es / (4.0 * gs)
            f = damping_factor(dlaw, damping_ratio(e))
            table[i, j, P_DF] = f
            hooke = law == NORMAL["hooke"]
            table[i, j, P_CN] = f * math.sqrt(normal_stiffness if hooke else 2.0 * es)
            table[i, j, P_CT] = f * math.sqrt(8.0 * gs)
            table[i, j, P_KN] = normal_stiffness if hooke else 0.0
            table[i, j, P_LAW] = law
    return table
