"""Breakage as a plug-in of the engine (``engine.plugins``): a scenario with a breakable
material gets ``replace.BreakageObserver``, which subscribes to the ended contacts of
those materials and grows daughters on a trigger."""

from __future__ import annotations

from typing import TYPE_CHECKING

from millsim.breakage.replace import BreakageObserver
from millsim.engine.plugins import Addition
from millsim.scenario import Scenario

if TYPE_CHECKING:
    from millsim.engine.simulation import Simulation


class BreakagePlugin:
    """Registered as ``breakage``; its handle (``sim.plugins["breakage"]``) is the
    ``BreakageObserver``."""

    name = "breakage"

    def wants(self, scn: Scenario) -> bool:
        return any(m.breakage is not None for m in scn.materials)

    def scene(self, scn: Scenario) -> Addition:
        return Addition()  # (nothing to add: it changes the particles during the run)

    def attach(
        self, sim: Simulation, addition: Addition, default_observers: bool
    ) -> BreakageObserver:
        """The observer, with or without the default ones: it breaks the particles."""
        obs = BreakageObserver(sim)
        sim.observers.append(obs)
        return obs
