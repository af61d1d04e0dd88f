"""Matplotlib figures: frames of the charge, the regimes panel, speed scans."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

from millsim.io.results import Frame, Results, load  # noqa: E402
from millsim.mill.observers import format_angle, format_value  # noqa: E402


def draw_frame(ax, res: Results, frame: Frame, color_by: str = "speed", vmax: float | None = None):
    """Particles as circles to scale, coloured by speed [m/s] (or material, or size);
    every wall drawn as its polygon, the mill axis marked.  Returns the collection."""
    if color_by == "speed":
        values = np.hypot(frame.velocities[:, 0], frame.velocities[:, 1])
        cmap = "viridis"
    elif color_by == "damage":  # accumulated compression energy per unit mass [J/kg]
        rho = {m["name"]: m["density"] for m in res.scenario["materials"]}
        mass = np.array([rho[m] for m in frame.materials]) * 4.0 / 3.0 * np.pi * frame.radii**3
        values = (frame.damage if frame.damage is not None else np.zeros(len(mass))) / mass
        cmap = "inferno"
    elif color_by == "material":  # by name, the same colour in every frame (no colour bar)
        colors = material_colors(res)
        values, cmap = None, None
    else:
        values = 2 * frame.radii
        cmap = "plasma"
    d = 2 * frame.radii
    coll = EllipseCollection(
        d,
        d,
        np.zeros_like(d),
        units="xy",
        offsets=frame.positions,
        offset_transform=ax.transData,
        cmap=cmap,
        edgecolors="k",
        linewidths=0.2,
    )
    if values is None:
        coll.set_facecolors([colors[m] for m in frame.materials])
    else:
        coll.set_array(values)
        if vmax is not None:
            coll.set_clim(0.0, vmax)
    ax.add_collection(coll)
    polygons = [res.wall_vertices(frame, w) for w in range(len(res.walls["center"]))]
    for w, v in enumerate(polygons):
        v = np.vstack([v, v[:1]])
        ax.fill(v[:, 0], v[:, 1], facecolor="none", edgecolor="0.2", linewidth=1.0)
        c = res.walls["center"][w]
        ax.plot(c[0], c[1], "+", color="0.3", markersize=6)
    allv = np.vstack([*polygons, frame.positions])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    pad = 0.03 * float((hi - lo).max())
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return coll


def material_colors(res: Results) -> dict[str, tuple]:
    """One colour per material of the scenario, by its place in ``[[materials]]``: the
    same in every frame and every figure of a run, whatever is left of each."""
    names = [m["name"] for m in res.scenario["materials"]]
    cmap = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    return {name: cmap(k % cmap.N) for k, name in enumerate(names)}


def material_legend(ax, res: Results, present) -> None:
    """A legend of the materials' names (those in ``present``), in their colours."""
    from matplotlib.patches import Patch

    colors = material_colors(res)
    handles = [
        Patch(facecolor=colors[n], edgecolor="k", linewidth=0.3, label=n)
        for n in colors
        if n in set(present)
    ]
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)


def snapshot(
    directory: str | Path, out: str | Path, frame: int = -1, color_by: str = "speed"
) -> Path:
    """One frame of a run as a PNG, with time, speed and power in the title."""
    res = load(directory)
    fr = res.frames[frame]
    fig, ax = plt.subplots(figsize=(5, 5))
    coll = draw_frame(ax, res, fr, color_by)
    title = f"t = {fr.time:.3f} s"
    if res.summary.get("speed_fraction") is not None:
        title += (
            f", {format_value(res.summary['speed_fraction'], '.0f', 100)} % critical, "
            f"P = {format_value(res.summary.get('power_W'), '.1f')} W"
        )
    ax.set_title(title, fontsize=9)
    if color_by == "material":
        material_legend(ax, res, fr.materials)
    else:
        label = {"speed": "speed [m/s]", "damage": "damage [J/kg]", "size": "diameter [m]"}
        fig.colorbar(coll, ax=ax, shrink=0.7, label=label.get(color_by, color_by))
    out = Path(out)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out


