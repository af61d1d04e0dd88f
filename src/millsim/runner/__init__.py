"""One run above the engine: the time loop with its output, checkpoints and summary.

summary = millsim.run("examples/two_balls.toml", out="results/two_balls")
summary = millsim.run(Simulation(scn), duration=0.5)
"""

from __future__ import annotations

from pathlib import Path

from millsim.engine.simulation import Simulation
from millsim.runner.driver import run as run_simulation
from millsim.scenario import Scenario


def run(what: Simulation | Scenario | str | Path, out: str | Path | None = None, **kw) -> dict:
    """Run a simulation, a scenario (object or TOML path) or resume one; returns the
    summary (``runner.driver.run``: ``duration``, ``progress``, ``resume``)."""
    if isinstance(what, Simulation):
        return run_simulation(what, out=out, **kw)
    if not isinstance(what, Scenario):
        what = Scenario.from_toml(what)
    return run_simulation(Simulation(what), out=out, **kw)


__all__ = ["run", "run_simulation"]
