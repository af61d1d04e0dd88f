"""Running a sweep on Dask distributed: one task per case, the table at the end.

Each case runs ``Simulation.run`` into a folder of its own, ``DIR/cases/<id>.part-*``,
moved to ``DIR/cases/<id>`` when it ends (a rename: a case folder is complete or
absent, whatever is killed when). A case whose folder exists is not run again; a case
that fails (bad parameters, a blow-up) is complete too, with ``status = "failed"``
and its error; an error of the cluster itself (a worker lost more often than Dask
retries) is recorded in the table and the case is run again next time. Cases whose
mill charges settle alike settle once, in a task of their own, before them.
"""

from __future__ import annotations

import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Any

from millsim.errors import MillsimError, ScenarioError
from millsim.io.jsonfile import read_json, write_json
from millsim.io.outdir import RunLock, check_out_dir, check_unlocked, make_out_dir
from millsim.progress import Counter
from millsim.sweep.spec import Case, Sweep, load_sweep

DONE = ("ok", "failed")
# Summary entries that are not metrics of the run (or are kept under another name).
_NOT_METRICS = {"status", "error", "warnings", "undefined", "settled_charge"}


def case_dir(out: Path, case: Case) -> Path:
    return out / "cases" / case.id


def completed(out: Path, case: Case) -> dict | None:
    """The summary of a case that has run to its end (ok or failed), else None."""
    try:
        s = read_json(case_dir(out, case) / "summary.json")
    except (OSError, ValueError):
        return None
    return s if isinstance(s, dict) and s.get("status") in DONE else None


def settle_task(scenario: dict, cache: str | None) -> dict:
    """Settle the charge of a mill scenario into the cache (a Dask task): {"path"}, or
    {"error"} with the refusal when the charge cannot be made (it does not fit, say),
    which fails the cases of that charge as ``millsim run`` refuses them: not an error
    of the cluster, so they are not run again."""
    if cache:
        os.environ["MILLSIM_CACHE"] = cache
    from millsim.mill.settling import MillRun
    from millsim.scenario import Scenario

    try:
        return {"path": MillRun.from_scenario(Scenario.from_dict(scenario)).charge.path}
    except MillsimError as exc:
        return {"error": str(exc)}


def case_task(case: Case, out: str, cache: str | None, settled: dict | None = None) -> dict:
    """Run one case into ``out/cases/<id>`` (a Dask task after its charge's settling,
    ``settled``: a charge that could not be made fails the case with its reason).
    Returns {case, status, error, wall_time_s}."""
    if cache:
        os.environ["MILLSIM_CACHE"] = cache
    from millsim.engine.simulation import Simulation
    from millsim.runner import run_simulation
    from millsim.scenario import Scenario

    final = case_dir(Path(out), case)
    part = final.with_name(f"{final.name}.part-{uuid.uuid4().hex[:8]}")
    part.mkdir(parents=True)
    (part / "worker.pid").write_text(f"{os.getpid()}\n")
    t0 = time.perf_counter()
    try:
        if settled is not None and settled.get("error"):
            raise ScenarioError("charge", None, settled["error"])
        scn = Scenario.from_dict(case.scenario)
        scn.simulation.threads = 1  # one single-threaded worker per core
        summary = run_simulation(Simulation(scn), out=part)
    except MillsimError as exc:
        try:
            summary = read_json(part / "summary.json")  # written by a run that failed
        except (OSError, ValueError):
            summary = {
                "status": "failed",
                "error": str(exc),
                "wall_time_s": time.perf_counter() - t0,
            }
            write_json(part / "summary.json", summary)
    (part / "worker.pid").unlink()
    try:
        part.rename(final)
    except OSError:  # a run of the same case finished first (a worker thought lost)
        shutil.rmtree(part, ignore_errors=True)
    return {
        "case": case.id,
        "status": summary.get("status"),
        "error": summary.get("error"),
        "wall_time_s": summary.get("wall_time_s"),
    }


def _settle_groups(cases: list[Case]) -> dict[str, tuple[dict, list[Case]]]:
    """Cases of mills with a charge, by the key of their settled charge."""
    from millsim.mill.settling import settle_key
    from millsim.scenario import Scenario

    groups: dict[str, tuple[dict, list[Case]]] = {}
    for c in cases:
        scn = Scenario.from_dict(c.scenario)
        if scn.mill is not None and scn.charge:
            groups.setdefault(settle_key(scn), (c.scenario, []))[1].append(c)
    return groups


