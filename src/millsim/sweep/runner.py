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
from millsim.io.outdir import check_out_dir, make_out_dir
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


def settle_task(scenario: dict, cache: str | None) -> str:
    """Settle the charge of a mill scenario into the cache (a Dask task); its path."""
    if cache:
        os.environ["MILLSIM_CACHE"] = cache
    from millsim.mill.settling import MillRun
    from millsim.scenario import Scenario

    return MillRun.from_scenario(Scenario.from_dict(scenario)).charge.path


def case_task(case: Case, out: str, cache: str | None, settled: str | None = None) -> dict:
    """Run one case into ``out/cases/<id>`` (a Dask task; ``settled`` only orders it
    after its charge's settling).  Returns {case, status, error, wall_time_s}."""
    if cache:
        os.environ["MILLSIM_CACHE"] = cache
    from millsim.engine.simulation import Simulation
    from millsim.scenario import Scenario

    final = case_dir(Path(out), case)
    part = final.with_name(f"{final.name}.part-{uuid.uuid4().hex[:8]}")
    part.mkdir(parents=True)
    (part / "worker.pid").write_text(f"{os.getpid()}\n")
    t0 = time.perf_counter()
    try:
        scn = Scenario.from_dict(case.scenario)
        scn.simulation.threads = 1  # one single-threaded worker per core
        summary = Simulation(scn).run(out=part)
    except MillsimError as exc:
        try:
            summary = read_json(part / "summary.json")  # written by a run that failed
        except (OSError, ValueError):
            summary = {"status": "failed", "error": str(exc),
                       "wall_time_s": time.perf_counter() - t0}  # fmt: skip
            write_json(part / "summary.json", summary)
    (part / "worker.pid").unlink()
    try:
        part.rename(final)
    except OSError:  # a run of the same case finished first (a worker thought lost)
        shutil.rmtree(part, ignore_errors=True)
    return {"case": case.id, "status": summary.get("status"), "error": summary.get("error"),
            "wall_time_s": summary.get("wall_time_s")}  # fmt: skip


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
        try:
            return Client(scheduler, timeout=10), None
        except (OSError, TimeoutError) as exc:
            raise ScenarioError("--scheduler", scheduler, f"no Dask scheduler answers there "
                                                          f"({exc})") from None  # fmt: skip
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=50,
                           env={"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})  # fmt: skip
    return Client(cluster), cluster


def run_sweep(sweep: Sweep | str | Path, out: str | Path, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True, cache: str | None = None,
              figures: bool = True):
    """Run every case of ``sweep`` not yet complete in ``out``, then write
    ``out/sweep.parquet`` and ``out/sweep.csv`` (and, for mills, ``power.png``,
    ``angles.png`` and ``regimes.png``: ``viz.sweep``); returns the table (pandas)."""
    from dask.distributed import as_completed

    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    out = Path(out)
    check_out_dir(out, "--out")
    if workers is not None and workers < 1:
        raise ScenarioError("--workers", workers, "must be an integer ≥ 1")
    cache = cache or os.environ.get("MILLSIM_CACHE")
    todo = [c for c in sweep.cases if completed(out, c) is None]
    make_out_dir(out / "cases", "--out")
    if sweep.path is not None:
        shutil.copyfile(sweep.path, out / "sweep.toml")
    errors: dict[str, str] = {}
    if todo:
        client, cluster = make_client(scheduler, workers)
        total, done = len(sweep.cases), len(sweep.cases) - len(todo)
        bar = Counter("cases") if progress else None
        if bar is not None:
            bar(done, total)
        try:
            groups = _settle_groups(todo)
            settled = {key: client.submit(settle_task, scn, cache, key=f"settle-{key}",
                                          pure=False) for key, (scn, _) in groups.items()}
            group_of = {c.id: k for k, (_, cs) in groups.items() for c in cs}
            futures = {}
            for c in todo:
                dep = settled.get(group_of.get(c.id))
                futures[client.submit(case_task, c, str(out), cache, dep, key=c.id,
                                      pure=False)] = c  # fmt: skip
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
            client.close()
            if cluster is not None:
                cluster.close()
    table = collect(sweep, out, errors)
    _write_table(table, out)
    if figures and "power_W_per_m" in table and (table["status"] == "ok").any():
        from millsim.viz.sweep import sweep_figures

        sweep_figures(table, out)
    return table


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
            if k not in _NOT_METRICS and k not in row and (v is None or isinstance(
                    v, int | float | str | bool)):  # fmt: skip
                row[k] = v
        rows.append(row)
    return pd.DataFrame(rows)


def _write_table(table, out: Path) -> None:
    for name, write in (("sweep.parquet", lambda p: table.to_parquet(p, index=False)),
                        ("sweep.csv", lambda p: table.to_csv(p, index=False))):  # fmt: skip
        tmp = out / f".{name}.part"
        write(tmp)
        os.replace(tmp, out / name)


def load(directory: str | Path):
    """The table of a sweep folder (``DIR/sweep.parquet``) as a pandas DataFrame."""
    import pandas as pd

    from millsim.errors import ResultsError

    path = Path(directory) / "sweep.parquet"
    if not path.is_file():
        raise ResultsError(f"{directory}: no sweep.parquet here; give the --out folder of "
                           "millsim sweep")  # fmt: skip
    try:
        return pd.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{path}: cannot be read ({str(exc)[:120]})") from None


