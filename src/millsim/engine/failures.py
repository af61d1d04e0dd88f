"""The message of a time loop that stopped on a failure (``integrators`` status
NOT_FINITE, ESCAPED or an unresolved overlap): which particle, where, when, and what to
change."""

from __future__ import annotations

from typing import TYPE_CHECKING

from millsim.contact.forces import D_OVERLAP, D_PAIR_I, D_PAIR_J, largest_overlap
from millsim.engine import integrators as integ

if TYPE_CHECKING:
    from millsim.engine.api import Engine


def failure_message(sim: Engine, status: int) -> str:
    """One line on the failure ``status`` of ``sim``'s loop at the state now (for an
    overlap, the pair found again: the force loop keeps the largest ratio, not its
    pair; it is written into the diagnostics ``D_PAIR_I``, ``D_PAIR_J``)."""
    s, st = sim.state, sim.settings
    i = int(sim.books.stats[integ.S_BAD])
    t = sim.time
    if status == integ.NOT_FINITE:
        return (
            f"particle {s.ids[i]} has a non-finite position at t = {t:.6g} s (dt = {sim.dt:.3g} s)"
        )
    if status == integ.ESCAPED:
        b = st.bounds
        return (
            f"particle {s.ids[i]} at ({s.x[i, 0]:.4g}, {s.x[i, 1]:.4g}) m left the domain "
            f"x in [{b[0]:.4g}, {b[1]:.4g}], y in [{b[2]:.4g}, {b[3]:.4g}] m around the "
            f"walls at t = {t:.6g} s"
        )
    m, c, diag = sim.model, sim.lists, sim.outputs.diag
    m.place_walls(t, sim.listing.seg_world)
    _, i, j = largest_overlap(
        s.x, s.radius, c.nb_start, c.nb_j, c.wnb_start, c.wnb_s, sim.listing.seg_world, m.seg_next
    )
    diag[D_PAIR_I], diag[D_PAIR_J] = i, j
    other = f"particle {s.ids[j]}" if j >= 0 else f"wall segment {-1 - j}"
    return (
        f"overlap of {diag[D_OVERLAP]:.0%} of the radius between particle "
        f"{s.ids[i]} and {other} at t = {t:.6g} s: dt = {sim.dt:.3g} s cannot "
        f"resolve this impact (expected speeds up to {st.expected_speed:.3g} m/s; set "
        "simulation.max_speed higher or dt smaller)"
    )
