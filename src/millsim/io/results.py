"""Reading a run directory: ``load(DIR)`` → ``Results``.

    res = millsim.results.load("results/two_balls")   # (millsim run examples/two_balls.toml)
    res.summary["dt"]; res.series["time"]; res.frames[-1].positions

Frames carry particle ids, so runs whose particles appear and disappear read the
same way.  A file cut short by a kill is read up to its last complete frame.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from millsim.errors import ResultsError
from millsim.io.hdf5 import FORMAT, open_error_reason
from millsim.io.jsonfile import read_json


@dataclass(frozen=True)
class Frame:
    """One saved frame; arrays have one row per particle present."""

    time: float  # s
    ids: np.ndarray  # (n,) int64
    positions: np.ndarray  # (n, 2) m
    velocities: np.ndarray  # (n, 2) m/s
    spins: np.ndarray  # (n,) rad/s
    angles: np.ndarray  # (n,) rad
    radii: np.ndarray  # (n,) m
    materials: np.ndarray  # (n,) material names
    wall_angles: np.ndarray  # (W,) rad
    damage: np.ndarray | None = None  # (n,) accumulated compression energy [J]
    masses: np.ndarray | None = None  # (n,) kg

    def mass_and_damage(self, densities: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """(mass [kg], damage per unit mass [J/kg]) of each particle: the frame's masses,
        else ρ 4/3 π r³ with ``densities`` by material name (NaN for a name not in it);
        damage 0 where there is none or no mass."""
        if self.masses is not None:
            mass = np.asarray(self.masses, float)
        else:
            rho = np.array([densities.get(m, np.nan) for m in self.materials], float)
            mass = rho * 4.0 / 3.0 * np.pi * self.radii**3
        energy = self.damage if self.damage is not None else np.zeros(len(self.ids))
        with np.errstate(divide="ignore", invalid="ignore"):
            return mass, np.where(mass > 0, energy / mass, 0.0)


class Frames(Sequence):
    """Lazy sequence of frames read from ``results.h5``."""

    def __init__(self, path: Path, material_names: list[str]):
        self.path = path
        self.names = np.asarray(material_names, dtype=object)
        with _open(path) as f:
            fr = f["frames"]
            offset = fr["offset"][:]
            n = min(len(fr["time"]), len(offset) - 1, len(fr["wall_angle"]))
            rows = min(len(fr[k]) for k in ("id", "position", "velocity", "spin", "radius"))
            while n > 0 and offset[n] > rows:  # drop a frame cut short by a kill
                n -= 1
            self.times = fr["time"][:n]
            self._offset = offset[: n + 1]
            self.sizes = np.diff(self._offset)  # (F,) particles in each frame

    def __len__(self) -> int:
        return len(self.times)

    def __getitem__(self, k):  # type: ignore[override]
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        if k < 0:
            k += len(self)
        if not 0 <= k < len(self):
            raise IndexError(k)
        a, b = int(self._offset[k]), int(self._offset[k + 1])
        with _open(self.path) as f:
            fr = f["frames"]
            return Frame(
                time=float(self.times[k]),
                ids=fr["id"][a:b],
                positions=fr["position"][a:b],
                velocities=fr["velocity"][a:b],
                spins=fr["spin"][a:b],
                angles=fr["angle"][a:b],
                radii=fr["radius"][a:b],
                materials=self.names[fr["material"][a:b]],
                wall_angles=fr["wall_angle"][k],
                damage=fr["damage"][a:b] if "damage" in fr else np.zeros(b - a),
                masses=fr["mass"][a:b] if "mass" in fr else None,
            )

    def __iter__(self) -> Iterator[Frame]:
        for k in range(len(self)):
            yield self[k]


@dataclass
class Results:
    """A run directory: ``summary`` (dict), ``series`` (dict of arrays), ``frames``."""

    path: Path
    summary: dict
    series: dict[str, np.ndarray]
    frames: Frames
    material_names: list[str]
    walls: dict[str, np.ndarray]
    scenario: dict
    collisions: dict[str, np.ndarray]
    wear: dict[str, np.ndarray]
    mill: dict
    # with breakable materials: one row per event (parent_id, time, …; daughter_ids
    # from daughter_start), fines_kg_per_material (docs/file_formats.md)
    breakage: dict[str, np.ndarray] = field(default_factory=dict)

    def series_frame(self):
        """The time series as a pandas DataFrame indexed by time [s], one column per
        observed quantity (the names of ``series``)."""
        import pandas as pd

        frame = pd.DataFrame(
            {k: v for k, v in self.series.items() if k != "time"},
            index=pd.Index(self.series.get("time", []), name="time"),
        )
        return frame

    def wall_vertices(self, frame: Frame, wall: int) -> np.ndarray:
        """(V, 2) vertices [m] of wall ``wall`` at the frame's time (closed polygon)."""
        sel = self.walls["seg_wall"] == wall
        local = self.walls["seg_local"][sel][:, :2]
        phi = float(frame.wall_angles[wall])
        rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        return self.walls["center"][wall] + local @ rot.T


