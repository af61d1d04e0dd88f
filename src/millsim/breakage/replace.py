"""Breakage during a run: the decision at the end of each contact and the replacement
of a parent by its daughters (docs/model.md §6).

``BreakageObserver`` is added to a simulation whose materials break.  It subscribes
to the contacts of those materials (``Simulation.on_contact_end``: the time loop stops
after a step in which one ended), draws at each ended contact whether the particle breaks, and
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
* their contact radii then grow to their own into free space only: the daughters of
  one event that lie together grow as one cluster, radii and offsets from its centre
  of mass scaled by one factor (at most 1 % of the radius at a time, the surfaces advancing at
  ``growth_speed`` on average), so that their own gaps scale and their centre of mass
  stays; a step that would make or deepen a contact with any other particle or a wall
  is not taken: growth stores no elastic energy and makes no stressing event
  (``breakage_growth_energy_J`` measures what it stored, zero to round-off).  A
  daughter pressed into its neighbours waits for the tumbling charge to free it; it
  keeps its full mass, and does not break until it has grown.

Its attributes are plain data: a checkpoint holds them, and a resumed run breaks the
same particles at the same steps (the draws of a step come from a generator seeded by
the scenario's seed and the step).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from millsim.breakage.growth import GROWTH_STEP, grow
from millsim.breakage.laws import LAWS, Stress, bond_energy, fragment_count
from millsim.contact.forces import R_WALL, contact_energy
from millsim.contact.walls import contact_point
from millsim.engine.events import ContactEndFilter
from millsim.io.jsonfile import UNDEFINED

if TYPE_CHECKING:
    import h5py

    from millsim.engine.simulation import Simulation
    from millsim.scenario.breakage import Breakage

GROWTH_AUTO = 0.01  # growth_speed = "auto": this fraction of the highest expected speed
RING = 0.5  # the daughters' centres on a ring of this fraction of the parent's radius
STREAM = 0xB2EA  # the breakage draws' stream of the scenario's seed
EVENT_FIELDS = (
    "time",
    "parent_id",
    "parent_diameter_m",
    "parent_material",
    "daughters",
    "fines",
    "energy_J",
    "x",
    "y",
    "fines_kg",
    "shrink",
    "t10",
    "event_energy_J_per_kg",
)
STRESS_FIELDS = ("time", "particle_id", "energy_J_per_kg", "size_m", "mass_kg")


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
        self.daughter_masses: list[float] = []  # and their masses [kg]
        # every ended contact a law decided on, where the material records them
        # (``record_stresses``): the spectra route's data (``pbm.spectra``)
        self.stresses: dict[str, list[float]] = {k: [] for k in STRESS_FIELDS}
        # daughters growing to their radii: id, own radius, first radius, start, end [s]
        # (family: the event that made it; a family grows together)
        self.growing: dict[str, list[float]] = {
            k: [] for k in ("id", "target", "first", "t0", "t1", "family")
        }
        self.grow_every = 1  # steps between two growth increments
        self.next_growth = -1  # the step of the next increment (-1: none)
        self.growth_energy_J = 0.0  # elastic energy the growth put into contacts
        self.removed_energy_J = 0.0  # elastic and spin energy the events took out, fines'
        # compression energy the broken parents had taken up, less what daughters inherit
        # [J] (with the damage of the ore in the scene: what the ore absorbed)
        self.absorbed_broken_J = 0.0
        self.absorbed_start_J = float(s.damage[np.isin(s.mat, self.mats)].sum())
        self.feed_p80 = math.nan  # F80 [m], the ore's P80 at the start
        self.psd: dict[str, list[float]] = {
            k: [] for k in ("time", "p50", "p80", "fines", "events")
        }
        self._record(sim, -math.inf)
        self.feed_p80 = self.psd["p80"][0]
        sim.track_contacts = True  # (every contact's energy is booked to the damage)
        sim.on_contact_end(self.on_contact_end, self.contact_filter(sim))
        sim.add_trigger(self)

    def contact_filter(self, sim: Simulation) -> ContactEndFilter:
        """The ended contacts the laws decide on: those of the breakable materials, at
        or above the exponential law's ``min_energy`` [J or J/kg] and Vogel & Peukert's
        x W_min per event (below them P = 0: nothing to decide)."""
        which = ContactEndFilter.none(len(sim.scenario.materials))
        for k in self.mats:
            spec = self.spec(sim, k)
            which.materials[k] = True
            which.min_energy[k], which.min_share[k] = LAWS[spec.model].gate(spec)
            which.per_kg[k] = spec.energy == "specific"
        return which

    # ---------------------------------------------------------------- decisions
    def spec(self, sim: Simulation, mat: int) -> Breakage:
        return sim.scenario.materials[mat].breakage

    def on_contact_end(self, sim: Simulation, ended: dict) -> None:
        """Each ended contact of a breakable particle is one chance to break it, decided
        by its material's law (``laws.LAWS``): ``exponential``, a draw against P(E) of
        its accumulated energy; ``vogel-peukert``, a draw against P(W, x) of the
        contact's own specific energy W; ``tavares``, the contact's specific energy E_k
        against the particle's fracture energy (drawn at its first contact end), which
        an impact below it lowers.  The parents are then replaced, one after the
        other, in the order of the contacts."""
        s = sim.state
        rng = np.random.default_rng([self.seed, STREAM, s.step])
        growing = set(int(q) for q in self.growing["id"])
        parents: dict[int, float] = {}  # id: the breaking contact's E_k [J/kg]
        mats = set(self.mats)
        for r, i in enumerate(ended["particle"].tolist()):
            if int(s.mat[i]) not in mats:  # (another subscriber's)
                continue
            pid = int(s.ids[i])
            # (a growing daughter does not break: at its shrunk contact radius with its
            # full mass its own daughters would be shrunk again, and press deeper)
            if pid in parents or pid in growing:
                continue
            spec = self.spec(sim, int(s.mat[i]))
            e_k = float(ended["energy_J"][r]) / s.mass[i]
            stress = Stress(e_k, self.size(sim, i), s.damage[i], s.mass[i], s.strength[i])
            if spec.records:
                for key, v in zip(
                    STRESS_FIELDS, (sim.time, pid, e_k, stress.size, stress.mass), strict=True
                ):
                    self.stresses[key].append(float(v))
            if not spec.breaks:
                continue
            breaks, s.strength[i] = LAWS[spec.model].decide(spec, stress, rng)
            if breaks:
                parents[pid] = e_k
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
    def replace(
        self, sim: Simulation, i: int, rng: np.random.Generator, e_k: float = math.nan
    ) -> None:
        """Replace particle i by its daughters (module docstring); ``e_k``: the breaking
        contact's specific energy [J/kg] (tavares: it sets t10)."""
        s = sim.state
        mat = int(s.mat[i])
        spec = self.spec(sim, mat)
        material = sim.scenario.materials[mat]
        n = fragment_count(spec, rng)
        # r_p its own radius (by mass), r_c its contact radius (smaller while it grows)
        r_p, r_c = 0.5 * self.size(sim, i), float(s.radius[i])
        m_p, x_p = float(s.mass[i]), s.x[i].copy()
        v_p, w_p = s.v[i].copy(), float(s.w[i])
        # (tavares: the t10 family's fines, forced, then n daughters above them)
        frac, forced, t10 = LAWS[spec.model].progeny(spec, 2.0 * r_p, e_k, n, rng)
        n = len(frac) - int(forced.sum())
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
            pos = x_p + RING * r_c * np.column_stack([np.cos(ang), np.sin(ang)])
        rk = radius[keep]
        shrink = min(1.0, r_c / float(rk.max())) if k else 1.0
        if k >= 2:
            chord = 2.0 * RING * r_c * math.sin(math.pi / k)
            pairs = rk + np.roll(rk, -1)
            shrink = min(1.0, (1.0 - RING) * r_c / float(rk.max()), chord / float(pairs.max()))
        before = self._contact_energy(sim, i, x_p[None, :], np.array([r_c]))
        after = self._contact_energy(sim, i, pos, shrink * rk)
        while after > before and shrink > 1e-3:  # no more elastic energy than the parent's
            shrink = max(0.8 * shrink, 1e-3)
            after = self._contact_energy(sim, i, pos, shrink * rk)
        inertia = 0.4 * mass[keep] * rk**2
        damage = float(s.damage[i])
        self.absorbed_broken_J += damage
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
        ev["event_energy_J_per_kg"].append(e_k)
        ev["t10"].append(t10)
        mask = np.zeros(sim.n_particles, bool)
        mask[i] = True
        booked = sim.removed_energy  # (the changes of the set book what they take out)
        sim.remove_particles(mask)
        if k > 0:
            share = mass[keep] / m_p if spec.inherit_damage else np.zeros(k)
            self.absorbed_broken_J -= damage * float(share.sum())
            ids = sim.append_particles(
                material.name,
                pos,
                shrink * rk,
                v=np.tile(v_p, (k, 1)),
                w=np.full(k, w_p),
                damage=damage * share,
                mass=mass[keep],
                inertia=inertia,
            )
            self.daughter_ids.extend(float(q) for q in ids)
            self.daughter_masses.extend(float(q) for q in mass[keep])
        self.removed_energy_J += sim.removed_energy - booked
        if k == 0:
            return
        if shrink < 1.0:
            speed = (
                spec.growth_speed
                if spec.growth_speed != "auto"
                else GROWTH_AUTO * sim.settings.expected_speed
            )
            everys = []
            for q, r in zip(ids.tolist(), rk.tolist(), strict=True):
                span = (1.0 - shrink) * r / speed
                self.growing["id"].append(float(q))
                self.growing["target"].append(r)
                self.growing["first"].append(shrink * r)
                self.growing["t0"].append(sim.time)
                self.growing["t1"].append(sim.time + span)
                self.growing["family"].append(float(len(self.events["time"]) - 1))
                # increments of at most GROWTH_STEP of the radius
                everys.append(max(1, int(span / sim.dt * GROWTH_STEP / (1.0 - shrink))))
            every = min(everys)
            self.grow_every = every if self.next_growth < 0 else min(self.grow_every, every)
            if self.next_growth < 0:
                self.next_growth = s.step + self.grow_every

    def _contact_energy(
        self, sim: Simulation, i: int, pos: np.ndarray, radius: np.ndarray
    ) -> float:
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
        segs = c.wnb_s[c.wnb_start[i] : c.wnb_start[i + 1]]
        if len(segs):
            m.place_walls(sim.time, sim.listing.seg_world)
        for sg in segs.tolist():
            mw = int(m.wall_mat[m.seg_wall[sg]])
            for q in range(len(radius)):
                ok, qx, qy = contact_point(
                    float(pos[q, 0]), float(pos[q, 1]), sim.listing.seg_world, sg, m.seg_next
                )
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
        """Grow the growing daughters one increment (``growth.grow``)."""
        grow(self, sim)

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
        return {
            "ore_p50_m": self.psd["p50"][-1],
            "ore_p80_m": self.psd["p80"][-1],
            "fines_mass_kg": self.psd["fines"][-1],
            "breakage_events": self.psd["events"][-1],
        }

    def from_rows(self, rows: np.ndarray, sim: Simulation) -> dict[str, np.ndarray]:
        """The size distribution at the samples' times: it changes at events only, and a
        sample taken in the loop at an event's step comes before the event."""
        from millsim.engine.sampling import ROW_TIME

        k = np.searchsorted(np.asarray(self.psd["time"]), rows[:, ROW_TIME], side="left") - 1
        return {
            "ore_p50_m": np.asarray(self.psd["p50"])[k],
            "ore_p80_m": np.asarray(self.psd["p80"])[k],
            "fines_mass_kg": np.asarray(self.psd["fines"])[k],
            "breakage_events": np.asarray(self.psd["events"])[k],
        }

    def absorbed_J(self, sim: Simulation) -> float:
        """The compression energy [J] the ore has taken up since the start: its share of
        every ended contact (``State.damage``), the broken parents' included."""
        s = sim.state
        now = float(s.damage[np.isin(s.mat, self.mats)].sum())
        return now + self.absorbed_broken_J - self.absorbed_start_J

    def bond_work_index(self, sim: Simulation) -> float:
        """Wi [kWh/t] of the breakable materials (their mass-weighted mean where several
        give one; NaN if none does)."""
        wi = [
            (self.feed_kg[k], self.spec(sim, k).bond_work_index)
            for k in self.mats
            if self.spec(sim, k).bond_work_index is not None
        ]
        if not wi or sum(w for w, _ in wi) <= 0.0:
            return math.nan
        return sum(w * v for w, v in wi) / sum(w for w, _ in wi)

    def write_results(self, f: h5py.File, sim: Simulation) -> None:
        """results.h5's ``/breakage``: the events (EVENT_FIELDS), their daughters' ids
        (``daughter_start`` into ``daughter_ids`` and ``daughter_mass_kg``) and the fines
        per material [kg]."""
        b = f.create_group("breakage")
        ev = self.events
        ints = ("parent_id", "parent_material", "daughters", "fines")
        for key, vals in ev.items():
            b[key] = np.asarray(vals, np.int64 if key in ints else np.float64)
        b["daughter_start"] = np.concatenate([[0], np.cumsum(ev["daughters"])]).astype(np.int64)
        b["daughter_ids"] = np.asarray(self.daughter_ids, np.int64)
        b["daughter_mass_kg"] = np.asarray(self.daughter_masses, np.float64)
        b["fines_kg_per_material"] = self.fines_kg
        for key, vals in self.stresses.items():  # (empty unless record_stresses)
            b["stress_" + key] = np.asarray(vals, np.int64 if key == "particle_id" else float)

    def summary(self, sim: Simulation, status: str = "ok") -> dict:
        """The ore's books: events, sizes, masses and energies per tonne of feed
        (docs/mill.md)."""
        d, w = self.ore_sizes(sim)
        feed = float(self.feed_kg[self.mats].sum())
        fines = float(self.fines_kg[self.mats].sum())
        work = float(sum(sim.books.acc[R_WALL + 2 * k] for k in range(len(sim.model.wall_w))))
        tonnes = feed / 1e3
        per_t = work / 3.6e6 / tonnes if feed > 0 else math.nan  # (0 where no wall works)
        absorbed = self.absorbed_J(sim) / 3.6e6 / tonnes if feed > 0 else math.nan
        p80 = self.passing(sim, 0.8)
        wi = self.bond_work_index(sim)
        bond = (
            bond_energy(wi, self.feed_p80, p80)
            if math.isfinite(wi) and p80 > 0 and self.feed_p80 > 0
            else math.nan
        )
        reasons = {
            "p50_m": "no particles of a breakable material in the scene",
            "p80_m": "no particles of a breakable material in the scene",
            "f80_m": "no particles of a breakable material at the start",
            "specific_energy_kWh_per_t": "no particles of a breakable material at the start",
            "ore_absorbed_kWh_per_t": "no particles of a breakable material at the start",
            "breakage_energy_fraction": "the walls did no work",
            "energy_per_fines_kWh_per_t": "no fines made yet",
            "bond_work_index_kWh_per_t": "no bond_work_index given",
            "bond_energy_kWh_per_t": "no bond_work_index given"
            if not math.isfinite(wi)
            else "no P80 or F80",
        }
        return {
            "breakage_events": len(self.events["time"]),
            "ore_mass_kg": float(w.sum()),
            "fines_mass_kg": fines,
            "ore_feed_mass_kg": feed,
            "f80_m": self.feed_p80,
            "p50_m": self.passing(sim, 0.5),
            "p80_m": p80,
            "specific_energy_kWh_per_t": per_t,
            "ore_absorbed_kWh_per_t": absorbed,
            "breakage_energy_fraction": absorbed / per_t if per_t > 0 else math.nan,
            "energy_per_fines_kWh_per_t": work / 3.6e6 / (fines / 1e3) if fines > 0 else math.nan,
            "bond_work_index_kWh_per_t": wi,
            "bond_energy_kWh_per_t": bond,
            "breakage_growth_energy_J": self.growth_energy_J,
            "breakage_removed_energy_J": self.removed_energy_J,
            "wall_work_J": work,
            UNDEFINED: reasons,
        }
