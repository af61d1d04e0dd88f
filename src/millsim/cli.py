"""Command line: ``millsim run | regimes | scan | sweep | compare | grind | plot |
animate | export-vtk | report``."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from millsim.errors import MillsimError, ResultsError, ScenarioError
from millsim.progress import Counter, RunProgress


class _Parser(argparse.ArgumentParser):
    """argparse with errors in the project's one-line form (exit 2)."""

    def error(self, message: str):  # type: ignore[override]
        sub = self.prog.removeprefix("millsim").strip()
        self.exit(
            2,
            f"millsim: error: {sub + ': ' if sub else ''}{message} (millsim "
            f"{sub + ' ' if sub else ''}--help lists the options)\n",
        )


def _positive_int(text: str) -> int:
    try:
        val = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer ≥ 1") from None
    if val < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer ≥ 1")
    return val


def _nonnegative_float(text: str) -> float:
    try:
        val = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a number ≥ 0") from None
    if not math.isfinite(val) or val < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number ≥ 0")
    return val


def _positive_float(text: str) -> float:
    try:
        val = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a number > 0") from None
    if not math.isfinite(val) or val <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return val


def _run(args: argparse.Namespace) -> int:
    from millsim.engine.simulation import Simulation
    from millsim.io.outdir import check_out_dir, check_unlocked
    from millsim.runner import run_simulation
    from millsim.scenario import Scenario

    if args.resume:
        from millsim.io import checkpoint

        out = Path(args.resume)
        for given, what in ((args.scenario, "a scenario file"), (args.out, "--out")):
            if given is not None:
                raise ScenarioError(
                    "--resume",
                    str(out),
                    f"continues the run in that folder with its own "
                    f"scenario.toml; do not give {what} with it",
                )
        check_unlocked(out, "--resume")
        head = checkpoint.check_resumable(out)
        if checkpoint.is_complete(out):
            print(
                f"millsim: the run in {out} is complete (summary.json: status ok); nothing "
                "to resume",
                file=sys.stderr,
            )
            return 0
        scn = Scenario.from_toml(out / "scenario.toml")
    else:
        if args.scenario is None:
            raise ScenarioError("scenario", None, "give a scenario file (or --resume DIR)")
        out = Path(args.out) if args.out else Path("results") / Path(args.scenario).stem
        check_out_dir(out, "--out")
        check_unlocked(out, "--out")
        scn = Scenario.from_toml(args.scenario)
    if args.threads is not None:
        scn.simulation.threads = args.threads
    sim = Simulation(scn)
    if args.resume:
        checkpoint.check_fits(sim, out)
    threads = sim.kernel_threads()
    plural = "s" if threads > 1 else ""
    how = f"dt = {sim.dt:.3g} s ({sim.settings.integrator}, {threads} thread{plural})"
    if args.resume and head.get("particles") is not None:  # (the fresh scene's are not the run's)
        print(
            f"millsim: resuming at t = {head['time']:.4g} s with {head['particles']} "
            f"particles, {how}, writing to {out}",
            file=sys.stderr,
        )
    else:
        print(f"millsim: {sim.n_particles} particles, {how}, writing to {out}", file=sys.stderr)
    for w in sim.settings.warnings:
        print(f"millsim: warning: {w}", file=sys.stderr)
    bar = RunProgress() if not args.quiet else None
    try:
        summary = run_simulation(sim, out=out, progress=bar, resume=bool(args.resume))
    finally:
        if bar is not None:
            bar.close()
    print(
        f"done: {summary['steps']} steps in {summary['wall_time_s']:.2f} s, "
        f"{summary['particle_steps_per_s']:.3g} particle-steps/s, "
        f"mean iterations {summary['mean_iterations']:.2f}; results in {out}"
    )
    if "power_W" in summary:
        from millsim.mill.observers import format_angle as deg
        from millsim.mill.observers import format_value as _num

        def pm(key: str, spec: str) -> str:  # "18.72 ± 0.31": the value and its error
            se = summary.get(f"{key}_stderr")
            return _num(summary[key], spec) + ("" if se is None else f" ± {se:{spec}}")

        print(
            f"mill: {_num(summary['speed_fraction'], '.0f', 100)} % of critical "
            f"({summary['rpm']:.1f} rpm), power {pm('power_W', '.2f')} W "
            f"({pm('power_W_per_m', '.0f')} W/m), torque "
            f"{pm('torque_Nm', '.3f')} N m, "
            f"shoulder {deg(summary['shoulder_angle_deg'])}, "
            f"toe {deg(summary['toe_angle_deg'])}, {summary['regime'] or 'regime –'}, "
            f"energy balance error {_num(summary['energy_balance_error'], '.2f', 100)} %"
        )
    if "breakage_events" in summary:
        print(ore_line(summary))
    for w in summary.get("warnings", [])[len(sim.settings.warnings) :]:
        print(f"millsim: warning: {w}", file=sys.stderr)
    return 0


