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
    result = plots.overview(out)
    png, panels = result
    assert png == Path(out) / "overview.png" and png.stat().st_size > 10_000
    assert panels == ["arrival", "max_c", "kymograph", "shape", "outline"]
    assert result.snapshots == Path(out) / "snapshots.png" and result.snapshots.stat().st_size > 10_000
    # mesh.size 0.3: h_max 0.51 R against the pulse's FWHM 2.355 σ = 0.47 R
    assert len(result.warnings) == 1 and result.warnings[0].startswith("pulse not resolved"), result.warnings
    with pytest.raises(InputError, match="overview.png' exists; pass --overwrite"):
        plots.overview(out)
    mtime = png.stat().st_mtime_ns
    assert plots.overview(out, overwrite=True)[0] == png and png.stat().st_mtime_ns >= mtime
    # the outline's cut of the written P2 mesh (Triangle_6 node order): the circle x = 0.01
    # (off the nodes of the great circle x = 0, where a cut through a node is shared by more edges)
    import numpy as np
    from shellwave.driver.io import read_mesh
    X, cells = read_mesh(Path(out) / "fields.xdmf")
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


def test_plot_of_a_damaged_run_is_one_line(tiny_coupled_run, tmp_path, capfd):
    """A corrupt summary.json, a truncated data file, an unreadable index, a figure that cannot
    be written: `shellwave plot` says so in one line and exits with status 2."""
    import shutil

    from conftest import cli_in_process
    _, run = tiny_coupled_run

    def damaged(name, damage):
        out = tmp_path / name
        shutil.copytree(run, out)
        damage(out)
        return out

    def truncate(p):
        p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    cases = [(damaged("summary", lambda d: (d / "summary.json").write_text('{"scene": ')), [], "summary.json"),
             (damaged("step", lambda d: truncate(d / "fields" / "000001.h5")), [], "000001.h5"),
             (damaged("arrival", lambda d: truncate(d / "arrival.h5")), [], "arrival.h5"),
             (damaged("index", lambda d: truncate(d / "fields.xdmf")), [], "fields.xdmf"),
             (damaged("csv", lambda d: (d / "shape.csv").write_text("t,volume\n1,2,3\nx\n")), [], "shape.csv"),
             (run, ["-o", "/proc/overview.png"], "/proc/overview.png"),
             (run, ["-o", str(tmp_path / "no-such-folder" / "f.png")], "no-such-folder")]
    for folder, extra, named in cases:
        r = cli_in_process(capfd, "plot", folder, *extra)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("shellwave: error: "), (named, r.stderr)
        assert named in lines[0] and "Traceback" not in r.stderr + r.stdout, (named, r.stderr)


def test_units_and_resolution_without_a_run(tmp_path):
    """ℓ and ℓ/γ from the summary; the pulse (telegraph) or front (FHN) width against h_max."""
    s = {"mesh": {"kind": "sphere", "params": {"R": 25.0}, "h_max": 0.5},
         "scene": {"chemistry": {"model": "fhn", "gamma": 0.2, "nu": -0.01, "sigma": 5.0}}}
    sc = plots.scales(s)
    assert sc["ell"] == 25.0 and sc["name"] == "R" and abs(sc["tau"] - 125.0) < 1e-12
    assert abs(sc["speed"] - 0.2 * 1.02 / 2**0.5) < 1e-12
    s["mesh"]["h_max"] = 2.2  # front 1.24 = 0.56 cells of P2 (the scene's default degree)
    assert plots.resolution_warnings(tmp_path, s)[0].startswith("pulse not resolved: the FHN front")
    s["mesh"]["h_max"] = 1.8  # 0.69 cells
    assert plots.resolution_warnings(tmp_path, s) == []
    s["scene"]["chemistry"] = {"model": "telegraph", "gamma": 1.0, "sigma": 0.2}
    s["mesh"] = {"kind": "cube", "params": {"L": 2.0}, "h_max": 0.1}  # FWHM 0.47 = 4.7 cells
    assert plots.scales(s)["name"] == "L" and plots.resolution_warnings(tmp_path, s) == []


def _fake_walking(run, out, c_origin):
    """A copy of the tiny starfish run made to look like a walking one (a summary with
    "locomotion" and a locomotion.csv whose c at the origin is ``c_origin``)."""
    import json
    import shutil

    import numpy as np

    from shellwave.driver.locomotion import HEADER
    shutil.copytree(run, out)
    s = json.loads((out / "summary.json").read_text())
    s["scene"]["shell"]["h"] = 0.05
    s["locomotion"] = {"period": 0.1, "firing_times": [0.0]}
    (out / "summary.json").write_text(json.dumps(s))
    t = np.arange(len(c_origin)) * s["scene"]["time"]["dt"]
    rows = np.zeros((len(t), len(HEADER)))
    rows[:, 0], rows[:, 4], rows[:, 5], rows[:, 9] = t, 1e-3 * t, 1.0, c_origin
    np.savetxt(out / "locomotion.csv", rows, delimiter=",", header=",".join(HEADER), comments="")
    return out


def test_walking_overview_and_a_resumed_run(tiny_coupled_run, tmp_path):
    """Walking runs: locomotion and contact panels, no curvature kymograph; c at the origin that
    crosses the threshold every other step gives a period warning, and t / (R/γ) not t / T.
    A resumed run (a summary-resume-NNNNNN.json beside summary.json): the same panels, the
    arrival too, and the part's start in the title."""
    import json
    import shutil
    _, run = tiny_coupled_run
    out = _fake_walking(run, tmp_path / "walk", [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0])
    r = plots.overview(out, snapshots=False)
    assert r[1] == ["arrival", "max_c", "shape", "walking", "contact", "outline"] and r.snapshots is None
    assert any(w.startswith("period not resolved: 3 of 3 firing intervals") for w in r.warnings), r.warnings
    res = tmp_path / "resumed"
    shutil.copytree(run, res)
    s = json.loads((res / "summary.json").read_text())
    s["resumed_from_step"] = 3
    (res / "summary-resume-000003.json").write_text(json.dumps(s))
    r = plots.overview(res)
    assert r[1] == ["arrival", "max_c", "kymograph", "shape", "outline"] and r.snapshots.is_file()
