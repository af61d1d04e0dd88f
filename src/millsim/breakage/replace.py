"""Breakage during a run: the decision at the end of each contact and the replacement
of a parent by its daughters (docs/model.md §6).

``BreakageObserver`` is added to a simulation whose materials break.  It tracks the
contacts of those materials (``Simulation.tracked``: the time loop stops after a step
in which one ended), draws at each ended contact whether the particle breaks, and
replaces a broken parent between two steps:

* the daughters' volumes add up to the parent's, their masses are the parent's share
  by volume (the last one takes the rest, so the sum is the parent's mass to
  round-off); those below ``min_size`` are fines, booked by mass and momentum;
* they take the parent's velocity and spin: linear momentum is kept, and kinetic
  energy is never created (translation equal, spin energy smaller);
* they appear on a ring inside the parent's disc at contact radii shrunk by one
  factor s ≤ 1 (so that they overlap neither each other nor stick out of the disc),
  smaller still if needed so that their contacts with the parent's neighbours hold
  no more elastic energy than the parent's did (computed with the force loop's own
  contact geometry); the event never raises kinetic plus elastic energy;
* their contact radii then grow to their own, the surfaces advancing at
  ``growth_speed``, in increments of 1 % of the radius, each taken only while the
  daughter is pressed less than 2 % of its radius into any neighbour (a jammed one
  waits for the tumbling charge to make room): each presses them a little into each
  other and their neighbours, which the run measures (``breakage_growth_energy_J``).

Its attributes are plain data: a checkpoint holds them, and a resumed run breaks the
same particles at the same steps (the draws of a step come from a generator seeded by
the scenario's seed and the step).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from millsim.breakage.laws import (
    fragment_count,
    probability,
    tavares_damage,
    tavares_e50,
    tavares_fractions,
    tavares_strength,
    tavares_t10,
    volume_fractions,
)
from millsim.contact.forces import R_WALL, contact_energy
from millsim.contact.walls import contact_point, place_segments
from millsim.io.jsonfile import UNDEFINED

if TYPE_CHECKING:
    from millsim.breakage.spec import Breakage
    from millsim.engine.simulation import Simulation

GROWTH_STEP = 0.01  # a daughter's radius grows by at most this fraction at a time
GROWTH_AUTO = 0.01  # growth_speed = "auto": this fraction of the highest expected speed
# a growing daughter pressed deeper than this fraction of its radius into a neighbour
# waits (a few times the overlap of a ball resting in a bed)
GROWTH_MAX_OVERLAP = 0.02
RING = 0.5  # the daughters' centres on a ring of this fraction of the parent's radius
STREAM = 0xB2EA  # the breakage draws' stream of the scenario's seed
EVENT_FIELDS = ("time", "parent_id", "parent_diameter_m", "parent_material", "daughters",
                "fines", "energy_J", "x", "y", "fines_kg", "shrink", "t10")  # fmt: skip


class BreakageObserver:
    """Breaks the particles of breakable materials during a run and measures it.

    Series: ``ore_p50_m``, ``ore_p80_m`` (sizes 50 % and 80 % of the ore's mass pass,
    fines included), ``fines_mass_kg``, ``breakage_events``.  The summary's keys are
    in ``summary``; the events go to ``results.h5`` (``/breakage``).
    """

    def __init__(self, sim: Simulation):
        scn = sim.scenario
        s = sim.state
        self.mats = [k for k, m in enumerate(scn.materials) if m.breakage is not None]
        self.seed = int(scn.simulation.seed)
        nm = len(scn.materials)
        self.feed_kg = np.array([float(s.mass[s.mat == k].sum()) for k in range(nm)])
        self.fines_kg = np.zeros(nm)
        self.fines_momentum = np.zeros(2)  # what the fines took away [kg m/s]
        self.events: dict[str, list[float]] = {k: [] for k in EVENT_FIELDS}
        self.daughter_ids: list[float] = []  # the events' daughters, one after the other
        # daughters growing to their radii: id, own radius, first radius, start, end [s]
        self.growing: dict[str, list[float]] = {k: [] for k in ("id", "target", "first",
                                                                "t0", "t1")}  # fmt: skip
        self.grow_every = 1  # steps between two growth increments
        self.next_growth = -1  # the step of the next increment (-1: none)
        self.growth_energy_J = 0.0  # elastic energy the growth put into contacts
        self.removed_energy_J = 0.0  # elastic and spin energy the events took out, fines'
        self.psd: dict[str, list[float]] = {k: [] for k in ("time", "p50", "p80", "fines",
                                                            "events")}  # fmt: skip
        self._record(sim, -math.inf)
        sim.track_contacts = True
        sim.tracked[self.mats] = True
        for k in self.mats:  # (below E_min the law has nothing to decide: P = 0)
            spec = self.spec(sim, k)
            sim.track_threshold[k] = spec.min_energy if spec.model == "exponential" else 0.0
            sim.track_specific[k] = spec.energy == "specific"
        sim.contact_end_handlers.append(self.on_contact_end)

    # ---------------------------------------------------------------- decisions
    def spec(self, sim: Simulation, mat: int) -> Breakage:
        return sim.scenario.materials[mat].breakage

    def on_contact_end(self, sim: Simulation, ended: dict) -> None:
        """Each ended contact of a breakable particle is one chance to break it:
        ``exponential``, a draw against P(E) of its accumulated energy
        (``laws.probability``); ``tavares``, the contact's specific energy E_k against
        the particle's fracture energy (drawn at its first contact end), which an
        impact below it lowers (``laws.tavares_damage``).  The parents are then
        replaced, one after the other, in the order of the contacts."""
        s = sim.state
        rng = np.random.default_rng([self.seed, STREAM, s.step])
        growing = set(int(q) for q in self.growing["id"])
        parents: dict[int, float] = {}  # id: the breaking contact's E_k [J/kg] (tavares)
        for r, i in enumerate(ended["particle"].tolist()):
            pid = int(s.ids[i])
            if pid in parents or pid in growing:  # (a growing daughter does not break)
                continue
            spec = self.spec(sim, int(s.mat[i]))
            if spec.model == "tavares":
                e_k = float(ended["energy_J"][r]) / s.mass[i]
                if s.strength[i] <= 0.0:
                    s.strength[i] = tavares_strength(spec, self.size(sim, i), rng)
                if e_k >= s.strength[i]:
                    parents[pid] = e_k
                else:
                    s.strength[i] *= 1.0 - tavares_damage(spec, e_k, s.strength[i])
                continue
            e = s.damage[i] / s.mass[i] if spec.energy == "specific" else s.damage[i]
            p = float(probability(spec, e))
            if p > 0.0 and rng.random() < p:
                parents[pid] = math.nan
        for pid, e_k in parents.items():
            self.replace(sim, int(np.flatnonzero(s.ids == pid)[0]), rng, e_k)
        if parents:
            self._record(sim, sim.time)

    def size(self, sim: Simulation, i: int) -> float:
        """Particle i's diameter [m] by its mass (``diameters``)."""
        return float(self.diameters(sim, np.array([i]))[0])

    @staticmethod
    def diameters(sim: Simulation, index: np.ndarray) -> np.ndarray:
        """The diameters [m] of the particles ``index`` by their masses (a growing
        daughter's contact radius is smaller than its size)."""
        s = sim.state
        rho = np.asarray([m.density for m in sim.scenario.materials])[s.mat[index]]
        return 2.0 * np.cbrt(3.0 * s.mass[index] / (4.0 * math.pi * rho))

    # ---------------------------------------------------------------- replacement
    def replace(self, sim: Simulation, i: int, rng: np.random.Generator,
                e_k: float = math.nan) -> None:  # fmt: skip
        """Replace particle i by its daughters (module docstring); ``e_k``: the breaking
        contact's specific energy [J/kg] (tavares: it sets t10)."""
        s = sim.state
        mat = int(s.mat[i])
        spec = self.spec(sim, mat)
        material = sim.scenario.materials[mat]
        n = fragment_count(spec, rng)
        r_p, m_p, x_p = float(s.radius[i]), float(s.mass[i]), s.x[i].copy()
        v_p, w_p = s.v[i].copy(), float(s.w[i])
        t10 = math.nan
        forced = np.zeros(n, bool)
        if spec.model == "tavares":  # the t10 family's fines, then n daughters above
            d_p = self.size(sim, i)
            t10 = tavares_t10(spec, e_k, tavares_e50(spec, d_p))
            part, frac = tavares_fractions(spec, d_p, t10, n, rng)
            frac = np.concatenate([frac, [part]])
            forced = np.concatenate([np.zeros(len(frac) - 1, bool), [True]])
            n = len(frac) - 1
        else:
            frac = volume_fractions(spec, n, rng)
        radius = r_p * np.cbrt(frac)
        mass = m_p * frac
        mass[-1] = m_p - float(mass[:-1].sum())
        fine = (2.0 * radius < spec.min_size) | forced
        keep = ~fine
        k = int(keep.sum())
        fines = float(mass[fine].sum())
        self.fines_kg[mat] += fines
        self.fines_momentum += fines * v_p
        # positions on a ring inside the parent's disc, turned by a random angle
        if k == 1:
            pos = x_p[None, :]
        else:
            ang = rng.uniform(0.0, 2.0 * math.pi) + 2.0 * math.pi * np.arange(k) / max(k, 1)
            pos = x_p + RING * r_p * np.column_stack([np.cos(ang), np.sin(ang)])
        rk = radius[keep]
        shrink = 1.0
        if k >= 2:
            chord = 2.0 * RING * r_p * math.sin(math.pi / k)
            pairs = rk + np.roll(rk, -1)
            shrink = min(1.0, (1.0 - RING) * r_p / float(rk.max()), chord / float(pairs.max()))
        before = self._contact_energy(sim, i, x_p[None, :], np.array([r_p]))
        after = self._contact_energy(sim, i, pos, shrink * rk)
        while after > before and shrink > 1e-3:  # no more elastic energy than the parent's
            shrink = max(0.8 * shrink, 1e-3)
            after = self._contact_energy(sim, i, pos, shrink * rk)
        inertia = 0.4 * mass[keep] * rk**2
        damage = float(s.damage[i])
        ev = self.events
        ev["time"].append(sim.time)
        ev["parent_id"].append(float(s.ids[i]))
        ev["parent_diameter_m"].append(2.0 * r_p)
        ev["parent_material"].append(float(mat))
        ev["daughters"].append(float(k))
        ev["fines"].append(float(n - k))
        ev["energy_J"].append(damage)
        ev["x"].append(float(x_p[0]))
        ev["y"].append(float(x_p[1]))
        ev["fines_kg"].append(fines)
        ev["shrink"].append(shrink)
        ev["t10"].append(t10)
        mask = np.zeros(sim.n_particles, bool)
        mask[i] = True
        booked = sim.removed_energy  # (the changes of the set book what they take out)
        sim.remove_particles(mask)
        if k > 0:
            share = mass[keep] / m_p if spec.inherit_damage else np.zeros(k)
            ids = sim.append_particles(material.name, pos, shrink * rk, v=np.tile(v_p, (k, 1)),
                                       w=np.full(k, w_p), damage=damage * share,
                                       mass=mass[keep], inertia=inertia)  # fmt: skip
            self.daughter_ids.extend(float(q) for q in ids)
        self.removed_energy_J += sim.removed_energy - booked
        if k == 0:
            return
        if shrink < 1.0:
            speed = spec.growth_speed if spec.growth_speed != "auto" else \
                GROWTH_AUTO * sim.expected_speed  # fmt: skip
            everys = []
            for q, r in zip(ids.tolist(), rk.tolist(), strict=True):
                span = (1.0 - shrink) * r / speed
                self.growing["id"].append(float(q))
                self.growing["target"].append(r)
                self.growing["first"].append(shrink * r)
                self.growing["t0"].append(sim.time)
                self.growing["t1"].append(sim.time + span)
                # increments of at most GROWTH_STEP of the radius
                everys.append(max(1, int(span / sim.dt * GROWTH_STEP / (1.0 - shrink))))
            every = min(everys)
            self.grow_every = every if self.next_growth < 0 else min(self.grow_every, every)
            if self.next_growth < 0:
                self.next_growth = s.step + self.grow_every

    def _contact_energy(self, sim: Simulation, i: int, pos: np.ndarray,
                        radius: np.ndarray) -> float:  # fmt: skip
        """Elastic energy [J] of the contacts that discs ``pos``, ``radius`` (of particle
        i's material) would have with i's listed partners and wall segments: the force
        loop's geometry (``contact_point``) and spring energy, so that for i itself it is
        what the loop stores in i's contacts."""
        s, m, c = sim.state, sim.model, sim.lists
        mat = int(s.mat[i])
        row, key = c.pairs()
        partners = np.concatenate([key[row == i], row[key == i]])
        e = 0.0
        for j in partners.tolist():
            d = np.hypot(*(s.x[j] - pos).T)
            rs = radius + s.radius[j]
            over = rs - d
            for q in np.flatnonzero(over > 0.0).tolist():
                rstar = radius[q] * s.radius[j] / rs[q]
                e += contact_energy(m.pair, mat, int(s.mat[j]), float(over[q]), float(rstar))
        segs = c.wnb_s[c.wnb_start[i]:c.wnb_start[i + 1]]
        if len(segs):
            place_segments(sim.time, m.seg_local, m.seg_wall, m.wall_center, m.wall_w,
                           m.wall_ramp, sim.seg_world)  # fmt: skip
        for sg in segs.tolist():
            mw = int(m.wall_mat[m.seg_wall[sg]])
            for q in range(len(radius)):
                ok, qx, qy = contact_point(float(pos[q, 0]), float(pos[q, 1]), sim.seg_world,
                                           sg, m.seg_next)  # fmt: skip
                if ok:
                    over = radius[q] - math.hypot(qx - pos[q, 0], qy - pos[q, 1])
                    if over > 0.0:
                        e += contact_energy(m.pair, mat, mw, over, float(radius[q]))
        return e

    # ---------------------------------------------------------------- growth
    def due_step(self) -> int:
        """The step after which the next growth increment is due (-1: none)."""
        return self.next_growth

    def on_step(self, sim: Simulation) -> None:
        """Grow each growing daughter's contact radius by GROWTH_STEP of its own, unless
        it is pressed into a neighbour deeper than GROWTH_MAX_OVERLAP of its radius
        (jammed: it waits for the charge to make room); measure the elastic energy the
        growth adds."""
        g = self.growing
        s = sim.state
        where = {int(q): k for k, q in enumerate(s.ids.tolist())}
        alive = [k for k, q in enumerate(g["id"]) if int(q) in where]
        index = np.asarray([where[int(g["id"][k])] for k in alive], np.int64)
        deep = self._largest_overlap(sim, index)
        grow = [k for k, d in zip(alive, deep.tolist(), strict=True) if d < GROWTH_MAX_OVERLAP]
        if grow:
            rows = np.asarray([where[int(g["id"][k])] for k in grow], np.int64)
            radius = np.minimum(s.radius[rows] + GROWTH_STEP * np.asarray(g["target"])[grow],
                                np.asarray(g["target"])[grow])  # fmt: skip
            booked = sim.removed_energy  # (a resize books the elastic energy it adds)
            sim.resize(rows, radius)
            self.growth_energy_J += booked - sim.removed_energy
        keep = [k for k in alive
                if s.radius[where[int(g["id"][k])]] < g["target"][k]]  # fmt: skip
        for key in g:
            g[key] = [g[key][k] for k in keep]
        self.next_growth = s.step + self.grow_every if g["id"] else -1

    def _largest_overlap(self, sim: Simulation, index: np.ndarray) -> np.ndarray:
        """The largest overlap of each particle ``index`` with a listed partner or wall
        segment, as a fraction of its radius."""
        s, m, c = sim.state, sim.model, sim.lists
        out = np.zeros(len(index))
        if not len(index):
            return out
        row, key = c.pairs()
        pos = {int(i): q for q, i in enumerate(index.tolist())}
        mine = np.isin(row, index) | np.isin(key, index)
        a, b = row[mine], key[mine]
        over = s.radius[a] + s.radius[b] - np.hypot(*(s.x[a] - s.x[b]).T)
        for i, j, o in zip(a.tolist(), b.tolist(), over.tolist(), strict=True):
            for p in (i, j):
                if p in pos:
                    out[pos[p]] = max(out[pos[p]], o / s.radius[p])
        place_segments(sim.time, m.seg_local, m.seg_wall, m.wall_center, m.wall_w, m.wall_ramp,
                       sim.seg_world)  # fmt: skip
        for i, q in pos.items():
            for sg in c.wnb_s[c.wnb_start[i]:c.wnb_start[i + 1]].tolist():
                ok, qx, qy = contact_point(float(s.x[i, 0]), float(s.x[i, 1]), sim.seg_world,
                                           sg, m.seg_next)  # fmt: skip
                if ok:
                    o = s.radius[i] - math.hypot(qx - s.x[i, 0], qy - s.x[i, 1])
                    out[q] = max(out[q], o / s.radius[i])
        return out

    # ---------------------------------------------------------------- measurements
    def ore_sizes(self, sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
        """(diameters [m], masses [kg]) of the breakable materials' particles, sizes from
        their masses (a growing daughter has its own size)."""
        s = sim.state
        mask = np.isin(s.mat, self.mats)
        return self.diameters(sim, np.flatnonzero(mask)), s.mass[mask]

    def passing(self, sim: Simulation, fraction: float) -> float:
        """The size [m] that ``fraction`` of the ore's mass passes (particles and fines;
        fines count as passing ``min_size``), linear between particle sizes."""
        d, w = self.ore_sizes(sim)
        fines = float(self.fines_kg[self.mats].sum())
        total = float(w.sum()) + fines
        if total <= 0.0:
            return math.nan
        order = np.argsort(d, kind="stable")
        size = np.concatenate([[min(self.spec(sim, k).min_size for k in self.mats)], d[order]])
        cum = np.concatenate([[fines], fines + np.cumsum(w[order])]) / total
        if fraction <= cum[0]:
            return float(size[0])
        return float(np.interp(fraction, cum, size))

    def _record(self, sim: Simulation, t: float) -> None:
        self.psd["time"].append(t)
        self.psd["p50"].append(self.passing(sim, 0.5))
        self.psd["p80"].append(self.passing(sim, 0.8))
        self.psd["fines"].append(float(self.fines_kg.sum()))
        self.psd["events"].append(float(len(self.events["time"])))

    def sample(self, sim: Simulation) -> dict[str, float]:
        return {"ore_p50_m": self.psd["p50"][-1], "ore_p80_m": self.psd["p80"][-1],
                "fines_mass_kg": self.psd["fines"][-1],
                "breakage_events": self.psd["events"][-1]}  # fmt: skip

    def from_rows(self, rows: np.ndarray, sim: Simulation) -> dict[str, np.ndarray]:
        """The size distribution at the samples' times: it changes at events only, and a
        sample taken in the loop at an event's step comes before the event."""
        from millsim.engine.sampling import ROW_TIME

        k = np.searchsorted(np.asarray(self.psd["time"]), rows[:, ROW_TIME], side="left") - 1
        return {"ore_p50_m": np.asarray(self.psd["p50"])[k],
                "ore_p80_m": np.asarray(self.psd["p80"])[k],
                "fines_mass_kg": np.asarray(self.psd["fines"])[k],
                "breakage_events": np.asarray(self.psd["events"])[k]}  # fmt: skip

    def summary(self, sim: Simulation) -> dict:
        d, w = self.ore_sizes(sim)
        feed = float(self.feed_kg[self.mats].sum())
        fines = float(self.fines_kg[self.mats].sum())
        work = float(sum(sim.acc[R_WALL + 2 * k] for k in range(len(sim.model.wall_w))))
        return {
            "breakage_events": len(self.events["time"]),
            "ore_mass_kg": float(w.sum()),
            "fines_mass_kg": fines,
            "ore_feed_mass_kg": feed,
            "p50_m": self.passing(sim, 0.5),
            "p80_m": self.passing(sim, 0.8),
            "specific_energy_kWh_per_t": work / 3.6e6 / (feed / 1e3) if feed > 0 else math.nan,
            "energy_per_fines_kWh_per_t": work / 3.6e6 / (fines / 1e3) if fines > 0
            else math.nan,
            "breakage_growth_energy_J": self.growth_energy_J,
            "breakage_removed_energy_J": self.removed_energy_J,
            UNDEFINED: {  # (for the values that are NaN)
                "p50_m": "no particles of a breakable material in the scene",
                "p80_m": "no particles of a breakable material in the scene",
                "specific_energy_kWh_per_t": "no particles of a breakable material at the start",
                "energy_per_fines_kWh_per_t": "no fines made yet",
            },
        }
