"""millsim: 2D discrete-element simulation of the charge in a tumbling ball mill."""

from millsim import results
from millsim.breakage.replace import BreakageObserver
from millsim.engine.simulation import Simulation, run
from millsim.errors import MillsimError, ScenarioError, SimulationError
from millsim.mill.observers import MillObserver
from millsim.mill.settling import MillRun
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

# the layers' upward links, made here and nowhere else: settling a mill's charge runs a
# Simulation, and the mill's and breakage's observers read one, so the engine takes the
# mill's setup and those observers from here instead of importing the packages above it
Simulation.mill_setup = MillRun.from_scenario
Simulation.mill_observer_type = MillObserver
Simulation.breakage_observer_type = BreakageObserver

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
