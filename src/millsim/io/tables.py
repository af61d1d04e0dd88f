"""The tables of a sweep folder (``sweep.parquet``, ``sweep_stats.parquet``, written by
``millsim.sweep``) read back as pandas DataFrames."""

from __future__ import annotations

from pathlib import Path


def load(directory: str | Path, stem: str = "sweep"):
    """The table of a sweep folder (``DIR/sweep.parquet``) as a pandas DataFrame."""
    import pandas as pd

    from millsim.errors import ResultsError

    path = Path(directory) / f"{stem}.parquet"
    if not path.is_file():
        raise ResultsError(
            f"{directory}: no {stem}.parquet here; give the --out folder of millsim sweep"
        )
    try:
        return pd.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{path}: cannot be read ({str(exc)[:120]})") from None


def load_stats(directory: str | Path):
    """The seeds' aggregate of a sweep folder (``DIR/sweep_stats.parquet``, ``stats``)."""
    return load(directory, "sweep_stats")
