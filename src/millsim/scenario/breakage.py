"""``[materials.breakage]``: the breakage parameters of a material (docs/scenario.md).

Pure data, read by the scenario's validator; the laws that use them are
``millsim.breakage.laws`` (registry ``LAWS``)."""

from __future__ import annotations

from dataclasses import dataclass

EXPONENTIAL_KEYS = ("min_energy", "selection")
VOGEL_PEUKERT_KEYS = ("f_mat", "x_w_min")
TAVARES_KEYS = ("e_inf", "d0", "phi", "sigma", "e_max_ratio", "gamma", "t10_a", "t10_b")
# each breakage law's own keys (its registry row of the scenario; its physics is the row
# of ``breakage.laws.LAWS`` of the same name)
MODEL_KEYS = {
    "exponential": EXPONENTIAL_KEYS,
    "vogel-peukert": VOGEL_PEUKERT_KEYS,
    "tavares": TAVARES_KEYS,
}
BREAKAGE_MODELS = tuple(MODEL_KEYS)
# the shared keys a model does not use, with why: refused, not ignored
UNUSED_BY = {
    "tavares": {
        "split": "its daughters' sizes follow the t10 progeny of the impact",
        "inherit_damage": "its daughters draw their own fracture energies",
    }
}
ENERGY_UNITS = ("specific", "absolute")
SPLITS = ("equal", "random")


@dataclass(frozen=True)
class Breakage:
    """How a particle of the material breaks (docs/model.md §6).

    ``exponential`` (the seed's law, after Vogel & Peukert 2003): at the end of each
    contact the particle breaks with probability P = 1 − exp(−S (E − E_min)) for
    E > E_min (else 0), E its accumulated compression energy, ``specific`` [J/kg] or
    ``absolute`` [J]; ``min_energy`` E_min in that unit, ``selection`` S per unit of
    E.  E sums every contact, those below E_min too, so it calibrates differently
    from the published laws.

    ``vogel-peukert`` (Vogel & Peukert 2003, as published): each ended contact is one
    stressing event of specific energy W [J/kg] (the particle's share of the contact's
    compression energy over its mass); the particle breaks with probability
    P = 1 − exp(−f_mat x (W − x W_min / x)) for W > x W_min / x, else 0, x its diameter
    [m]; ``f_mat`` [kg/(J m)], ``x_w_min`` x W_min [J m/kg].  Events are independent
    draws, so k equal impacts give 1 − exp(−f_mat x k (W − W_min)).  The number of
    daughters is a normal draw (``fragments_mean``, ``fragments_sd``) rounded and
    clipped to [``fragments_min``, ``fragments_max``]; their volumes add up to the
    parent's, ``equal`` or ``random`` (uniform on the simplex: Dirichlet(1, …, 1)).
    Daughters with a diameter below ``min_size`` [m] become fines (they leave the
    simulation, their mass booked).  With ``inherit_damage`` a daughter starts with its
    share of the parent's accumulated energy (by mass), else with none.  Daughters
    appear inside the parent's disc at reduced contact radii and grow to their own,
    their surfaces advancing at ``growth_speed`` [m/s] ("auto": 1 % of the run's
    highest expected speed), in steps of at most 1 % of their radius (docs/model.md §6).

    ``tavares`` (Tavares & King 1998; Tavares 2009): each particle's specific fracture
    energy E_m [J/kg] is drawn from an upper-truncated log-normal with median
    E50(d) = ``e_inf`` (1 + (``d0``/d)^``phi``), spread ``sigma``, truncated at
    ``e_max_ratio`` E50; a contact whose specific energy E_k reaches E_m breaks the
    particle, one below weakens it, E_m ← E_m (1 − D) with
    D = [2γ/(2γ − 5D + 5) · E_k/E_m]^{2γ/5} (``gamma`` γ); the progeny passes
    t10 = ``t10_a`` (1 − exp(−``t10_b`` E_k/E50)) at a tenth of the parent's size.

    ``breaks`` (default true): false keeps the particles whole, so that a run measures
    the stresses the ore takes without changing it; ``record_stresses`` (always where
    ``breaks`` is false) records every ended contact the law decides on (time, particle,
    specific energy, size, mass) in results.h5, the collision spectra from which
    ``millsim grind --route spectra`` computes the rates.

    ``bond_work_index`` Wi [kWh/t] (optional, any model): the run's summary gives Bond's
    energy for its own reduction, W = 10 Wi (1/√P80 − 1/√F80), sizes in µm, beside
    the simulated one.
    """

    min_energy: float | None = None
    selection: float | None = None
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
    e_inf: float | None = None
    d0: float | None = None
    phi: float | None = None
    sigma: float | None = None
    e_max_ratio: float | None = None
    gamma: float | None = None
    t10_a: float | None = None
    t10_b: float | None = None
    f_mat: float | None = None
    x_w_min: float | None = None
    bond_work_index: float | None = None
    breaks: bool = True
    record_stresses: bool = False

    @property
    def records(self) -> bool:
        """Whether its stresses are recorded: asked for, or an ore that does not break
        (whose run is for them)."""
        return self.record_stresses or not self.breaks