def ore_line(summary: dict) -> str:
    """``ore: 1167 events, P80 16.0 → 6.5 mm, fines 61 %, 0.10 kWh/t (Bond 0.55 kWh/t at
    Wi 13.1)``: what happened to the ore, from a run's summary."""

    def mm(v: float | None) -> str:
        return "–" if v is None else f"{1e3 * v:.1f}"

    feed = summary.get("ore_feed_mass_kg") or 0.0
    fines = 100 * summary["fines_mass_kg"] / feed if feed > 0 else None
    kwh = summary.get("specific_energy_kWh_per_t")
    text = (
        f"ore: {summary['breakage_events']} events, P80 {mm(summary.get('f80_m'))} → "
        f"{mm(summary.get('p80_m'))} mm, fines {'–' if fines is None else f'{fines:.0f}'} %, "
        f"{'–' if kwh is None else f'{kwh:.3g}'} kWh/t"
    )
    absorbed = summary.get("ore_absorbed_kWh_per_t")
    if absorbed is not None and kwh:
        text += f", absorbed {absorbed:.2g} kWh/t ({100 * absorbed / kwh:.2g} %)"
    bond = summary.get("bond_energy_kWh_per_t")
    if bond is not None:
        text += f" (Bond {bond:.3g} kWh/t at Wi {summary['bond_work_index_kWh_per_t']:.3g})"
    return text


MAX_SPEEDS = 200


def parse_speeds(text: str) -> list[float]:
    """ "0.3:1.3:0.1" (inclusive range) or "0.3,0.8,1.5" → fractions of critical."""
    try:
        if ":" in text:
            a, b, step = (float(v) for v in text.split(":"))
            if not all(math.isfinite(v) for v in (a, b, step)) or step <= 0 or b < a:
                raise ValueError
            n = int(math.floor((b - a) / step + 1e-9)) + 1
            if n > MAX_SPEEDS:
                raise ValueError
            vals = [round(a + k * step, 10) for k in range(n)]
        else:
            vals = [float(v) for v in text.split(",") if v.strip()]
        if (
            not vals
            or len(vals) > MAX_SPEEDS
            or not all(math.isfinite(v) and 0 <= v <= 10 for v in vals)
        ):
            raise ValueError
        return vals
    except ValueError:
        raise ScenarioError(
            "--speeds",
            text,
            "must be start:stop:step or a comma list of "
            f"fractions of critical speed in [0, 10], at most {MAX_SPEEDS} of "
            "them, e.g. 0.3:1.3:0.1",
        ) from None


