"""The size and the time of ``millsim report`` for a run of many particles.

    python benchmarks/bench_report.py [--n 10000] [--frames 200]

A bed of ``n`` particles (``bench_engine.packing``, falling in its box) runs for
``frames`` frames; then the report is made with and without its GIF animation, and
the page's size, the viewer's share of it and the wall times are printed.
"""

from __future__ import annotations

import argparse
import re
import tempfile
import time
from pathlib import Path

import bench_engine

from millsim.runner import run_simulation
from millsim.viz.report import report


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    sim = bench_engine.packing(args.n, "velocity-verlet")
    every = 20
    sim.scenario.simulation.duration = args.frames * every * sim.dt
    sim.scenario.output.frame_interval = every * sim.dt
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        run_simulation(sim, out=out)
        for animation in (False, True):
            t = time.perf_counter()
            page = report(out, Path(tmp) / f"report-{animation}.html", animation=animation)
            wall = time.perf_counter() - t
            text = page.read_text()
            view = re.search(r"window\.MILLSIM_VIEW = (\{.*?\});</script>", text, re.S)
            kept = re.search(r"(\d+) of the run's (\d+) frames|all (\d+) frames", text)
            print(
                f"| {args.n} | {args.frames} | {'yes' if animation else 'no'} | "
                f"{len(text) / 1e6:.1f} MB | {len(view.group(1)) / 1e6:.1f} MB | "
                f"{kept.group(0)} | {wall:.1f} s | {draw_ms(page)} |",
                flush=True,
            )


def draw_ms(page: Path) -> str:
    """Milliseconds per frame the viewer takes in Debian's chromium (headless, software
    drawing): the median of 60 frames drawn by moving the slider, or "–" without a
    browser."""
    import shutil

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return "–"
    path = shutil.which("chromium")
    if path is None:
        return "–"
    args = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
    ]
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=args)
        tab = b.new_page()
        t = time.perf_counter()
        tab.goto(page.resolve().as_uri())
        tab.wait_for_selector("#mv-canvas")
        load = time.perf_counter() - t
        ms = tab.evaluate("""() => { const s = document.getElementById('mv-frame'), out = [];
            for (let k = 0; k < 60; k++) { const t = performance.now();
              s.value = String(k % (Number(s.max) + 1)); s.dispatchEvent(new Event('input'));
              document.getElementById('mv-canvas').getContext('2d').getImageData(0, 0, 1, 1);
              out.push(performance.now() - t); }
            out.sort((a, b) => a - b); return out[30]; }""")
        b.close()
    return f"{ms:.1f} ms a frame, page loads in {load:.1f} s"


if __name__ == "__main__":
    main()
