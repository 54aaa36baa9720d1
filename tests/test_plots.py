"""The overview figure of a finished run: the panels its files allow, and no overwriting."""

from pathlib import Path

import pytest

from shellwave.analysis import plots
from shellwave.config import scenes
from shellwave.errors import InputError
from shellwave.driver.dispatch import run

def test_coupled_run_overview(tiny_coupled_run, tmp_path):
    """On a copy of the session's tiny starfish run (its fields: c and u)."""
    import shutil
    scene, run = tiny_coupled_run
    assert list(scene.output.fields) == ["c", "u"]
    out = tmp_path / "cpl"
    shutil.copytree(run, out)
    png, panels = plots.overview(out)
    assert png == Path(out) / "overview.png" and png.stat().st_size > 10_000
    assert panels == ["arrival", "max_c", "kymograph", "shape", "outline"]
    with pytest.raises(InputError, match="overview.png' exists; pass --overwrite"):
        plots.overview(out)
    mtime = png.stat().st_mtime_ns
    assert plots.overview(out, overwrite=True)[0] == png and png.stat().st_mtime_ns >= mtime
    # the outline's cut of the written P2 mesh (Triangle_6 node order): the circle x = 0.01
    # (off the nodes of the great circle x = 0, where a cut through a node is shared by more edges)
    import h5py
    import numpy as np
    with h5py.File(Path(out) / "fields.h5") as f:
        X, cells = f["Mesh/mesh/geometry"][:], f["Mesh/mesh/topology"][:]
    assert cells.shape[1] == 6
    seg = plots.plane_cut(X, X, cells, np.array([0.01, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    ends = seg.reshape(-1, 3)
    assert np.abs(ends[:, 0] - 0.01).max() < 1e-12 and np.abs(np.linalg.norm(ends, axis=1) - 1).max() < 1e-2
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum()
    assert abs(length - 2 * np.pi * np.sqrt(1 - 0.01**2)) < 5e-3 * 2 * np.pi
    _, count = np.unique(np.round(ends, 9), axis=0, return_counts=True)
    assert np.all(count == 2)  # one closed curve: every end shared by two segments


def test_rigid_run_overview_and_bad_input(tmp_path):
    out = run(scenes.load("telegraph-sphere", ["mesh.size=0.3", "time.t_end=0.3"]), tmp_path / "rigid")
    png, panels = plots.overview(out, tmp_path / "fig.png")
    assert panels == ["arrival", "max_c"] and png.is_file()
    with pytest.raises(InputError, match="is not a finished run"):
        plots.overview(tmp_path)
    with pytest.raises(InputError, match="must end in .png"):
        plots.overview(out, tmp_path / "fig.pdf")


def test_arrival_distance_is_the_geodesic_one():
    """On a sharp cube the arrival panel uses the exact geodesic distance, as the run's initial
    data does: from the centre of the top face of the unit cube to the middle of a side face's
    far edge, unfolded, 0.5 + 1 = 1.5 (the chord is √(0.5² + 1²) = 1.12)."""
    import numpy as np
    summary = {"chemistry": {"origin": [0.0, 0.0, 0.5]}, "mesh": {"kind": "cube", "params": {"L": 1.0}}}
    d, label = plots._distance(np.array([[0.5, 0.0, -0.5], [0.0, 0.0, 0.5]]), summary)
    assert np.allclose(d, [1.5, 0.0]) and label.startswith("geodesic")
    summary["mesh"] = {"kind": "sphere", "params": {"R": 2.0}}
    summary["chemistry"]["origin"] = [0.0, 0.0, 2.0]
    d, label = plots._distance(np.array([[2.0, 0.0, 0.0]]), summary)
    assert np.allclose(d, [np.pi]) and label.startswith("great-circle")
