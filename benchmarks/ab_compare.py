"""Throughput of the working tree against a git revision, interleaved in one process.

    python benchmarks/ab_compare.py REV [--n 10000] [--rounds 16] [--threads 1]
                                        [--integrator velocity-verlet] [--mill]

The machine is shared and its speed drifts by up to 2x over tens of seconds, so two
separate benchmark runs cannot resolve a 10 % change.  This script copies
``src/millsim`` of REV (``git archive``) and of the working tree into a temporary
directory as two renamed packages, builds the settled bed of ``bench_engine.py`` with
each, and alternates short timed runs of the two; the median of the paired ratios is
robust to the drift.  Each package compiles its own kernels (a minute or two).
``--mill``: the lab mill of ``bench_mill.py`` at dt ≈ 3e-5 s instead of the bed;
``--scene TOML``: that scenario as ``millsim run`` builds it (its observers and
plug-ins: a breakage scene breaks, settles and grows daughters in both), past its
first 0.3 s, with ``--integrator`` and ``--threads``.
"""

from __future__ import annotations

import argparse
import importlib
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import bench_engine
import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def snapshot(dest: Path, name: str, rev: str | None) -> None:
    """Copy millsim (of ``rev``, or the working tree) to ``dest/name`` with its imports
    renamed (kept if there already: ``--dest`` reuses a copy and its compiled kernels)."""
    if (dest / name).is_dir():
        return
    src = ROOT / "src" / "millsim"
    if rev is not None:
        tmp = Path(tempfile.mkdtemp())
        tar = subprocess.run(
            ["git", "-C", str(ROOT), "archive", rev, "src/millsim"], check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=tar, check=True)
        src = tmp / "src" / "millsim"
    shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
    for p in (dest / name).rglob("*.py"):
        p.write_text(re.sub(r"\bmillsim\b", name, p.read_text()))


def bed(pkg_name: str, n: int, integrator: str, threads: int):
    pkg = importlib.import_module(pkg_name)
    g = dict(vars(bench_engine))
    for k in ("Material", "Particle", "Scenario", "Simulation", "SimulationSettings", "Wall"):
        g[k] = getattr(pkg, k)
    g["ContactSettings"] = importlib.import_module(f"{pkg_name}.scenario").ContactSettings
    make = type(bench_engine.packing)(bench_engine.packing.__code__, g)
    sim = make(n, "velocity-verlet", 1)
    z = np.load(bench_engine.settled_bed(n))
    for k in ("x", "v", "w"):
        getattr(sim.state, k)[:] = z[k]
    settings = getattr(sim, "settings", sim)  # (revisions before the records kept them on sim)
    settings.integrator = integrator
    settings.threads = threads
    sim.advance(200)
    return sim


def mill(pkg_name: str, integrator: str):
    """The lab mill with E = 0.35 GPa (``bench_mill.py``), past its start-up ramp."""
    import bench_mill

    return bench_mill.lab_mill(integrator, bench_mill.SOFT, importlib.import_module(pkg_name))


def scene(pkg_name: str, path: str, integrator: str, threads: int):
    """The scenario at ``path`` built by package ``pkg_name``, past its first 0.3 s."""
    pkg = importlib.import_module(pkg_name)
    scn = pkg.load_scenario(path)
    scn.simulation.integrator = integrator
    sim = pkg.Simulation(scn)
    settings = getattr(sim, "settings", sim)
    settings.threads = threads
    sim.advance(round(0.3 / sim.dt))
    return sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev")
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--rounds", type=int, default=16)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--integrator", default="velocity-verlet")
    ap.add_argument("--mill", action="store_true", help="the lab mill instead of the bed")
    ap.add_argument("--scene", help="a scenario file instead of the bed")
    ap.add_argument(
        "--dest",
        help="keep the two copies here and reuse them (and their compiled kernels) in later "
        "runs: the working tree's copy is then the one of the first run",
    )
    args = ap.parse_args()
    dest = Path(args.dest) if args.dest else Path(tempfile.mkdtemp())
    dest.mkdir(parents=True, exist_ok=True)
    snapshot(dest, "millsim_ref", args.rev)
    snapshot(dest, "millsim_new", None)
    sys.path.insert(0, str(dest))
    if args.scene:
        sims = [
            scene(k, args.scene, args.integrator, args.threads)
            for k in ("millsim_ref", "millsim_new")
        ]
        args.n = sims[0].n_particles
    elif args.mill:
        sims = [mill(k, args.integrator) for k in ("millsim_ref", "millsim_new")]
        args.n = sims[0].n_particles
    else:
        sims = [
            bed(k, args.n, args.integrator, args.threads) for k in ("millsim_ref", "millsim_new")
        ]
    steps = max(20, round(3e6 / args.n))
    rates: list[list[float]] = [[], []]
    for r in range(args.rounds):
        # the two take turns going first (ABBA): whatever favours the first of a pair
        # (a cache warmed, a clock raised) then falls on each alike
        for s in (0, 1) if r % 2 == 0 else (1, 0):
            t = time.perf_counter()
            sims[s].advance(steps)
            rates[s].append(args.n * steps / (time.perf_counter() - t))
    ratios = [b / a for a, b in zip(*rates, strict=True)]
    for name, r in zip((args.rev, "working tree"), rates, strict=True):
        print(
            f"{name}: median {statistics.median(r) / 1e6:.2f} M, best {max(r) / 1e6:.2f} M "
            "particle-steps/s"
            + (
                f"; {args.n / sims[0].dt / statistics.median(r):.3f} wall s per simulated s"
                if args.mill or args.scene
                else ""
            )
        )
    print(
        f"working tree / {args.rev}: median ratio {statistics.median(ratios):.3f} "
        f"(range {min(ratios):.2f}-{max(ratios):.2f}); "
        f"{args.scene or ('lab mill' if args.mill else 'bed')}, "
        f"N = {args.n}, {args.integrator}, "
        f"{args.threads} thread(s)"
    )


if __name__ == "__main__":
    main()