class _open:
    """``h5py.File(path, "r")`` whose failures (garbage, truncation, a lock held by a run
    still writing, a missing group) become one ``ResultsError`` line."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self) -> h5py.File:
        try:
            self.f = h5py.File(self.path, "r")
        except OSError as exc:
            raise ResultsError(f"{self.path}: {open_error_reason(exc)}") from None
        return self.f

    def __exit__(self, kind, exc, tb) -> None:
        self.f.close()
        if isinstance(exc, KeyError | OSError | ValueError | TypeError) and not isinstance(
            exc, ResultsError
        ):
            raise ResultsError(
                f"{self.path}: incomplete or damaged results file "
                f"({str(exc)[:120]}); rerun the scenario"
            ) from None


def load(directory: str | Path) -> Results:
    """Read ``summary.json`` and ``results.h5`` of a run directory.  A folder that is
    not a run, a damaged or foreign file, or one still locked by a running writer
    raises ``ResultsError`` with one line saying which file and why."""
    d = Path(directory)
    if not d.is_dir():
        raise ResultsError(f"{d}: not a folder; give the --out folder of a run")
    if not (d / "results.h5").is_file():
        raise ResultsError(f"{d}: no results.h5 here; give the --out directory of a run")
    summary_path = d / "summary.json"
    summary: dict = {}
    if summary_path.exists():
        try:
            summary = read_json(summary_path)
        except (ValueError, OSError) as exc:
            raise ResultsError(
                f"{summary_path}: not valid JSON ({str(exc)[:100]}); it is "
                "rewritten when the run ends"
            ) from None
        if not isinstance(summary, dict):
            raise ResultsError(f"{summary_path}: not a summary (a JSON object is expected)")
    path = d / "results.h5"
    with _open(path) as f:
        if f.attrs.get("format") != FORMAT:
            raise ResultsError(
                f"{path}: not a millsim results file (format "
                f"{f.attrs.get('format')!r}, expected {FORMAT!r})"
            )
        names = json.loads(f.attrs["material_names"])
        scenario = json.loads(f.attrs["scenario"])
        raw = {k: f["series"][k][:] for k in f["series"]}
        walls = {k: f["walls"][k][:] for k in f["walls"]}
        collisions = {k: v[:] for k, v in f["collisions"].items()} if "collisions" in f else {}
        wear = {k: v[:] for k, v in f["wear"].items()} if "wear" in f else {}
        breakage = {k: v[:] for k, v in f["breakage"].items()} if "breakage" in f else {}
        mill = {}
        if "mill" in f:
            mill = dict(f["mill"].attrs)
            mill.update({k: f["mill"][k][()] for k in f["mill"]})
    n = min((len(v) for v in raw.values()), default=0)
    series = {k: v[:n] for k, v in raw.items()}
    return Results(
        d,
        summary,
        series,
        Frames(path, names),
        names,
        walls,
        scenario,
        collisions,
        wear,
        mill,
        breakage,
    )


def frame_index(res: Results, k: int) -> int:
    """Frame ``k`` of a run (negative from the end), or a ``ResultsError`` saying which
    frames there are."""
    n = len(res.frames)
    if n == 0:
        raise ResultsError(f"{res.path}: the run has no frames yet")
    if not -n <= k < n:
        raise ResultsError(
            f"frame {k}: the run has {n} frames, 0 to {n - 1} (or -{n} to -1 from the end)"
        )
    return k % n
