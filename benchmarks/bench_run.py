"""A user's run against the time loop alone, on the same scene (issue 21).

    python benchmarks/bench_run.py [--repeats 5]

For each scene and output setting: ``millsim run SCENE --threads 1 --quiet`` as a
user types it (a new process: its total wall time, and the run's own
``wall_time_s`` from summary.json: output, observers and checkpoints included, the
process start not), against ``Simulation.advance`` of the same number of steps in one
call on the same scene (this process, one thread, kernels warm, charge settled),
timed just before and just after each round's runs.  Overhead: the median over the
rounds of run / advance − 1 (the machine's speed drifts between rounds).  Scenes:
the lab-mill example (157 balls, 2 s) and the 150-ball mill of issue 21 (D = 0.5 m,
8 lifters 40 × 40 mm, 75 % of critical, E = 0.5 GPa, dt = 3e-5 s, velocity Verlet,
3 s), each at its default output and with a frame every 10 ms.  Alternating, medians
of ``--repeats``.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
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


def scenes() -> dict[str, dict]:
    with open(ROOT / "examples" / "lab_mill.toml", "rb") as fh:
        lab = tomllib.load(fh)
    mill150 = {
        "simulation": {"duration": 3.0, "dt": 3e-5, "integrator": "velocity-verlet"},
        "materials": [
            {
                "name": "steel",
                "density": 7800.0,
                "youngs_modulus": 5e8,
                "poisson_ratio": 0.3,
                "restitution": 0.5,
                "sliding_friction": 0.3,
                "rolling_friction": 5e-4,
            }
        ],
        "mill": {
            "diameter": 0.5,
            "material": "steel",
            "speed_fraction": 0.75,
            "lifters": {"count": 8, "height": 0.04, "width": 0.04},
        },
        "charge": [{"material": "steel", "count": 150, "diameters": [0.02]}],
        "output": {"frame_interval": 0.05},
    }
    out = {}
    for name, d in (("lab mill", lab), ("150-ball mill", mill150)):
        out[f"{name}, default output"] = d
        fast = copy.deepcopy(d)
        fast.setdefault("output", {})["frame_interval"] = 0.01
        out[f"{name}, frames every 10 ms"] = fast
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--baseline",
        metavar="SRC",
        help="also run `millsim run` of another checkout's src/ (PYTHONPATH) in "
        "the same loop, against the same advance (the kernels must be alike)",
    )
    args = ap.parse_args()
    from millsim import Scenario, Simulation

    work = Path(tempfile.mkdtemp(prefix="bench_run-"))
    os.environ.setdefault("MILLSIM_CACHE", str(work / "cache"))
    cases = scenes()
    paths = {}
    for k, (name, d) in enumerate(cases.items()):
        paths[name] = work / f"scene{k}.toml"
        paths[name].write_text(tomli_w.dumps(d))
        run_simulation(
            Simulation(Scenario.from_dict(d)), out=work / "warm"
        )  # settle, compile: untimed
    codes = {"": None} if not args.baseline else {"": None, " (baseline)": args.baseline}
    if args.baseline:  # warm the baseline's kernel cache too
        for name in cases:
            _cli(paths[name], work / "out", args.baseline)
    rows = {
        name: {k: [] for k in ("advance", *(f"{w}{c}" for c in codes for w in ("run", "process")))}
        for name in cases
    }
    for _ in range(args.repeats):
        for name, d in cases.items():
            out = work / "out"
            before = _advance(d, None)
            for tag, src in codes.items():
                t0 = time.perf_counter()
                _cli(paths[name], out, src)
                rows[name][f"process{tag}"].append(time.perf_counter() - t0)
                summary = json.loads((out / "summary.json").read_text())
                rows[name][f"run{tag}"].append(summary["wall_time_s"])
            # the loop alone, timed just before and just after the runs of this round
            rows[name]["advance"].append(0.5 * (before + _advance(d, summary["steps"])))
    print(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
        f"medians of {args.repeats}\n"
    )
    print("| scene | frames | code | advance [s] | run [s] | overhead | process [s] |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        adv = statistics.median(r["advance"])
        scene, output = name.split(", ")
        for tag in codes:
            run, proc = (statistics.median(r[f"{k}{tag}"]) for k in ("run", "process"))
            # the overhead: the median of each round's run / advance (the machine's speed
            # drifts between rounds; within one it is about the same for both)
            ratio = statistics.median(
                a / b for a, b in zip(r[f"run{tag}"], r["advance"], strict=True)
            )
            print(
                f"| {scene} | {output} | {tag.strip(' ()') or 'this'} | {adv:.3f} | "
                f"{run:.3f} | {100 * (ratio - 1):+.1f} % | {proc:.2f} |"
            )


_STEPS: dict[int, int] = {}


def _advance(d: dict, steps: int | None) -> float:
    """Wall seconds of ``Simulation.advance`` of the run's steps in one call (one thread,
    warm); ``steps`` None: the number of the scene's last run."""
    from millsim import Scenario, Simulation

    key = id(d)
    if steps is not None:
        _STEPS[key] = steps
    scn = Scenario.from_dict(d)
    scn.simulation.threads = 1
    sim = Simulation(scn)
    sim.advance(0)
    n = _STEPS.get(key) or round(scn.simulation.duration / sim.dt)
    t0 = time.perf_counter()
    sim.advance(n)
    return time.perf_counter() - t0


def _cli(scene: Path, out: Path, src: str | None) -> None:
    """``millsim run SCENE --out OUT --threads 1 --quiet`` (of ``src`` if given)."""
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = src
    subprocess.run(
        [
            sys.executable,
            "-m",
            "millsim.cli",
            "run",
            str(scene),
            "--out",
            str(out),
            "--threads",
            "1",
            "--quiet",
        ],
        check=True,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


if __name__ == "__main__":
    main()