def regimes_figure(directories: list[str | Path], out: str | Path) -> Path:
    """The same mill at several speeds side by side, last frame of each, with the measured
    power, shoulder, toe and regime under each panel."""
    runs = [load(d) for d in directories]
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 4.9))
    axes = np.atleast_1d(axes)
    vmax = max(float(np.hypot(*r.frames[-1].velocities.T).max()) for r in runs)
    coll = None
    for ax, r in zip(axes, runs, strict=True):
        s = r.summary
        coll = draw_frame(ax, r, r.frames[-1], "speed", vmax)
        f = format_value
        ax.set_title(
            f"{f(s.get('speed_fraction'), '.0f', 100)} % of critical — {s.get('regime') or '–'}",
            fontsize=10,
        )
        ax.set_xlabel(
            f"P = {f(s.get('power_W'), '.1f')} W ({f(s.get('power_W_per_m'), '.0f')}"
            f" W/m), shoulder {format_angle(s.get('shoulder_angle_deg'))}, "
            f"toe {format_angle(s.get('toe_angle_deg'))}\n"
            f"in flight {f(s.get('fraction_in_flight'), '.0f', 100)} %",
            fontsize=8,
        )
    fig.colorbar(coll, ax=list(axes), shrink=0.6, label="speed [m/s]")
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def scan_plot(rows: list[dict], out: str | Path) -> Path:
    """Power and charge angles against speed fraction."""

    def col(key: str) -> np.ndarray:  # (undefined values, None in the summary: gaps)
        return np.array([np.nan if r[key] is None else r[key] for r in rows], float)

    phi = col("speed_fraction")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    a1.plot(100 * phi, col("power_W_per_m"), "o-")
    a1.set_ylabel("power [W per m of mill]")
    a1.grid(alpha=0.3)
    a2.plot(100 * phi, col("shoulder_angle_deg"), "o-", label="shoulder")
    a2.plot(100 * phi, col("toe_angle_deg"), "s-", label="toe")
    a2.set_ylabel("angle [deg, ccw from +x]")
    a2.set_xlabel("speed [% of critical]")
    a2.legend()
    a2.grid(alpha=0.3)
    for r, p in zip(rows, phi, strict=True):
        if r["regime"] is None or r["power_W_per_m"] is None:
            continue
        a1.annotate(
            r["regime"][:4],
            (100 * p, r["power_W_per_m"]),
            fontsize=7,
            textcoords="offset points",
            xytext=(0, 5),
        )
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def _save(fig, out: str | Path) -> Path:
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def time_series(res: Results, out: str | Path) -> Path:
    """Power and torque (mill), kinetic energy, fraction in flight against time."""
    s = res.series
    t = s["time"]
    panels = [
        k for k in ("power_W", "torque_Nm", "kinetic_energy_J", "fraction_in_flight") if k in s
    ]
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.0 * len(panels)), sharex=True)
    axes = np.atleast_1d(axes)
    labels = {
        "power_W": "power [W]",
        "torque_Nm": "torque [N m]",
        "kinetic_energy_J": "kinetic energy [J]",
        "fraction_in_flight": "in flight [-]",
    }
    for ax, k in zip(axes, panels, strict=True):
        ax.plot(t, s[k], lw=0.8)
        if k == "torque_Nm" and "mgx_Nm" in s:
            ax.plot(t, s["mgx_Nm"], lw=0.8, label="M g x̄")
            ax.legend(fontsize=7)
        ax.set_ylabel(labels[k], fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return _save(fig, out)


def energy_balance(res: Results, out: str | Path) -> Path:
    """Work done by the walls against the change of energy plus the dissipated parts."""
    s = res.series
    t = s["time"]
    de = s["total_energy_J"] - s["total_energy_J"][0]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, s["wall_work_J"], "k", lw=1.5, label="work of the walls")
    parts = [de, s["dissipated_normal_J"], s["dissipated_tangential_J"], s["dissipated_rolling_J"]]
    ax.stackplot(
        t,
        *parts,
        alpha=0.6,
        labels=["Δ(kinetic+potential+elastic)", "normal damping", "tangential", "rolling"],
    )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("energy [J]")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    return _save(fig, out)