def make_client(scheduler: str | None, workers: int | None):
    """A Dask client: of the cluster at ``scheduler``, or of a LocalCluster on loopback
    with ``workers`` single-threaded worker processes (default: one per core)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        check_scheduler(scheduler)
        try:
            return Client(scheduler, timeout=10), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise ScenarioError(
                "--scheduler", scheduler, f"no Dask scheduler answers there ({exc})"
            ) from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=50,
        env={"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"},
    )
    return Client(cluster), cluster


SCHEMES = ("tcp", "tls")


def check_scheduler(address: str) -> None:
    """Refuse, in one line and at once, a scheduler address that is not ``tcp://HOST:PORT``
    (or ``tls://``, or ``HOST:PORT``) or where nothing accepts a connection (3 s at
    most); Dask's own client would wait its whole timeout first."""
    import socket

    from distributed.comm import parse_address, parse_host_port

    try:
        scheme, where = parse_address(address)
        host, port = parse_host_port(where)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(
            "--scheduler", address, f"is not a scheduler's address ({exc}); give tcp://HOST:PORT"
        ) from None
    if scheme not in SCHEMES or not host or not 0 < int(port) < 65536:
        raise ScenarioError(
            "--scheduler", address, "is not a scheduler's address; give tcp://HOST:PORT (or tls://)"
        )
    try:
        socket.create_connection((host, int(port)), timeout=3).close()
    except OSError as exc:
        why = exc.strerror or exc
        raise ScenarioError(
            "--scheduler", address, f"no Dask scheduler answers there ({why})"
        ) from None


def check_workers(workers: int | None, scheduler: str | None) -> int | None:
    """``--workers``: for the local cluster only, at most one per core (more is capped,
    with a warning on stderr, as ``--threads`` is).  Returns the count to start."""
    import sys

    if workers is None:
        return None
    if workers < 1:
        raise ScenarioError("--workers", workers, "must be an integer ≥ 1")
    if scheduler:
        raise ScenarioError(
            "--workers", workers, "sets the local cluster's workers; a --scheduler's has its own"
        )
    cores = os.cpu_count() or 1
    if workers > cores:
        print(
            f"millsim: warning: --workers = {workers} is more than the {cores} cores of "
            f"this machine; starting {cores}",
            file=sys.stderr,
        )
        return cores
    return workers


def run_sweep(
    sweep: Sweep | str | Path,
    out: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    cache: str | None = None,
    figures: bool = True,
):
    """Run every case of ``sweep`` not yet complete in ``out``, then write
    ``out/sweep.parquet`` and ``out/sweep.csv`` (and, for mills, ``power.png``,
    ``angles.png`` and ``regimes.png``: ``viz.sweep``); returns the table (pandas).
    The scheduler's address and ``workers`` are checked, and the cluster reached,
    before anything is written; ``out`` is locked while the sweep runs."""
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    out = Path(out)
    check_out_dir(out, "--out")
    check_unlocked(out, "--out")
    workers = check_workers(workers, scheduler)
    cache = cache or os.environ.get("MILLSIM_CACHE")
    todo = [c for c in sweep.cases if completed(out, c) is None]
    # the cluster is reached before anything is written: a wrong address leaves no folder
    client, cluster = make_client(scheduler, workers) if todo else (None, None)
    try:
        make_out_dir(out / "cases", "--out")
        with RunLock(out, "--out"):  # (one sweep at a time in a folder)
            if sweep.path is not None:
                shutil.copyfile(sweep.path, out / "sweep.toml")
            table = _run_cases(sweep, out, todo, client, cache, progress)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    if figures and "power_W_per_m" in table and (table["status"] == "ok").any():
        from millsim.viz.sweep import sweep_figures

        sweep_figures(table, out)
    return table


