"""One self-contained HTML report of a run (or of a sweep): what was simulated in a
sentence, the figures that matter with units and errors, an interactive viewer of the
frames, the whole summary grouped with units, every plot and the scenario.

Everything is in the file (images as base64, the viewer's script and its frames
inline): it opens in a browser with no network and can be mailed as it is.  The
viewer's frames are quantised (positions and radii to 16 bits of the scene's box and
largest radius, speed and damage to 8 bits of their largest values) and subsampled to
at most VIEWER_BYTES of data, and the GIF animation is left out above
GIF_MAX_PARTICLES particles, so that a page of 10⁴ particles stays under about 20 MB
(docs/file_formats.md).
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import tempfile
from pathlib import Path

import matplotlib.colors
import numpy as np

from millsim import reference
from millsim.io.results import Results, load
from millsim.viz import plot

VIEWER_BYTES = 12_000_000  # the viewer's frames at most (base64 adds a third: 16 MB)
VIEWER_MAX_FRAMES = 400
GIF_MAX_PARTICLES = 2000  # above, the viewer alone shows the motion (a GIF costs MBs)
_BYTES_PER_PARTICLE = 9  # x, y, radius: 2 bytes each; speed, material, damage: 1


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    mime = "image/gif" if path.suffix == ".gif" else "image/png"
    return (
        f'<figure><img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">'
        f"<figcaption>{html.escape(alt)}</figcaption></figure>\n"
    )


# ------------------------------------------------------------------ the summary, for people
# (suffix of a summary key → its unit), longest first
_UNITS = [
    ("_kWh_per_t", "kWh/t"),
    ("_kg_m3", "kg/m³"),
    ("_W_per_m", "W/m"),
    ("_m_s", "m/s"),
    ("_J_per_kg", "J/kg"),
    ("_per_s", "1/s"),
    ("_per_min", "1/min"),
    ("_rad_s", "rad/s"),
    ("_deg", "°"),
    ("_Nm", "N m"),
    ("_kg", "kg"),
    ("_W", "W"),
    ("_J", "J"),
    ("_s", "s"),
    ("_m", "m"),
    ("_rpm", "rpm"),
]
_GROUPS = [
    (
        "Run",
        (
            "status",
            "error",
            "integrator",
            "dt",
            "steps",
            "time_s",
            "n_particles",
            "mean_iterations",
            "max_iterations",
            "unconverged_steps",
            "rebuilds",
            "wall_time_s",
            "particle_steps_per_s",
            "contact_time_s",
            "shortest_contact",
            "expected_speed_m_s",
            "skin_m",
            "event_time_s",
            "kinetic_energy_J",
            "warnings",
        ),
    ),
    (
        "Mill",
        (
            "diameter_m",
            "fill_fraction",
            "bulk_density_kg_m3",
            "speed_fraction",
            "omega_rad_s",
            "rpm",
            "critical_rpm",
            "charge_mass_kg",
            "slice_length_m",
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
            "regime",
            "collisions_particle_particle",
            "collisions_particle_wall",
            "settled_charge",
            "power_W_independent",
        ),
    ),
    (
        "Energy books",
        (
            "shell_work_J",
            "wall_work_J",
            "energy_change_J",
            "dissipated_J",
            "energy_balance_error",
            "breakage_growth_energy_J",
            "breakage_removed_energy_J",
        ),
    ),
]


def unit_of(key: str) -> str:
    """The unit of a summary key, from its name (docs/mill.md, docs/file_formats.md)."""
    if key == "rpm" or key == "critical_rpm":
        return "rpm"
    if key == "dt":
        return "s"
    for suffix, unit in _UNITS:
        if key.endswith(suffix) or key.endswith(suffix + "_stderr"):
            return unit
    return ""


def _fmt(v) -> str:
    if isinstance(v, float):
        return "–" if not math.isfinite(v) else f"{v:.6g}"
    if v is None:
        return "–"
    if isinstance(v, list):
        return "; ".join(map(str, v)) or "–"
    return str(v)


def _no_paths(v):
    """A value with any machine path cut to its last part (a report is sent on)."""
    if isinstance(v, str) and (v.startswith("/") or (len(v) > 2 and v[1] == ":")) and os.sep in v:
        return Path(v).name
    return v


def summary_tables(summary: dict) -> str:
    """The whole summary in groups (run, mill, energy books, ore, other), one row a key
    with its value (± its error where it has one) and unit."""
    keys = [k for k in summary if not k.endswith("_stderr") and k != "undefined"]
    placed: set[str] = set()
    out = []
    ore = [
        k
        for k in keys
        if k.startswith(
            (
                "breakage",
                "ore_",
                "fines",
                "f80",
                "p80",
                "p50",
                "specific_energy",
                "energy_per_fines",
                "bond_",
            )
        )
    ]
    groups = [(name, [k for k in members if k in summary]) for name, members in _GROUPS]
    groups.append(("Ore", [k for k in ore if k not in {m for _, g in groups for m in g}]))
    for _, members in groups:
        placed.update(members)
    groups.append(("Other", [k for k in keys if k not in placed]))
    undefined = summary.get("undefined", {}) or {}
    for name, members in groups:
        if not members:
            continue
        rows = []
        for k in members:
            v = _no_paths(summary[k])
            se = summary.get(f"{k}_stderr")
            text = _fmt(v) + (f" ± {se:.3g}" if isinstance(se, float) and math.isfinite(se) else "")
            why = undefined.get(k) if v is None else None
            rows.append(
                f"<tr><td>{html.escape(k)}</td><td>{html.escape(text)}"
                f"{f' <small>({html.escape(why)})</small>' if why else ''}</td>"
                f"<td>{html.escape(unit_of(k))}</td></tr>"
            )
        out.append(
            f"<h3>{name}</h3><table class='summary'><tr><th>key</th><th>value</th>"
            f"<th>unit</th></tr>{''.join(rows)}</table>"
        )
    return "\n".join(out)


def _pm(s: dict, key: str, spec: str, scale: float = 1.0) -> str:
    v = s.get(key)
    if not isinstance(v, int | float) or not math.isfinite(v):
        return "–"
    se = s.get(f"{key}_stderr")
    text = format(scale * v, spec)
    if isinstance(se, float) and math.isfinite(se):
        text += f" ± {format(scale * se, spec)}"
    return text


def headline(res: Results) -> str:
    """What was simulated in one sentence, then the figures that matter."""
    s, scn = res.summary, res.scenario
    mats = {m["name"]: m for m in scn["materials"]}
    first = res.frames[0] if len(res.frames) else None
    start: dict[str, int] = {}
    if first is not None:
        for m in first.materials:
            start[m] = start.get(m, 0) + 1
    ore = {m for m, spec in mats.items() if spec.get("breakage")}
    parts = [f"{n} {'ore particles' if m in ore else 'balls'} of {m}" for m, n in start.items()]
    what = ", ".join(parts) or "no particles"
    if res.mill:
        mill = scn["mill"]
        lifters = (mill.get("lifters") or {}).get("count", 0)
        shell = (
            f"{lifters} lifters"
            if lifters
            else ("a liner" if mill.get("liner") else "a smooth shell")
        )
        sentence = (
            f"A mill of {mill['diameter']:.3g} m with {shell} at "
            f"{_pm(s, 'speed_fraction', '.0f', 100)} % of critical "
            f"({s.get('rpm', math.nan):.1f} rpm), filled to J = "
            f"{s.get('fill_fraction', math.nan):.2f} with {what}, for "
            f"{s.get('time_s', math.nan):.3g} s of rotation."
        )
    else:
        sentence = (
            f"A scene of {len(scn.get('walls', []))} walls and {what}, for "
            f"{s.get('time_s', math.nan):.3g} s."
        )
    rows = []
    if res.mill:
        ore_t = (s.get("ore_feed_mass_kg") or 0.0) / 1000.0
        kwh_t = (
            f"{s['power_W'] * s['time_s'] / 3.6e6 / ore_t:.3g}"
            if ore_t and isinstance(s.get("power_W"), float)
            else "–"
        )
        rows += [
            (
                "power",
                f"{_pm(s, 'power_W', '.3g')} W; {_pm(s, 'power_W_per_m', '.4g')} "
                f"W/m" + (f"; {kwh_t} kWh per t of ore over the run" if ore_t else ""),
            ),
            ("torque", f"{_pm(s, 'torque_Nm', '.4g')} N m"),
            (
                "regime",
                s.get("regime")
                or "– (" + (s.get("undefined", {}).get("regime") or "undefined") + ")",
            ),
            (
                "shoulder, toe",
                f"{_pm(s, 'shoulder_angle_deg', '.0f')}°, "
                f"{_pm(s, 'toe_angle_deg', '.0f')}° (counter-clockwise from the rising side's "
                "horizontal: drawn on the right)",
            ),
            ("in flight", f"{_pm(s, 'fraction_in_flight', '.1f', 100)} % of the particles"),
        ]
        rho, fill, phi = (
            s.get("bulk_density_kg_m3"),
            s.get("fill_fraction"),
            s.get("speed_fraction"),
        )
        if (
            all(isinstance(v, float) and math.isfinite(v) for v in (rho, fill, phi))
            and 0 < fill < 1
            and 0 < phi < 1
        ):
            d = scn["mill"]["diameter"]
            mo = reference.morrell_power(d, fill, phi, rho)
            hf = reference.hogg_fuerstenau_power(d, fill, phi, rho)
            rows.append(
                (
                    "power per metre, references",
                    f"Morrell C-model {mo:.4g} W/m, "
                    f"Hogg–Fuerstenau {hf:.4g} W/m (same mill, fill, speed and bulk "
                    f"density; simulated {_pm(s, 'power_W_per_m', '.4g')} W/m)",
                )
            )
    if "breakage_events" in s:

        def mm(v) -> str:
            return "–" if not isinstance(v, float) else f"{1e3 * v:.2f} mm"

        feed = s.get("ore_feed_mass_kg") or 0.0
        fines = f"{100 * s['fines_mass_kg'] / feed:.1f} %" if feed else "–"
        bond = s.get("bond_energy_kWh_per_t")
        rows += [
            (
                "ore",
                f"{s['breakage_events']} breakage events; P80 "
                f"{mm(s.get('f80_m'))} → {mm(s.get('p80_m'))}, P50 {mm(s.get('p50_m'))}, "
                f"fines {fines}",
            ),
            (
                "energy per tonne of ore",
                f"{_fmt(s.get('specific_energy_kWh_per_t'))} "
                f"kWh/t by the shell, {_fmt(s.get('ore_absorbed_kWh_per_t'))} kWh/t taken up "
                f"by the ore"
                + (
                    f"; Bond's law: {bond:.3g} kWh/t at Wi "
                    f"{s['bond_work_index_kWh_per_t']:.3g} kWh/t"
                    if isinstance(bond, float)
                    else ""
                ),
            ),
        ]
    cells = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    warn = "".join(f"<li>{html.escape(w)}</li>" for w in s.get("warnings", []))
    return (
        f"<p class='lead'>{html.escape(sentence)}</p>"
        f"<div class='head'><table class='headline'>{cells}</table>{_angles_svg(s)}</div>"
        + (f"<ul class='warn'>{warn}</ul>" if warn else "")
    )


def _angles_svg(s: dict) -> str:
    """The angle convention drawn: the shell, 0° on the rising side, the shoulder and
    toe of this run."""
    if "shoulder_angle_deg" not in s:
        return ""
    lines = []
    for key, col in (("shoulder_angle_deg", "#d62728"), ("toe_angle_deg", "#2ca02c")):
        a = s.get(key)
        if isinstance(a, float) and math.isfinite(a):
            x, y = 60 + 45 * math.cos(math.radians(a)), 60 - 45 * math.sin(math.radians(a))
            lines.append(
                f"<line x1='60' y1='60' x2='{x:.1f}' y2='{y:.1f}' stroke='{col}' "
                f"stroke-width='2'/><text x='{x:.0f}' y='{y:.0f}' font-size='9' "
                f"fill='{col}'>{key.split('_')[0]}</text>"
            )
    return (
        "<svg width='150' height='125' viewBox='0 0 150 125' aria-label='angle "
        "convention'><circle cx='60' cy='60' r='45' fill='none' stroke='#555'/>"
        "<line x1='60' y1='60' x2='112' y2='60' stroke='#999' stroke-dasharray='3'/>"
        "<text x='108' y='72' font-size='9'>0°</text><text x='52' y='11' font-size='9'>"
        "90°</text><path d='M 100 40 A 45 45 0 0 0 80 20' fill='none' stroke='#555' "
        "marker-end='url(#a)'/><defs><marker id='a' markerWidth='6' markerHeight='6' "
        "refX='3' refY='3' orient='auto'><path d='M0,0 L6,3 L0,6 z' fill='#555'/>"
        "</marker></defs>"
        + "".join(lines)
        + "<text x='0' y='120' font-size='9'>turning counter-clockwise</text></svg>"
    )


# ------------------------------------------------------------------ the viewer
def viewer_data(
    res: Results, max_bytes: int = VIEWER_BYTES, max_frames: int = VIEWER_MAX_FRAMES
) -> dict:
    """The frames for the viewer, quantised, subsampled to at most ``max_bytes`` of
    particle data and ``max_frames`` frames (evenly, the last frame kept)."""
    nf = len(res.frames)
    total = int(res.frames.sizes.sum())
    per_frame = max(total / max(nf, 1), 1.0) * _BYTES_PER_PARTICLE
    keep = max(1, min(nf, max_frames, int(max_bytes // per_frame)))
    idx = np.unique(np.linspace(0, nf - 1, keep).round().astype(int)) if nf else np.zeros(0, int)
    frames = [res.frames[int(k)] for k in idx]
    allx = np.vstack(
        [f.positions for f in frames]
        + [res.wall_vertices(frames[0], w) for w in range(len(res.walls["center"]))]
    )
    lo, hi = allx.min(axis=0), allx.max(axis=0)
    span = float(max(hi - lo)) or 1.0
    rmax = max(float(f.radii.max(initial=0.0)) for f in frames) or 1.0
    speeds = [np.hypot(*f.velocities.T) for f in frames]
    vmax = max(float(v.max(initial=0.0)) for v in speeds) or 1.0
    rho = {m["name"]: m["density"] for m in res.scenario["materials"]}
    names = [m["name"] for m in res.scenario["materials"]]

    dam = [f.mass_and_damage(rho)[1] for f in frames]
    dmax = max(float(d.max(initial=0.0)) for d in dam) or 1.0

    def q16(v: np.ndarray, top: float) -> np.ndarray:
        return np.clip(np.round(v / top * 65535), 0, 65535).astype("<u2")

    def q8(v: np.ndarray, top: float) -> np.ndarray:
        return np.clip(np.round(v / top * 255), 0, 255).astype(np.uint8)

    def b64(parts: list[np.ndarray]) -> str:
        return base64.b64encode(np.concatenate(parts).tobytes() if parts else b"").decode()

    colors = plot.material_colors(res)
    series_name = "power_W" if "power_W" in res.series else "kinetic_energy_J"
    t_ser = np.asarray(res.series.get("time", []), float)
    v_ser = np.asarray(res.series.get(series_name, np.zeros(len(t_ser))), float)
    step = max(1, len(t_ser) // 2000)
    walls = []
    for w in range(len(res.walls["center"])):
        sel = res.walls["seg_wall"] == w
        walls.append(
            {
                "center": [float(c) for c in res.walls["center"][w]],
                "local": res.walls["seg_local"][sel][:, :2].round(6).tolist(),
            }
        )
    return {
        "n": [len(f.ids) for f in frames],
        "t": [float(f.time) for f in frames],
        "box": [float(lo[0]), float(lo[1]), float(lo[0] + span), float(lo[1] + span)],
        "rmax": rmax,
        "vmax": vmax,
        "dmax": dmax,
        "materials": names,
        "present": [any(n in set(f.materials) for f in frames) for n in names],
        "material_colors": [matplotlib.colors.to_hex(colors[n]) for n in names],
        "x": b64([q16((f.positions - lo).ravel(), span) for f in frames]),
        "r": b64([q16(f.radii, rmax) for f in frames]),
        "s": b64([q8(v, vmax) for v in speeds]),
        "m": b64([np.array([names.index(m) for m in f.materials], np.uint8) for f in frames]),
        "d": b64([q8(d, dmax) for d in dam]),
        "wall_angle": [[float(a) for a in f.wall_angles] for f in frames],
        "walls": walls,
        "series": {
            "name": series_name,
            "time": t_ser[::step].round(6).tolist(),
            "value": [float(v) if math.isfinite(v) else None for v in v_ser[::step]],
        },
        "frames_total": nf,
    }


def viewer_html(res: Results, max_bytes: int = VIEWER_BYTES) -> str:
    """The viewer: a canvas with play/pause, a frame slider, the speed and the colour,
    a legend, and the time series with a cursor at the frame; its script inline."""
    if not len(res.frames):
        return "<p>No frames to show.</p>"
    data = viewer_data(res, max_bytes)
    script = (Path(__file__).with_name("viewer.js")).read_text()
    note = (
        f"{len(data['n'])} of the run's {data['frames_total']} frames"
        if len(data["n"]) < data["frames_total"]
        else f"all {data['frames_total']} frames"
    )
    return f"""<div id="mv">
