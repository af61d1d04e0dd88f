"""The names a scenario may give each model slot and the integrator, with the code the
compiled kernels dispatch on (one row each: docs/adding_a_model.md).

Plain dicts, kept apart from the kernels so that reading and checking a scenario loads
none of them; ``contact.models`` and ``engine.integrators`` implement the codes.
"""

NORMAL = {"hertz": 0, "hooke": 1}
# How a dashpot's coefficient follows from its spring's stiffness and the restitution
# (``contact.models.damping_factor``).
DAMPING = {"tsuji": 0, "viscous": 1, "none": 2}
# The damping that gives each normal law its restitution exactly (``damping = "auto"``).
EXACT_DAMPING = {"hertz": "tsuji", "hooke": "viscous"}
TANGENTIAL = {"mindlin": 0, "coulomb": 1, "mindlin-deresiewicz": 2}
ROLLING = {"none": 0, "constant": 1, "epsd": 2}
# The integrators: a step function each (``engine.integrators.newmark_step``,
# ``verlet_step``), dispatched by the driver ``engine.integrators.advance``.
INTEGRATORS = {"newmark-iterative": 0, "velocity-verlet": 1}
