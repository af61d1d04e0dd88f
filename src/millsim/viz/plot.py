"""Matplotlib figures: frames of the charge, the regimes panel, speed scans."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

from millsim.results import Frame, Results, load  # noqa: E402


def draw_frame(ax, res: Results, frame: Frame, color_by: str = "speed", vmax: float | None = None):
    """Particles as circles to scale, coloured by speed [m/s] (or material, or size);
    every wall drawn as its polygon, the mill axis marked.  Returns the collection."""
    if color_by == "speed":
        values = np.hypot(frame.velocities[:, 0], frame.velocities[:, 1])
        cmap = "viridis"
    elif color_by == "material":
        names = sorted(set(frame.materials))
        values = np.array([names.index(m) for m in frame.materials], float)
        cmap = "tab10"
    else:
        values = 2 * frame.radii
        cmap = "plasma"
    d = 2 * frame.radii
    coll = EllipseCollection(d, d, np.zeros_like(d), units="xy", offsets=frame.positions,
                             offset_transform=ax.transData, cmap=cmap, edgecolors="k",
                             linewidths=0.2)  # fmt: skip
    coll.set_array(values)
    if vmax is not None:
        coll.set_clim(0.0, vmax)
    ax.add_collection(coll)
    nw = len(res.walls["center"])
    for w in range(nw):
        v = res.wall_vertices(frame, w)
        v = np.vstack([v, v[:1]])
        ax.fill(v[:, 0], v[:, 1], facecolor="none", edgecolor="0.2", linewidth=1.0)
        c = res.walls["center"][w]
        ax.plot(c[0], c[1], "+", color="0.3", markersize=6)
    allv = np.vstack([res.wall_vertices(frame, w) for w in range(nw)] + [frame.positions])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    pad = 0.03 * float((hi - lo).max())
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return coll


def snapshot(directory: str | Path, out: str | Path, frame: int = -1,
             color_by: str = "speed") -> Path:  # fmt: skip
    """One frame of a run as a PNG, with time, speed and power in the title."""
    res = load(directory)
    fr = res.frames[frame]
    fig, ax = plt.subplots(figsize=(5, 5))
    coll = draw_frame(ax, res, fr, color_by)
    title = f"t = {fr.time:.3f} s"
    if res.summary.get("speed_fraction") is not None:
        title += (f", {100 * res.summary['speed_fraction']:.0f} % critical, "
                  f"P = {res.summary['power_W']:.1f} W")  # fmt: skip
    ax.set_title(title, fontsize=9)
    fig.colorbar(coll, ax=ax, shrink=0.7, label="speed [m/s]" if color_by == "speed" else color_by)
    out = Path(out)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out


def _fmt_angle(v) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.0f}°"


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
        ax.set_title(f"{100 * s['speed_fraction']:.0f} % of critical — {s['regime']}",
                     fontsize=10)  # fmt: skip
        ax.set_xlabel(f"P = {s['power_W']:.1f} W ({s['power_W_per_m']:.0f} W/m), "
                      f"shoulder {_fmt_angle(s['shoulder_angle_deg'])}, "
                      f"toe {_fmt_angle(s['toe_angle_deg'])}\n"
                      f"in flight {100 * s['fraction_in_flight']:.0f} %", fontsize=8)  # fmt: skip
    fig.colorbar(coll, ax=list(axes), shrink=0.6, label="speed [m/s]")
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def scan_plot(rows: list[dict], out: str | Path) -> Path:
    """Power and charge angles against speed fraction."""
    phi = np.array([r["speed_fraction"] for r in rows])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    a1.plot(100 * phi, [r["power_W_per_m"] for r in rows], "o-")
    a1.set_ylabel("power [W per m of mill]")
    a1.grid(alpha=0.3)
    a2.plot(100 * phi, [r["shoulder_angle_deg"] for r in rows], "o-", label="shoulder")
    a2.plot(100 * phi, [r["toe_angle_deg"] for r in rows], "s-", label="toe")
    a2.set_ylabel("angle [deg, ccw from +x]")
    a2.set_xlabel("speed [% of critical]")
    a2.legend()
    a2.grid(alpha=0.3)
    for r, p in zip(rows, phi, strict=True):
        a1.annotate(r["regime"][:4], (100 * p, r["power_W_per_m"]), fontsize=7,
                    textcoords="offset points", xytext=(0, 5))  # fmt: skip
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
