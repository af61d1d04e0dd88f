"""Population balances fed by DEM results: the batch grinding equation (``batch``).

    g = BatchGrinding(sqrt2_classes(0.016, 12), rates_per_s, b)
    m = g.mass_fractions(feed, times_s)       # [len(times), 12]
    p80 = size_passing(g.sizes, m, 0.8)        # [m]

Rates and breakage functions measured from a breakage run, the locked-cycle Bond test
and ``millsim grind`` build on it (issue 34: not yet here).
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
