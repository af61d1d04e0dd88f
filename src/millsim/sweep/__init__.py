"""Parameter studies: a sweep file's cases run on Dask distributed, one table of results.

table = millsim.sweep.run_sweep("examples/sweeps/speed_fill.toml", "results/sweep")
table = millsim.sweep.load("results/sweep")      # pandas DataFrame, one row per case
stats = millsim.sweep.load_stats("results/sweep")  # one row per case over its seeds
"""

from millsim.io.tables import load, load_stats
from millsim.sweep.runner import collect, run_sweep, stats
from millsim.sweep.spec import Case, Sweep, expand, load_sweep

__all__ = [
    "Case",
    "Sweep",
    "collect",
    "expand",
    "load",
    "load_stats",
    "load_sweep",
    "run_sweep",
    "stats",
]
