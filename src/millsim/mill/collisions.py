"""Collisions one by one (``[output] record_collisions``): the ball charge's collision
spectrum as a list, each contact of the named materials' particles that ended, with its
normal impact energy and effective radius, what the histogram ``/collisions`` bins
without saying who hit whom.  The virtual Bond test's capture model reads it
(``pbm.capture``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from millsim.engine.events import ContactEndFilter
from millsim.engine.plugins import Addition
from millsim.scenario import Scenario

if TYPE_CHECKING:
    import h5py

    from millsim.engine.simulation import Simulation

FIELDS = ("time", "id_a", "id_b", "impact_J", "r_star_m")


class CollisionRecorder:
    """Subscribes to the ended contacts of the materials of ``record_collisions`` and
    keeps one row per contact: its time [s], the two particles' ids (``id_b`` −1 for a
    wall), the normal impact energy ½ m* v_n² at its start [J] and R* [m] (a wall's:
    the particle's radius)."""

    def __init__(self, sim: Simulation):
        wanted = sim.scenario.output.record_collisions
        # by material index: whether its particles' collisions are recorded
        self.chosen = [m.name in wanted for m in sim.scenario.materials]
        self.rows: dict[str, list[float]] = {k: [] for k in FIELDS}
        sim.on_contact_end(self.on_contact_end, ContactEndFilter.every(self.chosen))

    def on_contact_end(self, sim: Simulation, ended: dict) -> None:
        s, m = sim.state, sim.model
        seen: set[tuple[int, int]] = set()
        for r, i in enumerate(ended["particle"].tolist()):
            if not self.chosen[int(s.mat[i])]:
                continue  # (another subscriber's)
            j = int(ended["partner"][r])
            a, b = int(s.ids[i]), int(ended["partner_id"][r]) if j >= 0 else -1
            key = (min(a, b), max(a, b)) if b >= 0 else (a, b)
            if key in seen:  # (the partner's row of the same contact)
                continue
            seen.add(key)
            # a row holds this body's share of the impact, its share of the compliance
            # (engine.store.book_ended): the whole impact is the row over that share
            other = int(s.mat[j]) if j >= 0 else int(m.wall_mat[m.seg_wall[-1 - j]])
            ci, co = float(m.compliance[int(s.mat[i])]), float(m.compliance[other])
            impact = float(ended["impact_J"][r]) * ((ci + co) / ci if ci > 0 else 2.0)
            ri = float(s.radius[i])
            r_star = ri * float(s.radius[j]) / (ri + float(s.radius[j])) if j >= 0 else ri
            for k, v in zip(FIELDS, (sim.time, key[0], key[1], impact, r_star), strict=True):
                self.rows[k].append(float(v))

    def sample(self, sim: Simulation) -> dict[str, float]:
        return {}  # (no series: the rows go to results.h5 at the end)

    def from_rows(self, rows: np.ndarray, sim: Simulation) -> dict[str, np.ndarray]:
        return {}

    def summary(self, sim: Simulation, status: str = "ok") -> dict:
        return {"recorded_collisions": len(self.rows["time"])}

    def write_results(self, f: h5py.File, sim: Simulation) -> None:
        """``/collisions/event_*`` (FIELDS), beside the histogram."""
        c = f.require_group("collisions")
        for k, v in self.rows.items():
            c["event_" + k] = np.asarray(v, np.int64 if k.startswith("id") else float)


class CollisionsPlugin:
    """Registered as ``collisions``: a scenario with ``[output] record_collisions``."""

    name = "collisions"

    def wants(self, scn: Scenario) -> bool:
        return bool(scn.output.record_collisions)

    def scene(self, scn: Scenario) -> Addition:
        return Addition()

    def attach(self, sim: Simulation, addition: Addition, default_observers: bool):
        rec = CollisionRecorder(sim)
        sim.observers.append(rec)
        return rec
