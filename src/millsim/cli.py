"""Command line: ``millsim run SCENARIO.toml [--out DIR]``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from millsim.errors import MillsimError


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

    scn = Scenario.from_toml(args.scenario)
    out = Path(args.out) if args.out else Path("results") / Path(args.scenario).stem
    sim = Simulation(scn)
    print(f"millsim: {sim.n_particles} particles, dt = {sim.dt:.3g} s "
          f"({sim.integrator}), writing to {out}", file=sys.stderr)  # fmt: skip
    bar = ProgressBar() if not args.quiet else None
    try:
        summary = sim.run(out=out, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    print(f"done: {summary['steps']} steps in {summary['wall_time_s']:.2f} s, "
          f"{summary['particle_steps_per_s']:.3g} particle-steps/s, "
          f"mean iterations {summary['mean_iterations']:.2f}; results in {out}")  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="millsim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run a scenario file")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--out", help="output directory (default results/<scenario name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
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
