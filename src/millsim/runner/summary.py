"""A run's summary (``summary.json``): the engine's figures, then each observer's
``summary(sim, status)`` (the mill's and breakage's), then the books' warnings."""

from __future__ import annotations

import math
import time as _time

from millsim.engine import integrators as integ
from millsim.engine.simulation import Simulation
from millsim.io.jsonfile import UNDEFINED, strict

# a summary whose energy balance is off by more than this share of the wall work, or
# whose breakage growth stored more than GROWTH_WARN of it, carries a warning
BALANCE_WARN = 0.03
GROWTH_WARN = 1e-3


def summary_of(
    sim: Simulation,
    status: str,
    error: str | None,
    values: dict,
    start: int,
    wall_before: float,
    t_wall: float,
) -> dict:
    """The summary of a run of ``sim`` from step ``start`` that ended with ``status``
    ("ok", "failed", "interrupted") and ``error``; ``values`` the last sample's,
    ``wall_before`` [s] the wall time of the stretches before a resume, ``t_wall`` the
    ``perf_counter`` at this stretch's start.  Keys an observer could not define are
    written as null with their reason (``io.jsonfile.strict``)."""
    wall = wall_before + _time.perf_counter() - t_wall
    steps = sim.state.step - start
    summary = {
        "status": status,
        "error": error,
        "integrator": sim.settings.integrator,
        "dt": sim.dt,
        "steps": steps,
        "time_s": sim.time,
        "n_particles": sim.n_particles,
        **iteration_stats(sim.books.stats, sim.state.step),
        "wall_time_s": wall,
        "particle_steps_per_s": sim.n_particles * steps / max(wall, 1e-12),
        "kinetic_energy_J": values.get("kinetic_energy_J", 0.0),
        "contact_time_s": sim.settings.shortest.t_c,
        "shortest_contact": sim.settings.shortest.what,
        "expected_speed_m_s": sim.settings.expected_speed,
        "skin_m": sim.settings.skin,
        "warnings": list(sim.settings.warnings),
        "event_time_s": sim.event_time_s,
    }
    reasons: dict[str, str] = {}
    for obs in sim.observers:
        if hasattr(obs, "summary"):
            part = dict(obs.summary(sim, status))
            reasons.update(part.pop(UNDEFINED, {}))
            summary["warnings"] += part.pop("warnings", [])
            summary.update(part)
    summary["warnings"] += book_warnings(summary)
    return strict(summary, reasons)


def iteration_stats(stats, steps: int) -> dict[str, float]:
    """The loop's counts (``books.stats``) since t = 0 over ``steps`` steps: evaluations
    per step, the most in one step, unconverged steps, list rebuilds."""
    return {
        "mean_iterations": float(stats[integ.S_EVALS]) / max(steps, 1),
        "max_iterations": int(stats[integ.S_MAX_EVALS]),
        "unconverged_steps": int(stats[integ.S_UNCONVERGED]),
        "rebuilds": int(stats[integ.S_REBUILDS]),
    }


def book_warnings(summary: dict) -> list[str]:
    """Warnings for books that do not close: an energy balance off by more than
    BALANCE_WARN, growth energy above GROWTH_WARN of the walls' work."""
    out = []
    err = summary.get("energy_balance_error")
    if err is not None and math.isfinite(err) and abs(err) > BALANCE_WARN:
        out.append(
            f"the energy balance is off by {100 * err:.1f} % of the shell's work "
            f"(more than {100 * BALANCE_WARN:.0f} %): the time step may not resolve "
            "every contact; try a smaller simulation.dt or the newmark-iterative "
            "integrator (docs/integrators.md)"
        )
    grow, work = summary.get("breakage_growth_energy_J"), summary.get("wall_work_J")
    if grow is not None and work and abs(grow) > GROWTH_WARN * abs(work):
        out.append(
            f"the daughters' growth stored {grow:.3g} J, more than "
            f"{GROWTH_WARN:g} of the walls' work ({work:.3g} J): the breakage "
            "results carry energy of the method's making"
        )
    return out
