"""One self-contained HTML report of a run: scenario, summary, every plot, the animation.

Images and the animation are embedded as base64 data, so the file opens in a browser
with no network and can be mailed as it is.
"""

from __future__ import annotations

import base64
import html
import json
import tempfile
from pathlib import Path

from millsim.results import load
from millsim.viz import plot


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    mime = "image/gif" if path.suffix == ".gif" else "image/png"
    return f'<figure><img alt="{alt}" src="data:{mime};base64,{data}"><figcaption>{alt}' \
           "</figcaption></figure>\n"


def report(run_dir: str | Path, out: str | Path | None = None, animation: bool = True,
           fps: int = 15) -> Path:  # fmt: skip
    """Write ``run_dir/report.html`` (or ``out``); returns its path."""
    from millsim.viz.animate import animate

    run_dir = Path(run_dir)
    out = Path(out) if out else run_dir / "report.html"
    res = load(run_dir)
    parts = []
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        figs = [(plot.snapshot(run_dir, t / "snapshot.png"), "last frame"),
                (plot.time_series(res, t / "series.png"), "time series")]  # fmt: skip
        if "wall_work_J" in res.series:
            figs.append((plot.energy_balance(res, t / "energy.png"), "energy balance"))
        if res.collisions:
            figs.append((plot.collision_spectrum(res, t / "spectrum.png"),
                         "collision-energy spectrum"))  # fmt: skip
        if res.wear:
            figs.append((plot.wear_profile(res, t / "wear.png"), "liner wear"))
        if res.breakage and len(res.breakage.get("parent_id", [])):
            figs.append((plot.size_distribution(res, t / "psd.png"), "ore size distribution"))
            figs.append((plot.breakage_rate(res, t / "rate.png"), "breakage rate by size"))
            figs.append((plot.top_size_kinetics(res, t / "kinetics.png")[0],
                         "mass left in the top size class"))  # fmt: skip
            figs.append((plot.snapshot(run_dir, t / "damage.png", color_by="damage"),
                         "last frame coloured by damage"))  # fmt: skip
        if len({m for fr in (res.frames[0], res.frames[-1]) for m in fr.materials}) > 1:
            figs.append((plot.snapshot(run_dir, t / "materials.png", color_by="material"),
                         "last frame coloured by material"))  # fmt: skip
        if res.mill:
            figs.append((plot.average_field(res, t / "field.png"),
                         "time-averaged charge (lab frame)"))  # fmt: skip
        if animation and len(res.frames) > 1:
            stride = max(1, len(res.frames) // 100)
            figs.append((animate(run_dir, t / "animation.gif", fps=fps, size_px=360,
                                 stride=stride), "animation"))  # fmt: skip
        parts = [_img(p, alt) for p, alt in figs]
    rows = "".join(f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(_fmt(v))}</td></tr>\n"
                   for k, v in res.summary.items())  # fmt: skip
    scenario = (run_dir / "scenario.toml").read_text() if (run_dir / "scenario.toml").exists() \
        else json.dumps(res.scenario, indent=2)  # fmt: skip
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>millsim report — {html.escape(run_dir.name)}</title>
<style>body{{font-family:sans-serif;max-width:980px;margin:2em auto;color:#222}}
table{{border-collapse:collapse}}td{{border:1px solid #ccc;padding:2px 8px;font-size:90%}}
figure{{display:inline-block;margin:0.5em}}img{{max-width:940px}}
pre{{background:#f6f6f6;padding:1em;font-size:85%;overflow:auto}}</style></head><body>
<h1>millsim run: {html.escape(run_dir.name)}</h1>
<h2>Summary</h2><table>{rows}</table>
<h2>Figures</h2>
{''.join(parts)}
<h2>Scenario (resolved)</h2><pre>{html.escape(scenario)}</pre>
</body></html>
"""
    out.write_text(doc)
    return out


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)
