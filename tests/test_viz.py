"""Pictures, animation, ParaView files and the report, checked for their content."""

import base64
import re
import xml.etree.ElementTree as ET

import imageio.v2 as imageio
import matplotlib.pyplot as plt
import numpy as np
import pytest

import millsim
from millsim import Material, Scenario, Simulation, SimulationSettings
from millsim.io.vtk import export
from millsim.runner import run_simulation
from millsim.scenario.mill import Charge, Lifters, MillSpec
from millsim.viz import plot
from millsim.viz.animate import animate
from millsim.viz.report import report


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    import os

    base = tmp_path_factory.mktemp("viz")
    os.environ["MILLSIM_CACHE"] = str(base / "cache")
    scn = Scenario(
        materials=[Material("steel", 7800.0, 1e8, 0.3, 0.5, 0.3, 5e-4)],
        simulation=SimulationSettings(duration=0.3, integrator="velocity-verlet"),
        mill=MillSpec(
            0.3,
            "steel",
            0.8,
            ramp_time=0.05,
            average_after=0.1,
            lifters=Lifters(count=6, height=0.02, width=0.02, face_angle=5.0),
        ),
        charge=[Charge("steel", fill_fraction=0.25, diameters=[0.02])],
    )
    scn.output.frame_interval = 0.03
    run_simulation(Simulation(scn), out=base / "run")
    return base / "run"


def test_snapshot_draws_every_particle_to_scale(run_dir, tmp_path):
    res = millsim.results.load(run_dir)
    fr = res.frames[-1]
    fig, ax = plt.subplots()
    coll = plot.draw_frame(ax, res, fr)
    assert len(coll.get_offsets()) == len(fr.ids)
    np.testing.assert_allclose(coll._widths * 2, 2 * fr.radii)  # diameters in data units
    plt.close(fig)
    png = plot.snapshot(run_dir, tmp_path / "s.png")
    assert imageio.imread(png).shape[0] > 300


def test_animation_has_one_picture_per_frame(run_dir, tmp_path):
    n = len(millsim.results.load(run_dir).frames)
    gif = animate(run_dir, tmp_path / "a.gif", fps=10, size_px=200)
    frames = imageio.mimread(gif)
    assert len(frames) == n and frames[0].shape[:2] == (200, 200)
    mp4 = animate(run_dir, tmp_path / "a.mp4", fps=10, size_px=200)
    assert mp4.suffix == ".mp4"
    reader = imageio.get_reader(mp4)
    assert sum(1 for _ in reader) == n


def test_vtk_series_reads_back(run_dir, tmp_path):
    import meshio

    res = millsim.results.load(run_dir)
    pvd = export(run_dir, tmp_path)
    sets = ET.parse(pvd).getroot().findall(".//DataSet")
    assert len(sets) == 2 * len(res.frames)
    times = sorted({float(s.get("timestep")) for s in sets})
    np.testing.assert_allclose(times, res.frames.times)
    k = len(res.frames) - 1
    mesh = meshio.read(tmp_path / f"particles_{k:05d}.vtu")
    fr = res.frames[k]
    assert len(mesh.points) == len(fr.ids)
    np.testing.assert_allclose(mesh.points[:, :2], fr.positions)
    np.testing.assert_allclose(mesh.point_data["radius"].ravel(), fr.radii)
    np.testing.assert_array_equal(mesh.point_data["id"].ravel(), fr.ids)
    np.testing.assert_allclose(mesh.point_data["velocity"][:, :2], fr.velocities)
    np.testing.assert_allclose(
        mesh.point_data["mass"].ravel(), 7800.0 * 4 / 3 * np.pi * fr.radii**3
    )
    np.testing.assert_allclose(mesh.point_data["damage"].ravel(), 0.0)  # (steel: none)
    walls = meshio.read(tmp_path / f"walls_{k:05d}.vtu")
    shell = res.wall_vertices(fr, 0)
    assert len(walls.points) == len(shell)
    np.testing.assert_allclose(walls.points[:, :2], shell)


def test_report_is_self_contained_with_all_figures(run_dir):
    path = report(run_dir, animation=True)
    text = path.read_text()
    assert "http://" not in text and "https://" not in text  # nothing to fetch
    imgs = re.findall(r'<img alt="([^"]+)" src="data:(image/\w+);base64,([^"]+)"', text)
    names = [a for a, _, _ in imgs]
    assert names == [
        "last frame",
        "time series",
        "energy balance",
        "collision-energy spectrum",
        "liner wear",
        "time-averaged charge (lab frame)",
        "animation",
    ]
    for _, mime, data in imgs:
        raw = base64.b64decode(data)
        assert raw[:4] == (b"\x89PNG" if mime == "image/png" else b"GIF8")
    summary = millsim.results.load(run_dir).summary
    for key in summary:  # the whole summary, grouped, each key with its unit
        if not key.endswith("_stderr") and key != "undefined":
            assert f"<tr><td>{key}</td>" in text, key
    assert re.search(r"<tr><td>power_W</td><td>[-0-9.e]+ ± [0-9.e-]+</td><td>W</td></tr>", text)
    assert re.search(r"<tr><td>shoulder_angle_deg</td><td>[^<]*</td><td>°</td></tr>", text)
    for group in ("Run", "Mill", "Energy books"):
        assert f"<h3>{group}</h3>" in text
    assert "A mill of 0.3 m with 6 lifters at 80 % of critical" in text  # the headline
    assert "Morrell C-model" in text and "Hogg–Fuerstenau" in text
    assert "window.MILLSIM_VIEW = {" in text and '<canvas id="mv-canvas"' in text
    assert "[mill]" in text  # the resolved scenario
    assert "/tmp/" not in text and "settled-" in text  # (the cache's name, not its path)


def test_readers_cope_with_particles_that_appear_and_disappear(tmp_path):
    """Frames are ragged and carry ids (as breakage will make them): load, VTK, animation."""

    import meshio

    from millsim import Particle
    from millsim.io.hdf5 import ResultsWriter

    mats = [Material("steel", 7800.0, 1e8, 0.3, 0.5, 0.3, 0.0)]
    ps = [Particle("steel", 0.01, (0.03 * k, 0.0)) for k in range(5)]
    sim = Simulation(
        Scenario(
            materials=mats,
            particles=ps,
            walls=[millsim.Wall("steel", [(-1, -1), (1, -1), (1, 1), (-1, 1)])],
        )
    )
    sim.sample()
    (tmp_path / "summary.json").write_text("{}")
    writer = ResultsWriter(tmp_path / "results.h5", sim)
    writer.write_frame(sim)
    sim.remove_particles(np.isin(sim.state.ids, [1, 4]))  # particles 1 and 4 broke away
    writer.write_frame(sim)
    sim.state.next_id = 7
    sim.append_particles("steel", [[0.5, 0.5]], 0.01)  # a fragment with a new id appears
    writer.write_frame(sim)
    writer.close()
    res = millsim.results.load(tmp_path)
    assert [list(f.ids) for f in res.frames] == [[0, 1, 2, 3, 4], [0, 2, 3], [0, 2, 3, 7]]
    export(tmp_path, tmp_path / "vtk")
    counts = [
        len(meshio.read(tmp_path / "vtk" / f"particles_{k:05d}.vtu").points) for k in range(3)
    ]
    assert counts == [5, 3, 4]
    gif = animate(tmp_path, tmp_path / "a.gif", size_px=120)
    assert len(imageio.mimread(gif)) == 3
