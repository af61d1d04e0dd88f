"""millsim: 2D discrete-element simulation of the charge in a tumbling ball mill."""

from millsim import results
from millsim.engine.simulation import Simulation, run
from millsim.errors import MillsimError, ScenarioError, SimulationError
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

# the layers' one upward link: settling a mill's charge runs a Simulation, so the engine
# takes the mill's setup from here instead of importing the mill package
Simulation.mill_setup = MillRun.from_scenario

__all__ = [
    "Charge", "ContactSettings", "Interaction", "Lifters", "Material", "MillSpec", "MillsimError",
    "OutputSettings", "Particle",
    "Scenario", "ScenarioError", "Simulation", "SimulationError", "SimulationSettings", "Wall",
    "__version__", "load_scenario", "results", "run",
]
