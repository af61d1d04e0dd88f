"""The scenario: every key a run takes, its defaults, units and checks.

``spec`` holds the sections and the TOML reader with its validation, ``materials`` and
``mill`` the materials' and the mill's keys, ``choices`` the names each model slot and
the integrator accept.  Nothing here imports the compiled kernels: a scenario is read
and checked before any of them is loaded.
"""

from millsim.scenario.materials import Interaction, Material
from millsim.scenario.mill import Charge, Lifters, MillSpec
from millsim.scenario.spec import (
    MAX_SPEED,
    ContactSettings,
    OutputSettings,
    Particle,
    Scenario,
    SimulationSettings,
    Wall,
    check_polygon,
    first_crossing,
    load_scenario,
    read_toml,
)

__all__ = [
    "MAX_SPEED",
    "Charge",
    "ContactSettings",
    "Interaction",
    "Lifters",
    "Material",
    "MillSpec",
    "OutputSettings",
    "Particle",
    "Scenario",
    "SimulationSettings",
    "Wall",
    "check_polygon",
    "first_crossing",
    "load_scenario",
    "read_toml",
]
