"""Population balances fed by DEM results: the batch grinding equation (``batch``).

    g = BatchGrinding(sqrt2_classes(0.016, 12), rates_per_s, b)
    m = g.mass_fractions(feed, times_s)       # [len(times), 12]
    p80 = size_passing(g.sizes, m, 0.8)        # [m]

On it: the rates and breakage function of a breakage run from its events
(``rates.fit``) or its recorded stresses (``spectra.fit_spectra``), from a ball
charge's collisions by capture (``capture.capture_rates``), the grinding curve and its
tables (``grind``: ``millsim grind``), and Bond's locked cycles with the Bond mill's
slice (``bond``: ``millsim bond``, run by ``sweep.bond``).
"""

from millsim.pbm.batch import (
    BatchGrinding,
    fraction_below,
    passing,
    reid,
    size_passing,
    sqrt2_classes,
)

__all__ = [
    "BatchGrinding",
    "fraction_below",
    "passing",
    "reid",
    "size_passing",
    "sqrt2_classes",
]
