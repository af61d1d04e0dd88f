"""``[materials.breakage]``: the breakage parameters of a material (docs/scenario.md)."""

from __future__ import annotations

from dataclasses import dataclass

BREAKAGE_MODELS = ("exponential",)
ENERGY_UNITS = ("specific", "absolute")
SPLITS = ("equal", "random")


@dataclass(frozen=True)
class Breakage:
    """How a particle of the material breaks (docs/model.md §6).

    ``exponential`` (Vogel & Peukert 2003): at the end of each contact the particle
    breaks with probability P = 1 − exp(−S (E − E_min)) for E > E_min (else 0), E its
    accumulated compression energy, ``specific`` [J/kg] or ``absolute`` [J];
    ``min_energy`` E_min in that unit, ``selection`` S per unit of E.  The number of
    daughters is a normal draw (``fragments_mean``, ``fragments_sd``) rounded and
    clipped to [``fragments_min``, ``fragments_max``]; their volumes add up to the
    parent's, ``equal`` or ``random`` (uniform on the simplex: Dirichlet(1, …, 1)).
    Daughters with a diameter below ``min_size`` [m] become fines (they leave the
    simulation, their mass booked).  With ``inherit_damage`` a daughter starts with its
    share of the parent's accumulated energy (by mass), else with none.  Daughters
    appear inside the parent's disc at reduced contact radii and grow to their own,
    their surfaces advancing at ``growth_speed`` [m/s] ("auto": 1 % of the run's
    highest expected speed), in steps of at most 1 % of their radius (docs/model.md §6).
    """

    min_energy: float
    selection: float
    model: str = "exponential"
    energy: str = "specific"
    fragments_mean: float = 4.5
    fragments_sd: float = 1.0
    fragments_min: int = 2
    fragments_max: int = 7
    min_size: float = 0.002
    split: str = "equal"
    inherit_damage: bool = False
    growth_speed: float | str = "auto"
