"""Parameter studies: a sweep file's cases run on Dask distributed, one table of results.

    table = millsim.sweep.run_sweep("examples/sweeps/speed_fill.toml", "results/sweep")
    table = millsim.sweep.load("results/sweep")      # pandas DataFrame, one row per case
"""

from millsim.sweep.runner import collect, load, run_sweep
from millsim.sweep.spec import Case, Sweep, expand, load_sweep

__all__ = ["Case", "Sweep", "collect", "expand", "load", "load_sweep", "run_sweep"]