def _speed_runs(
    scenario: str | None, speeds: list[float], out: Path, quiet: bool, duration: float | None, lock
) -> list[dict]:
    """Every speed's simulation is built (and so checked) before the first one runs;
    then ``out`` is made and ``lock`` (its ``RunLock``, which the caller releases after
    the tables) taken, so that two scans cannot mix their speeds in one folder."""
    from millsim.engine.simulation import Simulation
    from millsim.io.outdir import check_out_dir, check_unlocked, make_out_dir
    from millsim.runner import run_simulation
    from millsim.scenario import Scenario

    check_out_dir(out, "--out")
    check_unlocked(out, "--out")
    path = Path(scenario) if scenario else Path(__file__).parent / "data" / "regimes.toml"
    base = Scenario.from_toml(path)
    if base.mill is None:
        raise ScenarioError("mill", None, f"{path} has no [mill]: a speed scan needs a mill")
    sims = []
    for phi in speeds:
        scn = Scenario.from_dict(base.to_dict())
        scn.mill.speed_fraction, scn.mill.rpm = phi, None
        if duration is not None:
            scn.simulation.duration = duration
        sims.append(Simulation(scn))
    make_out_dir(out, "--out")
    lock.acquire()
    rows = []
    for phi, sim in zip(speeds, sims, strict=True):
        run_dir = out / f"speed_{phi:.3f}"
        print(f"millsim: {100 * phi:.0f} % of critical → {run_dir}", file=sys.stderr)
        bar = None if quiet else RunProgress(f"{100 * phi:.0f} %")
        try:
            s = run_simulation(sim, out=run_dir, progress=bar)
        finally:
            if bar is not None:
                bar.close()
        rows.append({**{k: s[k] for k in SCAN_KEYS}, "dir": str(run_dir)})
    return rows


SCAN_KEYS = (
    "speed_fraction",
    "rpm",
    "power_W",
    "power_W_per_m",
    "torque_Nm",
    "shoulder_angle_deg",
    "toe_angle_deg",
    "fraction_in_flight",
    "regime",
    "energy_balance_error",
)


def _table(rows: list[dict]) -> str:
    head = "| " + " | ".join(SCAN_KEYS) + " |\n|" + "---|" * len(SCAN_KEYS) + "\n"
    body = ""
    for r in rows:
        cells = [
            f"{r[k]:.4g}" if isinstance(r[k], float) else "–" if r[k] is None else str(r[k])
            for k in SCAN_KEYS
        ]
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
    from millsim.io.outdir import RunLock
    from millsim.viz.plot import regimes_figure

    out = Path(args.out or "results/regimes")
    speeds = parse_speeds(args.speeds)
    lock = RunLock(out, "--out")  # (taken by _speed_runs once the folder is made)
    try:
        rows = _speed_runs(args.scenario, speeds, out, args.quiet, args.duration, lock)
        _write_table(rows, out)
        fig = regimes_figure([r["dir"] for r in rows], out / "regimes.png")
    finally:
        lock.release()
    print(_table(rows) + f"\nfigure: {fig}")
    return 0


def _scan(args: argparse.Namespace) -> int:
    from millsim.io.outdir import RunLock
    from millsim.viz.plot import scan_plot

    out = Path(args.out or Path("results") / (Path(args.scenario).stem + "_scan"))
    lock = RunLock(out, "--out")  # (taken by _speed_runs once the folder is made)
    try:
        rows = _speed_runs(
            args.scenario, parse_speeds(args.speeds), out, args.quiet, args.duration, lock
        )
        _write_table(rows, out)
        fig = scan_plot(rows, out / "scan.png")
    finally:
        lock.release()
    print(_table(rows) + f"\ntable: {out / 'scan.csv'}, figure: {fig}")
    return 0


def _load_frames(directory: str):
    """The run in ``directory``, refused in one line unless it has frames."""
    from millsim.io.results import frame_index, load

    res = load(directory)
    frame_index(res, -1)  # (raises when there are none)
    return res


def _check_out_file(out: Path, key: str) -> None:
    """An output file's folder must exist and the path must not be a folder."""
    if out.is_dir():
        raise ScenarioError(key, str(out), "is a folder; give a file name")
    if not out.parent.is_dir():
        raise ScenarioError(key, str(out), f"its folder {out.parent} does not exist")


def _plot(args: argparse.Namespace) -> int:
    from millsim.io.results import frame_index
    from millsim.viz.plot import snapshot

    res = _load_frames(args.dir)
    frame_index(res, args.frame)
    out = Path(args.out or Path(args.dir) / "snapshot.png")
    _check_out_file(out, "--out")
    print(snapshot(args.dir, out, args.frame, args.color))
    return 0


def _animate(args: argparse.Namespace) -> int:
    from millsim.viz.animate import animate

    _load_frames(args.dir)
    if args.out:
        _check_out_file(Path(args.out), "--out")
    out = animate(
        args.dir,
        args.out,
        fps=args.fps,
        stride=args.stride,
        size_px=args.size,
        progress=None if args.quiet else Counter("rendering frames"),
        color_by=args.color,
    )
    print(out)
    return 0


