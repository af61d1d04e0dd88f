"""The mill as a plug-in of the engine (``engine.plugins``): a scenario with a [mill]
gets the shell as its last wall, the settled charge as its first particles, and the
mill's measurements (``observers.MillObserver``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from millsim.engine.plugins import Addition
from millsim.mill.observers import MillObserver
from millsim.mill.settling import MillRun
from millsim.scenario import Scenario, Wall

if TYPE_CHECKING:
    from millsim.engine.simulation import Simulation


class MillPlugin:
    """Registered as ``mill``; its handle (``sim.plugins["mill"]``) is the ``MillRun``."""

    name = "mill"

    def wants(self, scn: Scenario) -> bool:
        return scn.mill is not None

    def scene(self, scn: Scenario) -> Addition:
        """The shell wall at angle 0 and the charge settled in it (``MillRun``)."""
        mill = MillRun.from_scenario(scn)
        spec = scn.mill
        shell = Wall(spec.material, mill.wall_vertices, spec.center, mill.omega, spec.ramp_time)
        charge = mill.charge if len(mill.charge.radius) else None
        return Addition([shell], ["the mill shell"], True, charge, mill)

    def attach(self, sim: Simulation, addition: Addition, default_observers: bool) -> MillRun:
        """The mill's observer (with the default observers), whose occupancy the compiled
        sampling keeps."""
        mill = addition.data
        if default_observers:
            sim.row_observer = MillObserver(sim, mill)
            sim.observers.append(sim.row_observer)
        return mill