def _run_cases(
    sweep: Sweep, out: Path, todo: list[Case], client, cache: str | None, progress: bool
):
    """Submit ``todo`` (each after its charge's settling), follow them, write the table."""
    from dask.distributed import as_completed

    errors: dict[str, str] = {}
    if todo:
        total, done = len(sweep.cases), len(sweep.cases) - len(todo)
        bar = Counter("cases") if progress else None
        if bar is not None:
            bar(done, total)
        try:
            groups = _settle_groups(todo)
            settled = {
                key: client.submit(settle_task, scn, cache, key=f"settle-{key}", pure=False)
                for key, (scn, _) in groups.items()
            }
            group_of = {c.id: k for k, (_, cs) in groups.items() for c in cs}
            futures = {}
            for c in todo:
                dep = settled.get(group_of.get(c.id))
                futures[client.submit(case_task, c, str(out), cache, dep, key=c.id, pure=False)] = c
            for fut in as_completed(futures):
                c = futures[fut]
                try:
                    fut.result()
                except Exception as exc:  # noqa: BLE001 - the cluster's error, kept in the table
                    errors[c.id] = f"{type(exc).__name__}: {exc}"[:500]
                done += 1
                if bar is not None:
                    bar(done, total)
        except KeyboardInterrupt:  # the table of what is complete, then stop
            _write_table(collect(sweep, out, errors), out)
            raise
        finally:
            if bar is not None:
                bar.close()
    table = collect(sweep, out, errors)
    _write_table(table, out)
    _write_table(stats(sweep, table), out, "sweep_stats")
    return table


# columns of the table that are not metrics to aggregate over seeds
_BOOKKEEPING = {"case", "index", "seed", "status", "error"}


def stats(sweep: Sweep, table):
    """The table aggregated over seeds: one row per case without its seed (its varied
    keys), ``n_seeds`` (the seeds that ran to ok), and for each numeric metric
    ``<metric>_mean``, ``<metric>_sd`` and ``<metric>_ci95`` (the half-width of the 95 %
    interval of the mean, Student t over the seeds; ``stats.over_replicas``)."""
    import json

    import pandas as pd

    from millsim.stats import over_replicas

    ok = table[table["status"] == "ok"]
    metrics = [
        c
        for c in table.columns
        if c not in _BOOKKEEPING
        and c not in sweep.keys
        and pd.api.types.is_numeric_dtype(table[c])
        and not pd.api.types.is_bool_dtype(table[c])
    ]
    keys = [k for k in sweep.keys if k != "simulation.seed"]  # (a grid of seeds: replicas)
    groups: dict[str, tuple[dict, list[int]]] = {}
    for c in sweep.cases:
        params = {k: c.params.get(k) for k in keys}
        key = json.dumps(params, sort_keys=True, default=str)
        groups.setdefault(key, (params, []))[1].append(c.index)
    rows = []
    for params, indices in groups.values():
        sel = ok[ok["index"].isin(indices)]
        row: dict[str, Any] = {**params, "n_cases": len(indices), "n_seeds": len(sel)}
        for m in metrics:
            r = over_replicas(sel[m].tolist())
            row.update({f"{m}_mean": r.mean, f"{m}_sd": r.sd, f"{m}_ci95": r.ci95})
        rows.append(row)
    return pd.DataFrame(rows)


def collect(sweep: Sweep, out: Path, errors: dict[str, str] | None = None):
    """The table of a sweep from its case folders: one row per case."""
    import pandas as pd

    rows = []
    for c in sweep.cases:
        s = completed(out, c) or {}
        row: dict[str, Any] = {"case": c.id, "index": c.index}
        row.update({k: c.params.get(k) for k in sweep.keys})
        row["seed"] = c.seed
        row["status"] = s.get("status", "error" if errors and c.id in errors else "missing")
        row["error"] = s.get("error") if s else (errors or {}).get(c.id)
        row["wall_time_s"] = s.get("wall_time_s")
        for k, v in s.items():
            if (
                k not in _NOT_METRICS
                and k not in row
                and (v is None or isinstance(v, int | float | str | bool))
            ):
                row[k] = v
        rows.append(row)
    return pd.DataFrame(rows)


def _write_table(table, out: Path, stem: str = "sweep") -> None:
    for name, write in (
        (f"{stem}.parquet", lambda p: table.to_parquet(p, index=False)),
        (f"{stem}.csv", lambda p: table.to_csv(p, index=False)),
    ):
        tmp = out / f".{name}.part"
        write(tmp)
        os.replace(tmp, out / name)