<canvas id="mv-canvas" width="560" height="560"></canvas>
<div class="mv-controls"><button id="mv-play" type="button">play</button>
<input id="mv-frame" type="range" min="0" max="0" value="0" aria-label="frame">
<label>frames/s <select id="mv-speed"><option>5</option><option>10</option>
<option selected>30</option><option>60</option></select></label>
<label>colour by <select id="mv-color"><option value="speed">speed</option>
<option value="size">size</option><option value="material">material</option>
<option value="damage">damage</option></select></label></div>
<div id="mv-time"></div><div id="mv-legend"></div>
<canvas id="mv-series" width="560" height="140"></canvas>
<p class="small">{note} (quantised: positions to 1/65536 of the scene, speed and
damage to 1/256 of their largest values)</p></div>
<script>window.MILLSIM_VIEW = {json.dumps(data, separators=(",", ":"))};</script>
<script>{script}</script>"""


_STYLE = """body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;font-size:90%;
text-align:left;vertical-align:top}.lead{font-size:115%}.head{display:flex;gap:1em}
.warn{color:#a40}figure{display:inline-block;margin:0.5em}img{max-width:940px}
pre{background:#f6f6f6;padding:1em;font-size:85%;overflow:auto}.small{font-size:80%;color:#555}
.mv-controls{margin:0.3em 0}#mv-frame{width:300px}.mv-key{margin-right:0.6em}
.mv-key i{display:inline-block;width:0.9em;height:0.9em;margin-right:0.2em;
vertical-align:middle;border:1px solid #555}canvas{border:1px solid #ddd}
th.sortable{cursor:pointer}"""


def report(
    run_dir: str | Path, out: str | Path | None = None, animation: bool = True, fps: int = 15
) -> Path:
    """Write ``run_dir/report.html`` (or ``out``) of a run, or of a sweep if
    ``run_dir`` holds one (``sweep_report``); returns its path."""
    run_dir = Path(run_dir)
    if (run_dir / "sweep.parquet").is_file() and not (run_dir / "results.h5").exists():
        return sweep_report(run_dir, out)
    from millsim.viz.animate import animate

    out = Path(out) if out else run_dir / "report.html"
    res = load(run_dir)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        figs = [
            (plot.snapshot(run_dir, t / "snapshot.png"), "last frame"),
            (plot.time_series(res, t / "series.png"), "time series"),
        ]
        if "wall_work_J" in res.series:
            figs.append((plot.energy_balance(res, t / "energy.png"), "energy balance"))
        if res.collisions:
            figs.append(
                (plot.collision_spectrum(res, t / "spectrum.png"), "collision-energy spectrum")
            )
        if res.wear:
            figs.append((plot.wear_profile(res, t / "wear.png"), "liner wear"))
        if res.breakage and len(res.breakage.get("parent_id", [])):
            figs.append((plot.size_distribution(res, t / "psd.png"), "ore size distribution"))
            figs.append((plot.breakage_rate(res, t / "rate.png"), "breakage rate by size"))
            figs.append(
                (
                    plot.top_size_kinetics(res, t / "kinetics.png")[0],
                    "mass left in the top size class",
                )
            )
            figs.append(
                (
                    plot.snapshot(run_dir, t / "damage.png", color_by="damage"),
                    "last frame coloured by damage",
                )
            )
        if len({m for fr in (res.frames[0], res.frames[-1]) for m in fr.materials}) > 1:
            figs.append(
                (
                    plot.snapshot(run_dir, t / "materials.png", color_by="material"),
                    "last frame coloured by material",
                )
            )
        if res.mill:
            figs.append(
                (plot.average_field(res, t / "field.png"), "time-averaged charge (lab frame)")
            )
        if animation and len(res.frames) > 1 and res.frames.sizes.max() <= GIF_MAX_PARTICLES:
            stride = max(1, len(res.frames) // 100)
            figs.append(
                (
                    animate(run_dir, t / "animation.gif", fps=fps, size_px=360, stride=stride),
                    "animation",
                )
            )
        parts = [_img(p, alt) for p, alt in figs]
    scenario = (
        (run_dir / "scenario.toml").read_text()
        if (run_dir / "scenario.toml").exists()
        else json.dumps(res.scenario, indent=2)
    )
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>millsim report — {html.escape(run_dir.name)}</title>
<style>{_STYLE}</style></head><body>
<h1>millsim run: {html.escape(run_dir.name)}</h1>
{headline(res)}
<h2>Viewer</h2>
{viewer_html(res)}
<h2>Summary</h2>
{summary_tables(res.summary)}
<h2>Figures</h2>
{"".join(parts)}
<h2>Scenario (resolved)</h2><pre>{html.escape(scenario)}</pre>
</body></html>
"""
    out.write_text(doc)
    return out


# ------------------------------------------------------------------ sweeps
_SORT_JS = """document.querySelectorAll("table.sortable").forEach(t => {
  t.querySelectorAll("th").forEach((th, c) => th.addEventListener("click", () => {
    const rows = Array.from(t.querySelectorAll("tr")).slice(1), up = th.dataset.up !== "1";
    const key = r => { const s = r.children[c].dataset.v ?? r.children[c].textContent;
      const x = parseFloat(s); return Number.isNaN(x) ? s : x; };
    rows.sort((a, b) => { const p = key(a), q = key(b);
      return (p < q ? -1 : p > q ? 1 : 0) * (up ? 1 : -1); });
    th.dataset.up = up ? "1" : "0";
    rows.forEach(r => t.appendChild(r));
  }));
});"""


def sweep_report(sweep_dir: str | Path, out: str | Path | None = None) -> Path:
    """``SWEEP_DIR/report.html``: the sweep's table (sortable: click a column), its
    figures, and each case linked to its own report (made here, without animation, for
    the cases that ran and have none)."""
    from millsim.io.tables import load as load_table

    sweep_dir = Path(sweep_dir)
    out = Path(out) if out else sweep_dir / "report.html"
    table = load_table(sweep_dir)
    cols = [c for c in table.columns if c not in ("error",)]
    shown = [
        c
        for c in cols
        if c in ("case", "status", "seed")
        or "." in c
        or c
        in (
            "power_W",
            "power_W_per_m",
            "torque_Nm",
            "shoulder_angle_deg",
            "toe_angle_deg",
            "fraction_in_flight",
            "regime",
            "p80_m",
            "breakage_events",
            "wall_time_s",
        )
    ]
    rows = []
    for _, r in table.iterrows():
        case_dir = sweep_dir / "cases" / str(r["case"])
        link = str(r["case"])
        if (case_dir / "results.h5").is_file():
            rep = case_dir / "report.html"
            if not rep.is_file():
                report(case_dir, rep, animation=False)
            link = (
                f"<a href='{html.escape(os.path.relpath(rep, out.parent))}'>"
                f"{html.escape(str(r['case']))}</a>"
            )
        cells = []
        for c in shown:
            v = r[c]
            text = link if c == "case" else html.escape(_fmt(v.item() if hasattr(v, "item") else v))
            sort = (
                f" data-v='{v}'" if isinstance(v, int | float) and not isinstance(v, bool) else ""
            )
            cells.append(f"<td{sort}>{text}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    head = "".join(
        f"<th class='sortable'>{html.escape(c)}{' [' + unit_of(c) + ']' if unit_of(c) else ''}</th>"
        for c in shown
    )
    figs = [
        _img(sweep_dir / name, alt)
        for name, alt in (
            ("power.png", "power against speed, with the reference models"),
            ("angles.png", "shoulder and toe against speed"),
            ("regimes.png", "regime map"),
        )
        if (sweep_dir / name).is_file()
    ]
    n_ok = int((table["status"] == "ok").sum())
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>millsim sweep — {html.escape(sweep_dir.name)}</title>
<style>{_STYLE}</style></head><body>
<h1>millsim sweep: {html.escape(sweep_dir.name)}</h1>
<p class="lead">{len(table)} cases ({n_ok} ran to the end). Click a column's name to sort
by it; a case's name opens its own report.</p>
<table class="sortable" id="sweep-table"><tr>{head}</tr>{"".join(rows)}</table>
<h2>Figures</h2>
{"".join(figs)}
<script>{_SORT_JS}</script>
</body></html>
"""
    out.write_text(doc)
    return out
