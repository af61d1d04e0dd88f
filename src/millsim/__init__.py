"""millsim: 2D discrete-element simulation of the charge in a tumbling ball mill."""

from millsim import results
from millsim.breakage.plugin import BreakagePlugin
from millsim.engine import plugins
from millsim.engine.simulation import Simulation
from millsim.errors import MillsimError, ScenarioError, SimulationError
from millsim.mill.collisions import CollisionsPlugin
from millsim.mill.plugin import MillPlugin
from millsim.runner import run
from millsim.scenario import (
    Charge,
    ContactSettings,
    Interaction,
    Lifters,
    Material,
    MillSpec,
    OutputSettings,
    Particle,
    Scenario,
    SimulationSettings,
    Wall,
    load_scenario,
)
from millsim.version import __version__

# the plug-ins join the engine here, in this order (their observers' order): the engine
# imports none of them, and they reach it only through its plug-in API
plugins.register(MillPlugin())
plugins.register(BreakagePlugin())
plugins.register(CollisionsPlugin())

__all__ = [
    "Charge",
    "ContactSettings",
    "Interaction",
    "Lifters",
    "Material",
    "MillSpec",
    "MillsimError",
    "OutputSettings",
    "Particle",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "SimulationError",
    "SimulationSettings",
    "Wall",
    "__version__",
    "load_scenario",
    "results",
    "run",
]
