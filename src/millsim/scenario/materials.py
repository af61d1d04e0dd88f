"""[[materials]] and [[interactions]]: what a material is made of, and the per-pair
overrides of its restitution and friction (docs/scenario.md)."""

from __future__ import annotations

from dataclasses import dataclass

from millsim.scenario.breakage import Breakage


@dataclass(frozen=True)
class Material:
    """A particle or wall material.

    Attributes: name; density ρ [kg/m³]; youngs_modulus E [Pa]; poisson_ratio ν [-];
    restitution e in (0, 1] [-]; sliding_friction μ_s [-]; rolling_friction μ_r [m];
    breakage (``breakage.spec.Breakage``), None for a material that does not break.
    """

    name: str
    density: float
    youngs_modulus: float
    poisson_ratio: float
    restitution: float
    sliding_friction: float = 0.0
    rolling_friction: float = 0.0
    breakage: Breakage | None = None  # [materials.breakage]: how it breaks (None: never)


@dataclass(frozen=True)
class Interaction:
    """Per-pair overrides of restitution, sliding and rolling friction (None: mixed)."""

    materials: tuple[str, str]
    restitution: float | None = None
    sliding_friction: float | None = None
    rolling_friction: float | None = None
