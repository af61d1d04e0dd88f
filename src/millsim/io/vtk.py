"""ParaView export: one VTK XML unstructured-grid file per frame, and a .pvd collection.

``export(run_dir)`` writes ``run_dir/vtk/particles_NNNNN.vtu`` (particles as vertex
cells with point data radius [m], velocity [m/s], speed [m/s], spin [rad/s], angle
[rad], material, id, mass [kg] and damage [J/kg]), ``walls_NNNNN.vtu`` (each wall a
closed poly-line at that frame's angle) and ``run.pvd`` with the frame times, so the
run plays in ParaView as it is (File → Open → run.pvd; show particles as Point
Gaussian with radius scaling).  Arrays are base64 binary, little endian, UInt64 headers.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from millsim.io.results import Frame, Results, load

_TYPES = {
    np.dtype(np.float64): "Float64",
    np.dtype(np.int64): "Int64",
    np.dtype(np.int32): "Int32",
    np.dtype(np.uint8): "UInt8",
}


def _array(name: str, data: np.ndarray, ncomp: int = 1) -> str:
    data = np.ascontiguousarray(data)
    if data.dtype not in _TYPES:
        data = data.astype(np.float64)
    raw = data.astype(data.dtype.newbyteorder("<")).tobytes()
    blob = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
    return (
        f'<DataArray type="{_TYPES[data.dtype]}" Name="{name}" '
        f'NumberOfComponents="{ncomp}" format="binary">{blob}</DataArray>\n'
    )


def _grid(
    points: np.ndarray,
    conn: np.ndarray,
    offsets: np.ndarray,
    types: np.ndarray,
    point_data: dict[str, np.ndarray],
) -> str:
    pts = np.zeros((len(points), 3))
    pts[:, :2] = points
    out = [
        '<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" '
        'byte_order="LittleEndian" header_type="UInt64">\n<UnstructuredGrid>\n'
        f'<Piece NumberOfPoints="{len(pts)}" NumberOfCells="{len(types)}">\n<Points>\n',
        _array("Points", pts, 3),
        "</Points>\n<Cells>\n",
        _array("connectivity", conn.astype(np.int64)),
        _array("offsets", offsets.astype(np.int64)),
        _array("types", types.astype(np.uint8)),
        "</Cells>\n<PointData>\n",
    ]
    for name, arr in point_data.items():
        ncomp = 1 if arr.ndim == 1 else arr.shape[1]
        out.append(_array(name, arr, ncomp))
    out.append("</PointData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n")
    return "".join(out)


def particles_vtu(
    frame: Frame, material_names: list[str], densities: dict[str, float] | None = None
) -> str:
    """A frame's particles as vertex cells with their point data: radius [m], velocity
    [m/s], speed [m/s], spin [rad/s], angle [rad], material (index into the run's
    materials), id, mass [kg] (the frame's, else ρ 4/3 π r³ of ``densities``) and
    damage, the accumulated compression energy per unit mass [J/kg]."""
    n = len(frame.ids)
    vel = np.zeros((n, 3))
    vel[:, :2] = frame.velocities
    names = list(material_names)
    mats = np.array([names.index(m) for m in frame.materials], np.int32)
    mass, damage = frame.mass_and_damage(densities or {})
    return _grid(
        frame.positions,
        np.arange(n),
        np.arange(1, n + 1),
        np.ones(n),
        {
            "radius": frame.radii,
            "velocity": vel,
            "speed": np.hypot(*frame.velocities.T),
            "spin": frame.spins,
            "angle": frame.angles,
            "material": mats,
            "id": frame.ids.astype(np.int64),
            "mass": mass,
            "damage": damage,
        },
    )


def walls_vtu(res: Results, frame: Frame) -> str:
    """Every wall as one closed poly-line (VTK cell type 4) at the frame's angle."""
    pts, conn, offs, wall = [], [], [], []
    k = 0
    for w in range(len(res.walls["center"])):
        v = res.wall_vertices(frame, w)
        pts.append(v)
        wall += [w] * len(v)
        conn += [*range(k, k + len(v)), k]
        k += len(v)
        offs.append(len(conn))
    points = np.vstack(pts) if pts else np.zeros((0, 2))
    return _grid(
        points,
        np.asarray(conn),
        np.asarray(offs),
        np.full(len(offs), 4),
        {"wall": np.asarray(wall, np.int64)},
    )


def export(run_dir: str | Path, out: str | Path | None = None, progress=None) -> Path:
    """Write the VTK series of a run; returns the .pvd file."""
    res = load(run_dir)
    out = Path(out) if out else Path(run_dir) / "vtk"
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    nf = len(res.frames)
    densities = {m["name"]: m["density"] for m in res.scenario["materials"]}
    for k, frame in enumerate(res.frames):
        p, w = f"particles_{k:05d}.vtu", f"walls_{k:05d}.vtu"
        (out / p).write_text(particles_vtu(frame, res.material_names, densities))
        (out / w).write_text(walls_vtu(res, frame))
        entries.append(
            f'<DataSet timestep="{frame.time!r}" part="0" file="{p}"/>\n'
            f'<DataSet timestep="{frame.time!r}" part="1" file="{w}"/>\n'
        )
        if progress is not None:
            progress(k + 1, nf)
    pvd = out / "run.pvd"
    pvd.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
        "<Collection>\n" + "".join(entries) + "</Collection>\n</VTKFile>\n"
    )
    return pvd