def _export_vtk(args: argparse.Namespace) -> int:
    from millsim.io.outdir import check_out_dir
    from millsim.io.vtk import export

    _load_frames(args.dir)
    check_out_dir(Path(args.out or Path(args.dir) / "vtk"), "--out")
    print(export(args.dir, args.out, None if args.quiet else Counter("writing VTK frames")))
    return 0


def _report(args: argparse.Namespace) -> int:
    from millsim.viz.report import report

    if not (Path(args.dir) / "sweep.parquet").is_file():  # (a sweep's folder has no frames)
        _load_frames(args.dir)
    if args.out:
        _check_out_file(Path(args.out), "--out")
    print(report(args.dir, args.out, animation=not args.no_animation))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from millsim.io.outdir import check_out_dir
    from millsim.sweep import load_sweep, run_sweep

    sweep = load_sweep(args.sweep)
    out = Path(args.out or Path("results") / Path(args.sweep).stem)
    check_out_dir(out, "--out")
    print(
        f"millsim: {len(sweep.cases)} cases over {', '.join(sweep.keys) or 'the base'}"
        f"{' × seeds' if len({c.seed for c in sweep.cases}) > 1 else ''} → {out}",
        file=sys.stderr,
    )
    table = run_sweep(
        sweep, out, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet
    )
    counts = table["status"].value_counts().to_dict()
    print(
        f"done: {', '.join(f'{n} {k}' for k, n in counts.items())}; table: "
        f"{out / 'sweep.parquet'}, {out / 'sweep.csv'}"
    )
    return 0 if set(counts) <= {"ok", "failed"} else 1


def _compare(args: argparse.Namespace) -> int:
    import csv
    import dataclasses

    from millsim.compare import compare, format_table

    rows = compare(args.a, args.b)
    if args.out:
        out = Path(args.out)
        _check_out_file(out, "--out")
        with out.open("w", newline="") as fh:
            wr = csv.DictWriter(
                fh, fieldnames=[f.name for f in dataclasses.fields(rows[0])] if rows else ["name"]
            )
            wr.writeheader()
            wr.writerows(dataclasses.asdict(r) for r in rows)
    print(format_table(rows, args.a, args.b))
    return 0


def _grind(args: argparse.Namespace) -> int:
    import numpy as np

    from millsim.io.outdir import check_out_dir, make_out_dir
    from millsim.pbm.grind import predict, write_tables
    from millsim.pbm.rates import class_history
    from millsim.pbm.spectra import fit_route
    from millsim.viz.grind import grind_figures

    res = _load_frames(args.run)
    if not res.breakage:
        raise ScenarioError("RUN", args.run, "has no breakage events (/breakage): run an ore")
    out = Path(args.out)
    check_out_dir(out, "--out")
    try:
        rates = fit_route(res, args.route, until_s=args.fit_until, from_s=args.fit_from)
    except ValueError as exc:
        raise ScenarioError("RUN", args.run, str(exc)) from None
    times = np.linspace(0.0, 60.0 * args.minutes, 121)
    curve = predict(rates, times)
    t0, t1 = rates.span_s
    run_t, run_m = class_history(res, rates)  # (the run's own, from the window's start)
    measured = {"time_s": run_t - t0, "top": run_m[:, 0]}
    make_out_dir(out, "--out")
    paths = write_tables(rates, curve, out) + grind_figures(rates, curve, out, measured)
    n_ev = int(rates.events.sum())
    what = (
        "events that left their class"
        if rates.route == "events"
        else "stresses that could break a particle"
    )
    print(
        f"fitted on {t1 - t0:.3g} s of {args.run} from {t0:.3g} s by its {rates.route} "
        f"({n_ev} {what}, "
        f"{rates.material}, {len(rates.sizes_m)} classes from {rates.sizes_m[0] * 1e3:.3g} mm)"
    )
    for k in np.unique(np.linspace(0, len(times) - 1, 6).round().astype(int)):
        p80 = curve["p80_m"][k]
        # (the sink holds the fines, everything below the breakage's min_size)
        sink = max(rates.sizes_m[-1], rates.min_size_m) * 1e3
        p80_text = f"{p80 * 1e3:.3g} mm" if np.isfinite(p80) else f"below {sink:.3g} mm"
        print(
            f"  {times[k] / 60.0:6.3g} min: P80 {p80_text}, fines {100 * curve['fines'][k]:.3g} %"
        )
    print("written: " + ", ".join(p.name for p in paths) + f" in {out}")
    warned = list(rates.warnings)
    t_end = float(np.max(res.frames.times))
    if args.fit_until is not None and args.fit_until > t_end + 1e-9:
        warned.insert(0, f"--fit-until {args.fit_until:g} s is past the run's end ({t_end:.3g} s)")
    for w in warned:
        print(f"millsim: warning: {w}", file=sys.stderr)
    return 0


