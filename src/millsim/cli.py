"""Command line: ``millsim run | regimes | scan | plot | animate | export-vtk | report``."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from millsim.errors import MillsimError, ScenarioError


class ProgressBar:
    """One status line on stderr: simulated time, steps/s, ETA."""

    def __init__(self, stream=sys.stderr, min_interval: float = 0.25):
        self.stream = stream
        self.min_interval = min_interval
        self.last = 0.0
        self.t0 = time.perf_counter()

    def __call__(self, t: float, t_end: float, steps_per_s: float) -> None:
        now = time.perf_counter()
        if now - self.last < self.min_interval and t < t_end:
            return
        self.last = now
        frac = min(t / t_end, 1.0) if t_end > 0 else 1.0
        el = now - self.t0
        eta = el * (1 - frac) / frac if frac > 0 else float("inf")
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r[{bar:<30}] t = {t:.4g}/{t_end:.4g} s  {steps_per_s:,.0f} steps/s  "
                          f"ETA {eta:.0f} s ")  # fmt: skip
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")


def _run(args: argparse.Namespace) -> int:
    from millsim.scenario import Scenario
    from millsim.simulation import Simulation

    if args.resume:
        out = Path(args.resume)
        if not (out / "checkpoint.pkl").exists():
            raise ScenarioError("--resume", str(out), "no checkpoint.pkl in that directory")
        from millsim.io import checkpoint

        found = checkpoint.format_of(out / "checkpoint.pkl")
        if found != checkpoint.FORMAT:
            raise ScenarioError(
                "--resume", str(out),
                f"its checkpoint.pkl has format {found!r}, this millsim reads "
                f"{checkpoint.FORMAT!r} (written by another version: rerun it from the "
                "start)")  # fmt: skip
        scn = Scenario.from_toml(out / "scenario.toml")
    else:
        if args.scenario is None:
            raise ScenarioError("scenario", None, "give a scenario file (or --resume DIR)")
        scn = Scenario.from_toml(args.scenario)
        out = Path(args.out) if args.out else Path("results") / Path(args.scenario).stem
    sim = Simulation(scn)
    print(f"millsim: {sim.n_particles} particles, dt = {sim.dt:.3g} s "
          f"({sim.integrator}), writing to {out}", file=sys.stderr)  # fmt: skip
    for w in sim.warnings:
        print(f"millsim: warning: {w}", file=sys.stderr)
    bar = ProgressBar() if not args.quiet else None
    try:
        summary = sim.run(out=out, progress=bar, resume=bool(args.resume))
    finally:
        if bar is not None:
            bar.close()
    print(f"done: {summary['steps']} steps in {summary['wall_time_s']:.2f} s, "
          f"{summary['particle_steps_per_s']:.3g} particle-steps/s, "
          f"mean iterations {summary['mean_iterations']:.2f}; results in {out}")  # fmt: skip
    if "power_W" in summary:
        from millsim.observers_mill import format_angle as deg

        print(f"mill: {100 * summary['speed_fraction']:.0f} % of critical "
              f"({summary['rpm']:.1f} rpm), power {summary['power_W']:.2f} W "
              f"({summary['power_W_per_m']:.0f} W/m), torque {summary['torque_Nm']:.3f} N m, "
              f"shoulder {deg(summary['shoulder_angle_deg'])}, "
              f"toe {deg(summary['toe_angle_deg'])}, {summary['regime']}, energy balance "
              f"error {100 * summary['energy_balance_error']:.2f} %")  # fmt: skip
    return 0


def parse_speeds(text: str) -> list[float]:
    """"0.3:1.3:0.1" (inclusive range) or "0.3,0.8,1.5" → fractions of critical."""
    try:
        if ":" in text:
            a, b, step = (float(v) for v in text.split(":"))
            if step <= 0 or b < a:
                raise ValueError
            n = int(math.floor((b - a) / step + 1e-9)) + 1
            return [round(a + k * step, 10) for k in range(n)]
        vals = [float(v) for v in text.split(",") if v.strip()]
        if not vals:
            raise ValueError
        return vals
    except ValueError:
        raise ScenarioError("--speeds", text, "must be start:stop:step or a comma list of "
                            "fractions of critical speed, e.g. 0.3:1.3:0.1") from None


def _speed_runs(scenario: str | None, speeds: list[float], out: Path, quiet: bool,
                duration: float | None) -> list[dict]:  # fmt: skip
    from millsim.scenario import Scenario
    from millsim.simulation import Simulation

    path = Path(scenario) if scenario else Path(__file__).parent / "data" / "regimes.toml"
    base = Scenario.from_toml(path)
    if base.mill is None:
        raise ScenarioError("mill", None, f"{path} has no [mill]: a speed scan needs a mill")
    for phi in speeds:
        if phi < 0:
            raise ScenarioError("--speeds", phi, "speeds must be ≥ 0")
    rows = []
    for phi in speeds:
        scn = Scenario.from_dict(base.to_dict())
        scn.mill.speed_fraction, scn.mill.rpm = phi, None
        if duration is not None:
            scn.simulation.duration = duration
        sim = Simulation(scn)
        run_dir = out / f"speed_{phi:.3f}"
        print(f"millsim: {100 * phi:.0f} % of critical → {run_dir}", file=sys.stderr)
        bar = None if quiet else ProgressBar()
        try:
            s = sim.run(out=run_dir, progress=bar)
        finally:
            if bar is not None:
                bar.close()
        rows.append({**{k: s[k] for k in SCAN_KEYS}, "dir": str(run_dir)})
    return rows


SCAN_KEYS = ("speed_fraction", "rpm", "power_W", "power_W_per_m", "torque_Nm",
             "shoulder_angle_deg", "toe_angle_deg", "fraction_in_flight", "regime",
             "energy_balance_error")  # fmt: skip


def _table(rows: list[dict]) -> str:
    head = "| " + " | ".join(SCAN_KEYS) + " |\n|" + "---|" * len(SCAN_KEYS) + "\n"
    body = ""
    for r in rows:
        cells = [f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in SCAN_KEYS]
        body += "| " + " | ".join(cells) + " |\n"
    return head + body


def _write_table(rows: list[dict], out: Path) -> None:
    import csv

    with (out / "scan.csv").open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=[*SCAN_KEYS, "dir"])
        wr.writeheader()
        wr.writerows(rows)
    (out / "scan.md").write_text(_table(rows))


def _regimes(args: argparse.Namespace) -> int:
    from millsim.viz.plot import regimes_figure

    out = Path(args.out or "results/regimes")
    speeds = parse_speeds(args.speeds)
    rows = _speed_runs(args.scenario, speeds, out, args.quiet, args.duration)
    _write_table(rows, out)
    fig = regimes_figure([r["dir"] for r in rows], out / "regimes.png")
    print(_table(rows) + f"\nfigure: {fig}")
    return 0


def _scan(args: argparse.Namespace) -> int:
    from millsim.viz.plot import scan_plot

    out = Path(args.out or Path("results") / (Path(args.scenario).stem + "_scan"))
    rows = _speed_runs(args.scenario, parse_speeds(args.speeds), out, args.quiet, args.duration)
    _write_table(rows, out)
    fig = scan_plot(rows, out / "scan.png")
    print(_table(rows) + f"\ntable: {out / 'scan.csv'}, figure: {fig}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from millsim.viz.plot import snapshot

    out = Path(args.out or Path(args.dir) / "snapshot.png")
    print(snapshot(args.dir, out, args.frame, args.color))
    return 0


class Counter:
    """Progress of a job of n items on stderr."""

    def __init__(self, what: str):
        self.what = what

    def __call__(self, k: int, n: int) -> None:
        sys.stderr.write(f"\r{self.what}: {k}/{n}")
        if k == n:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _animate(args: argparse.Namespace) -> int:
    from millsim.viz.animate import animate

    out = animate(args.dir, args.out, fps=args.fps, stride=args.stride, size_px=args.size,
                  progress=None if args.quiet else Counter("rendering frames"))  # fmt: skip
    print(out)
    return 0


def _export_vtk(args: argparse.Namespace) -> int:
    from millsim.io.vtk import export

    print(export(args.dir, args.out, None if args.quiet else Counter("writing VTK frames")))
    return 0


def _report(args: argparse.Namespace) -> int:
    from millsim.viz.report import report

    print(report(args.dir, args.out, animation=not args.no_animation))
    return 0


def _speed_run_args(p: argparse.ArgumentParser, speeds: str, out: str) -> None:
    """Options shared by the commands that run one mill at several speeds."""
    p.add_argument("--speeds", default=speeds,
                   help="fractions of critical: start:stop:step or a comma list")  # fmt: skip
    p.add_argument("--duration", type=float, help="simulated seconds per speed")
    p.add_argument("--out", help=f"output directory (default {out})")
    p.add_argument("--quiet", action="store_true")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="millsim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run a scenario file")
    p.add_argument("scenario", nargs="?", help="scenario TOML file")
    p.add_argument("--out", help="output directory (default results/<scenario name>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its checkpoint")
    p.add_argument("--threads", type=int, help="threads for the force loop (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
    p = sub.add_parser("regimes", help="the same mill at three speeds, one picture")
    p.add_argument("scenario", nargs="?", help="mill scenario (default: the built-in lab mill)")
    _speed_run_args(p, "0.3,0.8,1.5", "results/regimes")
    p.set_defaults(func=_regimes)
    p = sub.add_parser("scan", help="run a mill scenario over speeds; table and plot")
    p.add_argument("scenario")
    _speed_run_args(p, "0.3:1.3:0.1", "results/<name>_scan")
    p.set_defaults(func=_scan)
    p = sub.add_parser("plot", help="picture of one frame of a run")
    p.add_argument("dir")
    p.add_argument("--frame", type=int, default=-1)
    p.add_argument("--color", choices=("speed", "material", "size"), default="speed")
    p.add_argument("--out", help="PNG file (default DIR/snapshot.png)")
    p.set_defaults(func=_plot)
    p = sub.add_parser("animate", help="MP4 (or GIF) of a run's frames")
    p.add_argument("dir")
    p.add_argument("--out", help="FILE.mp4 or FILE.gif (default DIR/animation.mp4)")
    p.add_argument("--fps", type=int, default=20)
    p.add_argument("--stride", type=int, default=1, help="use every n-th frame")
    p.add_argument("--size", type=int, default=480, help="picture size in pixels")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_animate)
    p = sub.add_parser("export-vtk", help="ParaView files of a run (one per frame, run.pvd)")
    p.add_argument("dir")
    p.add_argument("--out", help="folder (default DIR/vtk)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_export_vtk)
    p = sub.add_parser("report", help="self-contained report.html of a run")
    p.add_argument("dir")
    p.add_argument("--out", help="HTML file (default DIR/report.html)")
    p.add_argument("--no-animation", action="store_true")
    p.set_defaults(func=_report)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except MillsimError as exc:
        print(f"millsim: error: {exc}", file=sys.stderr)
        return 2 if exc.__class__.__name__ == "ScenarioError" else 1
    except KeyboardInterrupt:
        print("\nmillsim: interrupted; results written so far are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
