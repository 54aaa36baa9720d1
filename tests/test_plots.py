"""The overview figure of a finished run: the panels its files allow, and no overwriting."""

from pathlib import Path

import pytest

from shellwave import plots, scenes
from shellwave.coupled_run import run_coupled
from shellwave.errors import InputError
from shellwave.simulation import run

# the coupling tests' tiny starfish (same forms: no extra compile)
TINY = ["mesh.size=0.3", "time.crossings=0", "time.dt=0.05", "time.t_end=0.3", "output.every=3",
        "coupling.start_steps=1", "output.fields=['c', 'u']"]


def test_coupled_run_overview(tmp_path):
    out = run_coupled(scenes.load("starfish", TINY), tmp_path / "cpl")
    png, panels = plots.overview(out)
    assert png == Path(out) / "overview.png" and png.stat().st_size > 10_000
    assert panels == ["arrival", "max_c", "kymograph", "shape", "outline"]
    with pytest.raises(InputError, match="overview.png' exists; pass --overwrite"):
        plots.overview(out)
    mtime = png.stat().st_mtime_ns
    assert plots.overview(out, overwrite=True)[0] == png and png.stat().st_mtime_ns >= mtime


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
