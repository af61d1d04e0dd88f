"""Mill measurements: shell torque and power, charge shape, flight, regime, energy balance.

Conventions (docs/mill.md): the mill turns counter-clockwise; angles are in degrees
counter-clockwise from the horizontal through the axis on the side where the shell
rises (+x), so the bottom is -90° and the top +90°.

* **Torque** T [N m] is the moment the drive applies to the shell: minus the moment
  of the particles' forces and rolling moments on it, integrated over every step.
  **Power** P = T Ω [W] is the work the shell does on the charge per second, also
  integrated over every step; ``power_W_per_m`` = P / slice length.
* **Shoulder and toe**: particles are binned by angle (2° bins) in the band between
  the shell and 2 mean diameters inside the lifter tops (or the shell without
  lifters); the occupancy (area of discs / area of the bin) is averaged over the
  window.  The bins at or above half the largest occupancy that join the bottom
  bin (or, if the bottom is not dense, the densest bin of the lower half) form the
  charge's contact arc on the shell; its end on the rising side is the shoulder
  (in (-90°, 90°]), its other end the toe (in [90°, 270°)), each where the
  occupancy crosses the half, interpolated between bin centres (``charge_edges``).
* **Standard errors** (``<name>_stderr``, docs/mill.md): of the series behind each
  average (each sample span's torque, power and collision rates, each sample's M g x̄
  and flight, each of OCC_BLOCKS blocks' shoulder and toe) by ``stats.time_average``.
* **In flight**: a particle farther than half the mean radius from every other
  particle and from the shell at the sample (a rattler inside the bed, briefly out
  of contact, is not in flight).
* **Regime** (documented rule): *centrifuging* when the occupancy of the top 20° of
  the band reaches ``CENTRIFUGE_OCCUPANCY`` (0.8) of that of the bottom 20° (the
  charge lines the whole shell); else *cataracting* when more than
  ``CATARACT_FLIGHT`` (5 %) of the particles are in flight on average; else
  *cascading*.  Lab mill (D = 0.5 m, 8 lifters, J = 0.3): top/bottom occupancy 0.0,
  0.24, 0.60, 0.72, 0.82, 0.98 and flight 2 %, 11 %, 7 %, 5 %, 8 %, 5 % at 0.3, 0.75,
  0.9, 1.0, 1.2, 1.5 of critical.
* **Energy balance**: shell work = Δ(kinetic + potential + elastic) + dissipated in
  the normal dashpots, the tangential forces and the rolling moments, since t = 0;
  ``energy_balance_error`` = (work - Δenergy - dissipated) / work.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from millsim.contact.forces import (
    R_DAMP_N,
    R_ROLL,
    R_TANG,
    R_WALL,
)
from millsim.engine.observers import energies, first_row
from millsim.engine.records import MillSample
from millsim.engine.sampling import (
    ROW_ACC,
    ROW_EEL,
    ROW_EKIN,
    ROW_EPOT,
    ROW_FLIGHT,
    ROW_HITS_PP,
    ROW_HITS_PW,
    ROW_LZ,
    ROW_MASS,
    ROW_MX,
    ROW_MY,
    ROW_TIME,
)
from millsim.io.jsonfile import UNDEFINED
from millsim.scenario.mill import PACKING_2D
from millsim.stats import FEW_INDEPENDENT, time_average

if TYPE_CHECKING:
    from millsim.engine.simulation import Simulation
    from millsim.mill.settling import MillRun

BIN_DEG = 2.0
OCC_BLOCKS = 64  # blocks of the averaging window with an occupancy of their own
CATARACT_FLIGHT = 0.05
CENTRIFUGE_OCCUPANCY = 0.8


def format_angle(v: float | None) -> str:
    """An angle [deg] for people: "54°", or "–" when undefined (NaN or None)."""
    return "–" if v is None or not math.isfinite(v) else f"{v:.0f}°"


def format_value(v: float | None, spec: str, scale: float = 1.0) -> str:
    """A summary value for people: ``format(scale * v, spec)``, or "–" when undefined."""
    return "–" if v is None or not math.isfinite(v) else format(scale * v, spec)


def charge_edges(occ: np.ndarray) -> tuple[float, float, float]:
    """(shoulder, toe [deg], top/bottom occupancy ratio) of an occupancy by angle
    (BIN_DEG bins from 0°): the bins at or above half the largest that join the bottom
    (or, if the bottom is not dense, the densest bin of the lower half) are the
    charge's arc; each end is where the occupancy crosses that half, interpolated
    linearly between the centres of the last bin in and the first out (not quantised to
    the bins).  NaN ends when the charge covers every angle."""
    nb = len(occ)
    bottom = int(270 / BIN_DEG)
    top = int(90 / BIN_DEG)
    span = int(10 / BIN_DEG)
    idx = np.arange(-span, span + 1)
    ratio = float(occ[(top + idx) % nb].mean() / max(occ[(bottom + idx) % nb].mean(), 1e-12))
    half = 0.5 * occ.max()
    dense = occ >= half
    if dense.all():
        return math.nan, math.nan, ratio
    seed = bottom
    if not dense[bottom]:  # a charge carried off the bottom: start from its densest bin
        lower = np.arange(int(180 / BIN_DEG), nb)
        seed = int(lower[np.argmax(occ[lower])])

    def crossing(k: int, step: int) -> float:
        """The angle [deg] between the centres of bin k (in) and k + step (out)."""
        a, b = occ[k % nb], occ[(k + step) % nb]
        frac = (a - half) / (a - b) if a > b else 0.5
        return ((k + 0.5 + step * frac) * BIN_DEG) % 360.0

    k = seed
    while dense[(k + 1) % nb]:
        k += 1
    shoulder = crossing(k, 1)
    shoulder = shoulder - 360.0 if shoulder > 270.0 else shoulder
    k = seed
    while dense[(k - 1) % nb]:
        k -= 1
    toe = crossing(k, -1)
    return shoulder, toe, ratio


class MillObserver:
    """Samples the mill measurements; ``summary()`` averages them over the window."""

    def __init__(self, sim: Simulation, mill: MillRun):
        self.wall = len(sim.model.wall_w) - 1  # the shell is the last wall
        self.center = np.asarray(sim.scenario.mill.center, float)
        self.omega = mill.omega
        self.critical_omega = mill.critical_omega
        self.length = mill.length  # of the slice [m]
        self.charge_path = mill.charge.path  # (the settled charge's cache file)
        spec = sim.scenario.mill
        rev = 2 * math.pi / mill.omega if mill.omega > 0 else math.inf
        dur = sim.scenario.simulation.duration
        if spec.average_after == "auto":
            self.t_avg = min(spec.ramp_time + rev, 0.5 * dur) + sim.time
        else:
            self.t_avg = float(spec.average_after) + sim.time
        d_mean = 2 * float(np.mean(sim.state.radius)) if sim.n_particles else 0.0
        self.r_band = max(mill.geometry.inner_radius - 2 * d_mean, 0.0)
        self.r_shell = mill.geometry.radius
        # in flight: farther than half the mean radius from every particle and segment
        self.gap = 0.5 * float(np.mean(sim.state.radius)) if sim.n_particles else 0.0
        self.nbins = int(round(360 / BIN_DEG))
        t_end = sim.time + dur
        self.block_dt = (t_end - self.t_avg) / OCC_BLOCKS if t_end > self.t_avg else 0.0
        self.occ = np.zeros((OCC_BLOCKS, self.nbins))  # (one row per block of the window)
        self.n_occ = 0
        self.prev_t: float | None = None
        self.prev_acc: np.ndarray | None = None
        self.acc0: np.ndarray | None = None
        self.t0 = math.nan
        self.energy0: float | None = None
        self.removed_start: float | None = None  # (these two set by the first sample)
        self.acc_start: np.ndarray | None = None
        self.window: dict[str, list[float]] = {
            "flight": [],
            "mgx": [],
            "com_r": [],
            "torque": [],
            "power": [],
            "hits_pp": [],
            "hits_pw": [],
        }
        self.prev_hits: np.ndarray | None = None  # collisions at the sample before
        self.hits0: np.ndarray | None = None  # and at the window's start
        rel0 = sim.state.x - self.center
        m0 = float(sim.state.mass.sum())
        self.com_r0 = float(np.hypot(*(sim.state.mass @ rel0))) / m0 if m0 else 0.0
        self.l0 = self.l1 = 0.0
        self.last: dict[str, float] = {}

    def row_params(self) -> tuple:
        """The ``mill`` tuple of ``sampling.sample_row``: flight with a gap of half the
        mean radius, occupancy of the shell band from the averaging window on."""
        return MillSample(
            True,
            float(self.center[0]),
            float(self.center[1]),
            float(self.gap),
            float(self.t_avg),
            float(self.r_band),
            float(self.r_shell),
            float(BIN_DEG),
            self.occ,
            float(self.block_dt),
        )

    def sample(self, sim: Simulation) -> dict[str, float]:
        return first_row(self.from_rows(sim.sample_row()[None, :], sim))

    def from_rows(self, rows: np.ndarray, sim: Simulation) -> dict[str, np.ndarray]:
        """The values of the samples ``rows`` in order (their occupancy was added into
        ``occ`` by ``sample_row``); torque and power over the span since the sample
        before, the first sample's from the wall moment of its evaluation."""
        na = len(sim.books.acc)
        t = rows[:, ROW_TIME]
        acc = rows[:, ROW_ACC : ROW_ACC + na]
        iw, it = R_WALL + 2 * self.wall, R_WALL + 2 * self.wall + 1
        if self.prev_t is None:
            self.energy0 = float(rows[0, ROW_EKIN] + rows[0, ROW_EPOT] + rows[0, ROW_EEL])
            self.removed_start = sim.removed_energy
            self.acc_start = acc[0].copy()
        # (a first sample has no span: its own time before it, as a repeated one)
        prev_t = np.concatenate([[t[0] if self.prev_t is None else self.prev_t], t[:-1]])
        prev_acc = np.vstack(
            [acc[:1] if self.prev_acc is None else self.prev_acc[None, :], acc[:-1]]
        )
        span = t - prev_t
        now = span <= 0
        moment = -rows[:, ROW_ACC + na + self.wall]
        with np.errstate(divide="ignore", invalid="ignore"):
            torque = np.where(now, moment, -(acc[:, it] - prev_acc[:, it]) / span)
            power = np.where(
                now, moment * sim.model.wall_w[self.wall], (acc[:, iw] - prev_acc[:, iw]) / span
            )
        self.prev_t, self.prev_acc = float(t[-1]), acc[-1].copy()
        hits = rows[:, [ROW_HITS_PP, ROW_HITS_PW]]
        prev_hits = np.vstack(
            [hits[:1] if self.prev_hits is None else self.prev_hits[None, :], hits[:-1]]
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            rates = (hits - prev_hits) / span[:, None]  # collisions per second of each span
        self.prev_hits = hits[-1].copy()
        mass, mx, my, lz = (rows[:, k] for k in (ROW_MASS, ROW_MX, ROW_MY, ROW_LZ))
        g = float(np.linalg.norm(sim.model.gravity))
        with np.errstate(divide="ignore", invalid="ignore"):
            xbar = np.where(mass != 0, mx / mass, 0.0)
            com_r = np.where(mass != 0, np.hypot(mx, my) / mass, 0.0)
        flight = rows[:, ROW_FLIGHT]
        mgx = mass * g * xbar
        inside = np.flatnonzero(t >= self.t_avg)  # (sample_row binned these)
        if len(inside):
            spans = inside[~now[inside]]
            if self.acc0 is None:
                k = inside[0]
                self.acc0, self.t0, self.l0 = acc[k].copy(), float(t[k]), float(lz[k])
                self.hits0 = hits[k].copy()
                spans = spans[spans != k]  # (its span lies before the window)
            # the torque and power of each span inside the window: the series behind the
            # window's averages (``torque_Nm`` is their time-weighted mean)
            self.window["torque"].extend(torque[spans].tolist())
            self.window["power"].extend(power[spans].tolist())
            self.window["hits_pp"].extend(rates[spans, 0].tolist())
            self.window["hits_pw"].extend(rates[spans, 1].tolist())
            self.l1 = float(lz[inside[-1]])
            self.window["flight"].extend(flight[inside].tolist())
            self.window["com_r"].extend(com_r[inside].tolist())
            self.window["mgx"].extend(mgx[inside].tolist())
            self.n_occ += len(inside)
        out = {
            "torque_Nm": torque,
            "power_W": power,
            "fraction_in_flight": flight,
            "charge_com_x_m": xbar,
            "mgx_Nm": mgx,
        }
        self.last = {k: float(v[-1]) for k, v in out.items()}
        return out

    def shape(self) -> tuple[float, float, float]:
        """(shoulder, toe, top/bottom occupancy ratio) from the occupancy averaged over
        the window."""
        if self.n_occ == 0 or not self.occ.any():  # (no sample, or an empty mill)
            return math.nan, math.nan, math.nan
        return charge_edges(self.occ.sum(axis=0) / self.n_occ)

    def block_shapes(self) -> np.ndarray:
        """(B, 3): ``charge_edges`` of each block of the window that has samples: the
        series behind the shape's standard errors."""
        rows = [charge_edges(row) for row in self.occ if row.any()]
        return np.array(rows, float).reshape(-1, 3)

    def _stderrs(self, length: float) -> dict[str, float]:
        """``<name>_stderr`` of every time average of the window (``stats.time_average``:
        the integrated autocorrelation time of its series), and the independent samples
        of the power's series (``power_W_independent``)."""
        w = self.window
        shapes = self.block_shapes()
        est = {
            "torque_Nm": time_average(w["torque"]),
            "power_W": time_average(w["power"]),
            "mgx_Nm": time_average(w["mgx"]),
            "shoulder_angle_deg": time_average(shapes[:, 0]),
            "toe_angle_deg": time_average(shapes[:, 1]),
            "fraction_in_flight": time_average(w["flight"]),
            "collision_rate_particle_particle_per_s": time_average(w["hits_pp"]),
            "collision_rate_particle_wall_per_s": time_average(w["hits_pw"]),
        }
        out = {f"{k}_stderr": e.stderr for k, e in est.items()}
        out["power_W_per_m_stderr"] = est["power_W"].stderr / length
        out["power_W_independent"] = est["power_W"].independent
        return out

    def _collision_rates(self, sim: Simulation) -> dict[str, float]:
        """Contacts begun per second over the window, particle–particle and –wall."""
        names = ("collision_rate_particle_particle_per_s", "collision_rate_particle_wall_per_s")
        if self.hits0 is None or not sim.time > self.t0:
            return dict.fromkeys(names, math.nan)
        now = sim.books.imp_hist.sum(axis=1)
        return {
            n: float(now[k] - self.hits0[k]) / (sim.time - self.t0) for k, n in enumerate(names)
        }

    def _length_warnings(self, errors: dict[str, float], power: float) -> list[str]:
        """A warning when the averaging window holds fewer than FEW_INDEPENDENT
        independent blocks of the power's series, or fewer revolutions: the charge's
        slow changes (its load on the lifters, its shoulder) are then seen a few times
        only and the standard errors are rough (docs/mill.md)."""
        if self.acc0 is None:
            return []
        n, se = errors["power_W_independent"], errors["power_W_stderr"]
        window = (self.prev_t or self.t0) - self.t0
        revs = window * self.omega / (2 * math.pi)
        if n >= FEW_INDEPENDENT and revs >= FEW_INDEPENDENT:
            return []
        what = (
            f"{n:.1f} independent blocks of the power"
            if n < FEW_INDEPENDENT
            else f"{revs:.2g} revolutions"
        )
        text = (
            f"the averaging window ({window:.3g} s) holds only {what}: the standard "
            f"errors are rough"
        )
        need = window * FEW_INDEPENDENT / max(min(n, revs), 1e-9)
        if math.isfinite(se) and power and math.isfinite(power):
            need = max(need, window * (se / abs(power) / 0.01) ** 2)
        return [text + f"; average over about {need:.2g} s for a 1 % power"]

    def summary(self, sim: Simulation, status: str = "ok") -> dict:
        """The mill's figures averaged over the window (none for an interrupted run:
        its window is cut short)."""
        if status == "interrupted":
            return {}
        acc = sim.books.acc
        iw, it = R_WALL + 2 * self.wall, R_WALL + 2 * self.wall + 1
        if self.acc0 is not None and sim.time > self.t0:
            span = sim.time - self.t0
            torque = -(acc[it] - self.acc0[it]) / span
            power = (acc[iw] - self.acc0[iw]) / span
        else:
            torque = power = math.nan
        flight = float(np.mean(self.window["flight"])) if self.window["flight"] else math.nan
        mgx = float(np.mean(self.window["mgx"])) if self.window["mgx"] else math.nan
        com = float(np.mean(self.window["com_r"])) if self.window["com_r"] else math.nan
        dl = (self.l1 - self.l0) / (sim.time - self.t0) if self.acc0 is not None else math.nan
        shoulder, toe, ratio = self.shape()
        errors = self._stderrs(self.length)
        empty = self.n_occ > 0 and not self.occ.any()  # (no particle near the shell at all)
        if self.n_occ == 0 or empty:
            regime = None  # no sample in the averaging window, or nothing in the mill
        elif ratio >= CENTRIFUGE_OCCUPANCY:
            regime = "centrifuging"
        elif flight > CATARACT_FLIGHT:
            regime = "cataracting"
        else:
            regime = "cascading"
        work = float(acc[iw] - self.acc_start[iw])
        diss = float(sum(acc[k] - self.acc_start[k] for k in (R_DAMP_N, R_TANG, R_ROLL)))
        diss += sim.removed_energy - self.removed_start  # (taken out by breakage events)
        de = sum(energies(sim)) - self.energy0
        err = (work - de - diss) / work if work != 0 else math.nan
        wc = self.critical_omega
        window = (
            f"no samples after average_from_s (the run ended at t = {sim.time:.4g} s, "
            "before the averaging window or at its start)"
        )
        reasons = {
            k: window
            for k in (
                "average_from_s",
                "torque_Nm",
                "power_W",
                "power_W_per_m",
                "mgx_Nm",
                "angular_momentum_rate_Nm",
                "com_offset_ratio",
                "shoulder_angle_deg",
                "toe_angle_deg",
                "top_to_bottom_occupancy",
                "fraction_in_flight",
                "collision_rate_particle_particle_per_s",
                "collision_rate_particle_wall_per_s",
            )
        }
        if self.n_occ:
            edge = "the charge covers every angle of the shell band (centrifuging): no edge"
            reasons.update(shoulder_angle_deg=edge, toe_angle_deg=edge)
        if empty:
            gone = "the mill is empty: no particle in the shell band during the averaging " + (
                "window (every particle was ground to fines)" if sim.n_particles == 0 else "window"
            )
            reasons.update(
                shoulder_angle_deg=gone,
                toe_angle_deg=gone,
                regime=gone,
                top_to_bottom_occupancy=gone,
            )
            if not self.com_r0:
                reasons["com_offset_ratio"] = "the charge's centre of mass started on the axis"
        reasons["energy_balance_error"] = "the shell did no work (a mill at rest)"
        spec = sim.scenario
        if spec.charge and all(c.fill_fraction is not None for c in spec.charge):
            fill = float(sum(c.fill_fraction for c in spec.charge))
        else:  # the bed area at rest the particles would cover (as charge counts assume)
            fill = float(np.sum(np.pi * sim.state.radius**2)) / (
                PACKING_2D * math.pi * self.r_shell**2
            )
        mass = float(sim.state.mass.sum())
        return {
            "diameter_m": spec.mill.diameter,
            "fill_fraction": fill,
            "bulk_density_kg_m3": mass / (self.length * fill * math.pi * self.r_shell**2)
            if fill > 0
            else math.nan,
            "speed_fraction": self.omega / wc if math.isfinite(wc) else math.nan,
            "omega_rad_s": self.omega,
            "rpm": self.omega * 60 / (2 * math.pi),
            "critical_rpm": wc * 60 / (2 * math.pi),
            "charge_mass_kg": mass,
            "slice_length_m": self.length,
            "average_from_s": self.t0,
            "torque_Nm": torque,
            "power_W": power,
            "power_W_per_m": power / self.length,
            "mgx_Nm": mgx,
            "angular_momentum_rate_Nm": dl,
            "com_offset_ratio": com / self.com_r0 if self.com_r0 else math.nan,
            "shoulder_angle_deg": shoulder,
            "toe_angle_deg": toe,
            **errors,
            "top_to_bottom_occupancy": ratio,
            "fraction_in_flight": flight,
            "regime": regime,
            "collisions_particle_particle": int(sim.books.imp_hist[0].sum()),
            "collisions_particle_wall": int(sim.books.imp_hist[1].sum()),
            **self._collision_rates(sim),
            "shell_work_J": work,
            "energy_change_J": de,
            "dissipated_J": diss,
            "energy_balance_error": err,
            # (the cache's name for it, not the machine's path: a summary is sent on)
            "settled_charge": Path(self.charge_path).stem if self.charge_path else "",
            "warnings": self._length_warnings(errors, power),
            UNDEFINED: {
                "regime": window,
                **reasons,  # (for the values that are NaN/None)
                **{
                    k: "fewer than two samples in the averaging window (or none "
                    "defined): no standard error"
                    for k in errors
                },
            },
        }
