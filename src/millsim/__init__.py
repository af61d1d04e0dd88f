"""millsim: 2D discrete-element simulation of the charge in a tumbling ball mill."""

__version__ = "0.1.0"

from millsim import results  # noqa: E402
from millsim.errors import MillsimError, ScenarioError, SimulationError  # noqa: E402
from millsim.materials import Interaction, Material  # noqa: E402
from millsim.mill import Charge, Lifters, MillSpec  # noqa: E402
from millsim.scenario import (  # noqa: E402
    ContactSettings,
    OutputSettings,
    Particle,
    Scenario,
    SimulationSettings,
    Wall,
    load_scenario,
)
from millsim.simulation import Simulation, run  # noqa: E402

__all__ = [
    "Charge", "ContactSettings", "Interaction", "Lifters", "Material", "MillSpec", "MillsimError",
    "OutputSettings", "Particle",
    "Scenario", "ScenarioError", "Simulation", "SimulationError", "SimulationSettings", "Wall",
    "load_scenario", "results", "run",
]
