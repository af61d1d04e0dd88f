"""A sweep on Dask against the same cases run one after another (issue 20).

    python benchmarks/bench_sweep.py [--cases 8] [--duration 1.0] [--repeats 3]

The lab mill (examples/lab_mill.toml) at ``--cases`` speeds from 50 to 95 % of
critical, ``--duration`` s of rotation each, its settled charge cached before any
timing.  Alternating, ``--repeats`` times: the cases one after another in this process
(``Simulation.run`` into a folder each, one thread: the baseline), ``millsim sweep``
on a LocalCluster of 1 and of 2 workers, and a sweep of one case on 1 worker (the
command as a user calls it: process and cluster start, table and figures
included).  Prints the medians, the ratios to the baseline, the sweep's fixed cost
(the one-case sweep less one case) and its cost per further case.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import tomli_w

from millsim.runner import run_simulation

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from millsim import Scenario, Simulation

    work = Path(tempfile.mkdtemp(prefix="bench_sweep-"))
    os.environ.setdefault("MILLSIM_CACHE", str(work / "cache"))
    speeds = [round(0.5 + 0.45 * k / max(args.cases - 1, 1), 4) for k in range(args.cases)]
    sweep = {
        "base": str(ROOT / "examples" / "lab_mill.toml"),
        "set": {"simulation.duration": args.duration, "output.frame_interval": 0.05},
        "grid": {"mill.speed_fraction": speeds},
    }
    path = work / "sweep.toml"
    path.write_text(tomli_w.dumps(sweep))
    with open(ROOT / "examples" / "lab_mill.toml", "rb") as fh:
        base = tomllib.load(fh)
    Simulation(Scenario.from_dict(base))  # settles the charge into the cache, untimed

    def serial() -> float:
        t0 = time.perf_counter()
        for k, phi in enumerate(speeds):
            d = {
                **base,
                "simulation": {**base["simulation"], "duration": args.duration, "threads": 1},
                "mill": {**base["mill"], "speed_fraction": phi},
                "output": {"frame_interval": 0.05},
            }
            run_simulation(Simulation(Scenario.from_dict(d)), out=work / f"serial-{k}")
        return time.perf_counter() - t0

    one_case = work / "one_case.toml"
    one_case.write_text(tomli_w.dumps({**sweep, "grid": {"mill.speed_fraction": speeds[:1]}}))

    def swept(n: int, sweep_file: Path = path) -> float:
        out = work / f"sweep-{n}"
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "millsim.cli",
                "sweep",
                str(sweep_file),
                "--out",
                str(out),
                "--workers",
                str(n),
                "--quiet",
            ],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        return time.perf_counter() - t0

    times: dict[str, list[float]] = {
        "one after another": [],
        "sweep, 1 worker": [],
        "sweep, 2 workers": [],
        "sweep of 1 case, 1 worker": [],
    }
    for _ in range(args.repeats):
        times["one after another"].append(serial())
        times["sweep, 1 worker"].append(swept(1))
        times["sweep, 2 workers"].append(swept(2))
        times["sweep of 1 case, 1 worker"].append(swept(1, one_case))
    med = {k: statistics.median(v) for k, v in times.items()}
    base_t = med["one after another"]
    print(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
        f"{args.cases} cases of {args.duration} s (lab mill), {args.repeats} repeats\n"
    )
    print("| how | wall s (median) | min–max | vs one after another |")
    print("|---|---|---|---|")
    for name, ts in times.items():
        print(
            f"| {name} | {med[name]:.2f} | {min(ts):.2f}–{max(ts):.2f} | "
            f"{base_t / med[name]:.2f}× |"
        )
    per_case = base_t / args.cases
    fixed = med["sweep of 1 case, 1 worker"] - per_case
    extra = (med["sweep, 1 worker"] - med["sweep of 1 case, 1 worker"]) / (
        args.cases - 1
    ) - per_case
    print(
        f"\none case alone: {per_case:.2f} s; the sweep's fixed cost (process and cluster "
        f"start, kernels loaded in the worker, table and figures): {fixed:.2f} s; its cost "
        f"per further case: {extra:+.3f} s"
    )
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
