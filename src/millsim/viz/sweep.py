"""Figures of a sweep table: power and charge angles against speed with the reference
models beside them, and a regime map over speed × fill."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from millsim import reference  # noqa: E402

REGIME_COLORS = {"cascading": "C0", "cataracting": "C1", "centrifuging": "C3"}


def _mill_rows(table):
    need = ["speed_fraction", "fill_fraction", "power_W_per_m"]
    missing = [k for k in need if k not in table]
    if missing:
        from millsim.errors import ResultsError

        raise ResultsError(
            f"the sweep table has no {', '.join(missing)}: its cases are not mills (or none ran)"
        )
    return table[table["status"] == "ok"].sort_values("speed_fraction")


def _by_fill(rows):
    """(colour, fill, its rows, its rows by speed, speeds [%]) for each fill of the table."""
    for k, fill in enumerate(sorted(set(np.round(rows["fill_fraction"].astype(float), 6)))):
        sel = rows[np.isclose(rows["fill_fraction"].astype(float), fill)]
        grp = sel.groupby("speed_fraction")
        yield f"C{k}", fill, sel, grp, 100 * np.asarray(list(grp.groups))


def _mean_ci(grp, column: str) -> tuple[np.ndarray, np.ndarray]:
    """Per group (speed): the mean of ``column`` and the half-width of its 95 % interval:
    Student t over the group's runs (seeds) when there are several, else 1.96 times the
    one run's own standard error (``<column>_stderr``), else 0."""
    from millsim.stats import over_replicas

    means, halves = [], []
    for _, sel in grp:
        r = over_replicas(sel[column].tolist())
        half = r.ci95
        if r.n == 1 and f"{column}_stderr" in sel:
            half = 1.96 * float(sel[f"{column}_stderr"].iloc[0])
        means.append(r.mean)
        halves.append(half if np.isfinite(half) else 0.0)
    return np.asarray(means), np.asarray(halves)


def power_figure(table, out: str | Path) -> Path:
    """Power against speed, one curve per fill: W of the slice, W per metre and kW per
    tonne of charge, the mean over seeds with its 95 % interval (``_mean_ci``), with
    the Hogg–Fuerstenau (dashed) and Morrell C-model (dotted) predictions for the same
    mill and fill at the slice's bulk density."""
    rows = _mill_rows(table)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    phi = np.linspace(0.3, 1.0, 60)
    for col, fill, sel, grp, x in _by_fill(rows):
        per_m, per_m_ci = _mean_ci(grp, "power_W_per_m")
        watt, watt_ci = _mean_ci(grp, "power_W")
        mass = grp["charge_mass_kg"].mean().to_numpy()
        per_t, per_t_ci = watt / mass, watt_ci / mass  # W/kg = kW/t
        for ax, y, ci in zip(
            axes, (watt, per_m, per_t), (watt_ci, per_m_ci, per_t_ci), strict=True
        ):
            ax.errorbar(x, y, yerr=ci, fmt="o-", color=col, capsize=3, label=f"J = {fill:.2f}")
        d = float(sel["diameter_m"].iloc[0])
        rho = float(sel["bulk_density_kg_m3"].mean())
        length = float(sel["slice_length_m"].mean())
        mass_per_m = float(sel["charge_mass_kg"].mean()) / length
        hf = np.array([reference.hogg_fuerstenau_power(d, fill, p, rho) for p in phi])
        mo = np.array([reference.morrell_power(d, fill, p, rho) for p in phi])
        for ax, scale in zip(axes, (length, 1.0, 1.0 / mass_per_m), strict=True):
            ax.plot(100 * phi, hf * scale, "--", color=col, lw=1, alpha=0.8)
            ax.plot(100 * phi, mo * scale, ":", color=col, lw=1.5)
    for ax, label in zip(
        axes,
        ("power of the slice [W]", "power [W per m of mill]", "power [kW per t of charge]"),
        strict=True,
    ):
        ax.set_xlabel("speed [% of critical]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].plot([], [], "k--", lw=1, label="Hogg–Fuerstenau")
    axes[0].plot([], [], "k:", lw=1.5, label="Morrell C-model")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, out)


def angles_figure(table, out: str | Path) -> Path:
    """Shoulder and toe [deg] against speed, one colour per fill, with Morrell's
    regressions (dotted)."""
    rows = _mill_rows(table)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    phi = np.linspace(0.3, 1.0, 60)
    for col, fill, _, grp, x in _by_fill(rows):
        y, ci = _mean_ci(grp, "shoulder_angle_deg")
        ax.errorbar(
            x, y, yerr=ci, fmt="o-", color=col, capsize=3, label=f"shoulder, J = {fill:.2f}"
        )
        y, ci = _mean_ci(grp, "toe_angle_deg")
        ax.errorbar(
            x, y, yerr=ci, fmt="s-", color=col, mfc="none", capsize=3, label=f"toe, J = {fill:.2f}"
        )
        ang = np.degrees([reference.morrell_angles(fill, p) for p in phi])
        ax.plot(100 * phi, ang[:, 1], ":", color=col)
        ax.plot(100 * phi, ang[:, 0], ":", color=col)
    ax.plot([], [], "k:", label="Morrell's regressions")
    ax.set_xlabel("speed [% of critical]")
    ax.set_ylabel("angle [deg, ccw from +x]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, out)


def regime_map(table, out: str | Path) -> Path:
    """The regime of every case over speed × fill."""
    rows = _mill_rows(table)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for regime, col in REGIME_COLORS.items():
        sel = rows[rows["regime"] == regime]
        ax.scatter(
            100 * sel["speed_fraction"],
            sel["fill_fraction"],
            s=120,
            color=col,
            label=regime,
            edgecolors="k",
        )
    ax.set_xlabel("speed [% of critical]")
    ax.set_ylabel("fill fraction J")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, out)


def sweep_figures(table, out_dir: str | Path) -> list[Path]:
    """The three figures of a mill sweep into ``out_dir``."""
    out_dir = Path(out_dir)
    return [
        power_figure(table, out_dir / "power.png"),
        angles_figure(table, out_dir / "angles.png"),
        regime_map(table, out_dir / "regimes.png"),
    ]


def _save(fig, out: str | Path) -> Path:
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