def _seed_list(text: str) -> list[int]:
    try:
        seeds = [int(t) for t in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a comma list of integers, 1,2,3") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"{text!r}: distinct integers ≥ 0")
    return seeds


def _bond(args: argparse.Namespace) -> int:
    from millsim.io.outdir import check_out_dir
    from millsim.sweep.bond import read_ore, run_bond

    read_ore(args.ore)  # (refused before anything runs)
    out = Path(args.out)
    check_out_dir(out, "--out")
    r = run_bond(
        args.ore,
        out,
        screen_m=args.screen,
        duration=args.duration,
        seeds=args.seeds,
        softening=args.softening,
        workers=args.workers,
        feed_slope=args.feed_slope,
        progress=not args.quiet,
        shell_friction=args.shell_friction,
    )
    wi, sd = r["work_index_kWh_per_t"], r["work_index_sd"]
    spread = f" ± {sd:.3g} (sd of {len(r['seeds'])} seeds)" if sd is not None else ""
    if sd is None and r.get("work_index_interval") and wi is not None:
        lo, hi = r["work_index_interval"]
        spread = f" ({lo:.3g}-{hi:.3g} from its rates' intervals; one seed: no spread)"
    if wi is None:
        print(
            f"no Bond work index: {r['undefined']['work_index_kWh_per_t']}; the last "
            f"cycle's Gbp, {r['gbp_g_per_rev']:.3g} g/rev, gives "
            f"{r['work_index_at_last_cycle'] or math.inf:.3g} kWh/t"
        )
    else:
        print(
            f"Bond work index {wi:.3g}{spread} kWh/t at P100 {args.screen * 1e6:.0f} µm: "
            f"Gbp {r['gbp_g_per_rev']:.3g} g/rev, F80 {r['f80_m'] * 1e6:.0f} µm, "
            f"P80 {r['p80_m'] * 1e6:.0f} µm"
        )
    if r["given_work_index_kWh_per_t"] and r["ratio_to_given"] is not None:
        print(
            f"  the ore's own (bond_work_index): {r['given_work_index_kWh_per_t']:.3g} kWh/t, "
            f"ratio {r['ratio_to_given']:.3g}"
        )
    for w in r["warnings"]:
        print(f"millsim: warning: {w}", file=sys.stderr)
    print(f"written: bond.json, bond.csv, cycles.csv, rates.csv and dem/ in {out}")
    return 0


def _speed_run_args(p: argparse.ArgumentParser, speeds: str, out: str) -> None:
    """Options shared by the commands that run one mill at several speeds."""
    p.add_argument(
        "--speeds", default=speeds, help="fractions of critical: start:stop:step or a comma list"
    )
    p.add_argument("--duration", type=_positive_float, help="simulated seconds per speed")
    p.add_argument("--out", help=f"output directory (default {out})")
    p.add_argument("--quiet", action="store_true")


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog="millsim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("run", help="run a scenario file")
    p.add_argument("scenario", nargs="?", help="scenario TOML file")
    p.add_argument("--out", help="output directory (default results/<scenario name>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its checkpoint")
    p.add_argument(
        "--threads",
        type=_positive_int,
        help="threads for the force loop (default: the scenario's, else all cores)",
    )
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
    p.add_argument("--fps", type=_positive_int, default=20)
    p.add_argument("--stride", type=_positive_int, default=1, help="use every n-th frame")
    p.add_argument("--size", type=_positive_int, default=480, help="picture size in pixels")
    p.add_argument("--color", choices=("speed", "material", "size"), default="speed")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_animate)
    p = sub.add_parser("export-vtk", help="ParaView files of a run (one per frame, run.pvd)")
    p.add_argument("dir")
    p.add_argument("--out", help="folder (default DIR/vtk)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_export_vtk)
    p = sub.add_parser("report", help="self-contained report.html of a run or a sweep")
    p.add_argument("dir")
    p.add_argument("--out", help="HTML file (default DIR/report.html)")
    p.add_argument("--no-animation", action="store_true")
    p.set_defaults(func=_report)
    p = sub.add_parser("compare", help="two runs' figures, differences against their errors")
    p.add_argument("a", help="a run folder (or a sweep's cases/<case>)")
    p.add_argument("b", help="another run folder")
    p.add_argument("--out", help="also write the comparison as CSV")
    p.set_defaults(func=_compare)
    p = sub.add_parser(
        "grind", help="a breakage run's rates carried over minutes by a population balance"
    )
    p.add_argument("run", help="the folder of a run with breakage (millsim run --out)")
    p.add_argument(
        "--fit-from",
        type=_nonnegative_float,
        help="fit on the run from S seconds (default: a mill's average_from_s, else 0)",
    )
    p.add_argument("--fit-until", type=_positive_float, help="fit on the run up to S seconds")
    p.add_argument("--minutes", type=_positive_float, default=10.0, help="predict M minutes")
    p.add_argument(
        "--route",
        choices=("events", "spectra"),
        default="events",
        help="rates from the breakage events (default) or from the recorded stresses",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_grind)
    p = sub.add_parser("bond", help="the virtual Bond ball-mill grindability test of an ore")
    p.add_argument("ore", help="a TOML file with the ore's [[materials]] and its breakage law")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--screen", type=_positive_float, default=150e-6, help="the test screen P100 [m]"
    )
    p.add_argument(
        "--duration", type=_positive_float, default=5.0, help="simulated seconds of the mill"
    )
    p.add_argument(
        "--seeds",
        type=_seed_list,
        default=[1, 2, 3, 4],
        help="comma list of replicas (default 1,2,3,4: their spread is the uncertainty)",
    )
    p.add_argument(
        "--softening", type=_positive_float, default=1.0, help="factor on steel's modulus"
    )
    p.add_argument(
        "--feed-slope", type=_positive_float, default=0.5, help="the feed's (x/top)^slope"
    )
    p.add_argument(
        "--shell-friction",
        type=_positive_float,
        default=1.0,
        help="the slice's shell friction (default 1.0, for the end walls' drag a slice "
        "lacks; steel on steel 0.3 lets its charge slip)",
    )
    p.add_argument("--workers", type=_positive_int, help="Dask workers (default: the cores)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_bond)
    p = sub.add_parser("sweep", help="run a parameter study on Dask (local or a cluster)")
    p.add_argument("sweep", help="sweep file (TOML): base scenario, [grid], [[cases]], seeds")
    p.add_argument("--out", help="output folder (default results/<sweep name>)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a Dask scheduler, e.g. tcp://host:8786 (default: a local cluster)",
    )
    p.add_argument(
        "--workers", type=_positive_int, help="workers of the local cluster (default: one per core)"
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_sweep)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, ResultsError) as exc:  # refused: the input or the run folder
        print(f"millsim: error: {exc}", file=sys.stderr)
        return 2
    except MillsimError as exc:
        print(f"millsim: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("\nmillsim: interrupted; results written so far are kept", file=sys.stderr)
        return 130
    except OSError as exc:  # the file system said no (disk full, permissions, ...)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"millsim: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a defect: one line for the user, the traceback on request
        if os.environ.get("MILLSIM_DEBUG"):
            raise
        print(
            f"millsim: internal error: {type(exc).__name__}: {str(exc)[:200]} (a bug: "
            "rerun with MILLSIM_DEBUG=1 for the traceback and report it)",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":
    sys.exit(main())