def collision_spectrum(res: Results, out: str | Path) -> Path:
    """Number of collisions per impact-energy decade, log–log, per contact type."""
    c = res.collisions
    edges = c["bin_edges_J"]
    mid = np.sqrt(edges[1:] * edges[:-1])
    fig, ax = plt.subplots(figsize=(6, 3.5))
    xs, ys = [], []
    for key, label in (
        ("particle_particle", "particle–particle"),
        ("particle_wall", "particle–wall"),
    ):
        dens = c[key] / np.log10(edges[1:] / edges[:-1])
        ok = dens > 0
        ax.loglog(mid[ok], dens[ok], "o-", ms=3, label=label)
        xs += mid[ok].tolist()
        ys += dens[ok].tolist()
    for values, limits in ((xs, ax.set_xlim), (ys, ax.set_ylim)):  # (one point: no range)
        if values and max(values) <= min(values) * (1 + 1e-9):
            limits(min(values) / 3, max(values) * 3)
        elif not values:
            limits(1e-6, 1.0)
    ax.set_xlabel("impact energy ½ m* v_n² [J]")
    ax.set_ylabel("collisions per decade")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return _save(fig, out)


def wear_profile(res: Results, out: str | Path) -> Path:
    """Abrasive work and impact energy per shell segment against its angle on the liner."""
    w = res.wear
    local = res.walls["seg_local"]
    mid = 0.5 * (local[:, :2] + local[:, 2:])
    ang = np.degrees(np.arctan2(mid[:, 1], mid[:, 0])) % 360
    sel = np.arange(len(ang))
    if res.mill:
        first = int(res.mill["first_segment"])
        sel = sel[first:]
    order = sel[np.argsort(ang[sel])]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    a1.plot(ang[order], w["abrasive_J"][order], lw=0.8)
    a1.set_ylabel("abrasive Σ μ F_n |v_t| dt [J]", fontsize=8)
    a2.plot(ang[order], w["impact_J"][order], lw=0.8, color="C3")
    a2.set_ylabel("impact energy [J]", fontsize=8)
    a2.set_xlabel("position on the liner [deg, body frame]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    return _save(fig, out)


def average_field(
    res: Results, out: str | Path, start: float | None = None, cells: int = 20
) -> Path:
    """Time-averaged occupancy (area fraction) and mean velocity of the charge on a grid
    fixed in the mill's (lab) frame, over the frames from ``start`` [s]."""
    start = (res.summary.get("average_from_s") or 0.0) if start is None else start
    if start is None or start != start:
        start = 0.0
    frames = [f for f in res.frames if f.time >= start] or [res.frames[-1]]
    f0 = frames[0]
    allv = np.vstack([res.wall_vertices(f0, w) for w in range(len(res.walls["center"]))])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    h = float((hi - lo).max()) / cells
    nx, ny = int((hi[0] - lo[0]) / h) + 1, int((hi[1] - lo[1]) / h) + 1
    occ = np.zeros((ny, nx))
    vx = np.zeros((ny, nx))
    vy = np.zeros((ny, nx))
    cnt = np.zeros((ny, nx))
    for f in frames:
        ix = np.clip(((f.positions[:, 0] - lo[0]) / h).astype(int), 0, nx - 1)
        iy = np.clip(((f.positions[:, 1] - lo[1]) / h).astype(int), 0, ny - 1)
        np.add.at(occ, (iy, ix), np.pi * f.radii**2 / (h * h))
        np.add.at(vx, (iy, ix), f.velocities[:, 0])
        np.add.at(vy, (iy, ix), f.velocities[:, 1])
        np.add.at(cnt, (iy, ix), 1)
    occ /= len(frames)
    with np.errstate(invalid="ignore", divide="ignore"):
        vx, vy = vx / cnt, vy / cnt
    fig, ax = plt.subplots(figsize=(5.5, 5))
    im = ax.imshow(
        occ,
        origin="lower",
        extent=(lo[0], lo[0] + nx * h, lo[1], lo[1] + ny * h),
        cmap="Greys",
        vmin=0,
        vmax=max(float(occ.max()), 1e-9),
    )
    xs = lo[0] + (np.arange(nx) + 0.5) * h
    ys = lo[1] + (np.arange(ny) + 0.5) * h
    xx, yy = np.meshgrid(xs, ys)
    ok = cnt > 0
    ax.quiver(
        xx[ok],
        yy[ok],
        vx[ok],
        vy[ok],
        color="C0",
        scale_units="xy",
        angles="xy",
        scale=max(float(np.hypot(vx[ok], vy[ok]).max(initial=0.0)), 1e-9) / h,
        width=0.003,
    )
    v = np.vstack([allv, allv[:1]])
    ax.plot(v[:, 0], v[:, 1], color="0.3", lw=0.8)
    for key, col in (("shoulder_angle_deg", "C3"), ("toe_angle_deg", "C2")):
        a = res.summary.get(key)
        if a is not None and a == a and res.mill:
            r = 0.5 * float(res.mill["diameter"])
            c = res.walls["center"][-1]
            tip = c + r * np.array([np.cos(np.radians(a)), np.sin(np.radians(a))])
            ax.plot([c[0], tip[0]], [c[1], tip[1]], color=col, lw=1.2, label=key.split("_")[0])
    if res.summary.get("shoulder_angle_deg") is not None:
        ax.legend(fontsize=7, loc="upper left")
    ax.set_aspect("equal")
    ax.set_title(
        f"occupancy and mean velocity, {len(frames)} frames from t = {start:.2f} s", fontsize=8
    )
    fig.colorbar(im, ax=ax, shrink=0.7, label="area fraction")
    return _save(fig, out)


def _sizes(res: Results, fr: Frame, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(diameters [m], masses [kg]) of a frame's particles ``sel``: by their masses (a
    growing daughter's radius is smaller), from the radii in a file without masses."""
    rho = {m["name"]: m["density"] for m in res.scenario["materials"]}
    dens = np.array([rho[m] for m in fr.materials[sel]])
    if fr.masses is not None:
        w = fr.masses[sel]
        return np.cbrt(6.0 * w / (np.pi * dens)), w
    d = 2 * fr.radii[sel]
    return d, dens * np.pi / 6 * d**3


def _mm_ticks(ax) -> None:
    """Round sizes [mm] as the ticks of a logarithmic x axis."""
    lo, hi = ax.get_xlim()
    nice = [v * 10.0**e for e in range(-3, 4) for v in (1, 1.5, 2, 3, 4, 5, 6, 8)]
    ax.set_xticks([v for v in nice if lo <= v <= hi])
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())


def _ore_names(res: Results) -> list[str]:
    return [m["name"] for m in res.scenario["materials"] if m.get("breakage")]


def size_distribution(res: Results, out: str | Path, times: int = 4) -> Path:
    """The ore's cumulative mass passing against size at ``times`` frames from the first
    to the last, fines (booked at the events up to each frame) counted as passing
    min_size; sizes from the frames' radii."""
    ore = _ore_names(res)
    dmin = min(m["breakage"]["min_size"] for m in res.scenario["materials"] if m.get("breakage"))
    b = res.breakage
    fig, ax = plt.subplots(figsize=(6, 4))
    picks = np.unique(np.linspace(0, len(res.frames) - 1, times).round().astype(int))
    cmap = plt.get_cmap("viridis")
    for n, k in enumerate(picks):
        fr = res.frames[int(k)]
        sel = np.isin(fr.materials, ore)
        d, w = _sizes(res, fr, sel)
        fines = float(np.sum(b["fines_kg"][b["time"] <= fr.time])) if b else 0.0
        order = np.argsort(d)
        size = np.concatenate([[dmin], d[order]])
        cum = np.concatenate([[fines], fines + np.cumsum(w[order])]) / (w.sum() + fines)
        ax.step(
            size * 1e3,
            100 * cum,
            where="post",
            color=cmap(n / max(len(picks) - 1, 1)),
            label=f"t = {fr.time:.2f} s",
        )
    ax.set_xscale("log")
    _mm_ticks(ax)
    ax.set_xlabel("size [mm]")
    ax.set_ylabel("cumulative mass passing [%]")
    ax.set_title("ore size distribution (fines at min_size)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out)


def top_size_kinetics(res: Results, out: str | Path) -> tuple[Path, float]:
    """The ore's mass left in its top size class (sizes down to the feed's largest /
    √2, a √2 sieve class) as a fraction of the class's mass at the start, against time,
    on a log scale, with the first-order fit m(t)/m(0) = exp(−S t) through the origin
    (least squares on ln m).  Batch grinding of a normal feed is close to first order
    (Austin, Klimpel & Luckie 1984).  Returns (the figure, S [1/s])."""
    ore = _ore_names(res)
    frames = res.frames
    d0, _ = _sizes(res, frames[0], np.isin(frames[0].materials, ore))
    top = float(d0.max()) / math.sqrt(2.0) * (1.0 - 1e-9)
    t, left = [], []
    for fr in frames:
        d, w = _sizes(res, fr, np.isin(fr.materials, ore))
        t.append(fr.time - frames[0].time)
        left.append(float(w[d >= top].sum()))
    t, left = np.asarray(t), np.asarray(left) / max(left[0], 1e-300)
    ok = left > 0
    rate = (
        -float(np.sum(t[ok] * np.log(left[ok])) / np.sum(t[ok] ** 2))
        if np.any(t[ok] > 0)
        else math.nan
    )
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogy(t, left, "o-", ms=3, label="simulated")
    if math.isfinite(rate):
        ax.semilogy(t, np.exp(-rate * t), "--", label=f"exp(−S t), S = {60 * rate:.2g} /min")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mass left in the top size class")
    ax.set_title(f"top size class ≥ {1e3 * top:.3g} mm: first-order kinetics", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out), rate


def breakage_rate(res: Results, out: str | Path, classes: int = 8) -> Path:
    """The measured selection function: breakage events per second per size class of
    the parents, divided by the mean number of ore particles in that class over the
    frames [1/s] (the population-balance S_i of the run)."""
    ore = _ore_names(res)
    b = res.breakage
    sizes = [_sizes(res, fr, np.isin(fr.materials, ore))[0] for fr in res.frames]
    everything = np.concatenate(sizes + [b["parent_diameter_m"]])
    edges = np.geomspace(everything.min() * 0.999, everything.max() * 1.001, classes + 1)
    span = float(res.frames[-1].time - res.frames[0].time) or 1.0
    events = np.histogram(b["parent_diameter_m"], edges)[0]
    present = np.mean([np.histogram(d, edges)[0] for d in sizes], axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(present > 0, events / span / present, np.nan)
    mid = np.sqrt(edges[1:] * edges[:-1])
    fig, ax = plt.subplots(figsize=(6, 4))
    ok = np.isfinite(rate) & (rate > 0)
    ax.plot(mid[ok] * 1e3, rate[ok], "o-")
    ax.set_xscale("log")
    ax.set_yscale("log")
    _mm_ticks(ax)
    ax.set_xlabel("parent size [mm]")
    ax.set_ylabel("breakage rate S_i [1/s]")
    ax.set_title(f"breakage rate by size ({len(b['parent_id'])} events)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    return _save(fig, out)
