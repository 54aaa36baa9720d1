"""The same command gives the same numbers (issue 29): solver decisions follow iteration counts
and residual norms, never measured time. A short coupled run done twice in one process gives
the same summary (wall times aside) and bitwise the same fields and csv files; one rank.

refresh_its = 2 makes refresh decisions frequent (each run refreshes). With the refresh limit
made clock-dependent again (a monkeypatched ``ShellSolveLadder.refresh_limit``) this test fails on the summary;
the code of 08d1bf0 passed it twice, its timed limit not crossing a decision on this small
mesh (the issue's two default-starfish runs did differ). The walking case takes the split-ground
path ("ground" iterations after a chord of ground_chord_its).
"""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver.coupled import run_coupled

STARFISH = ["mesh.size=0.3", "time.crossings=0", "time.dt=0.05", "time.t_end=0.3", "output.every=3",
            "coupling.start_steps=1", "coupling.refresh_its=2"]
WALKING = ["mesh.size=9.0", "time.dt=2.0", "time.t_end=8.0", "output.every=2"]


def _without_wall_times(s):
    if isinstance(s, dict):
        return {k: _without_wall_times(v) for k, v in s.items() if k != "wall_time"}
    return s


def _datasets(run: Path) -> dict[str, np.ndarray]:
    """Every dataset of the run's HDF5 files (fields/*.h5, arrival.h5), by file and name."""
    out = {}
    for path in sorted(run.glob("fields/*.h5")) + [run / "arrival.h5"]:
        with h5py.File(path) as h:
            h.visititems(lambda name, obj: out.__setitem__(f"{path.relative_to(run)}:{name}", obj[()])
                         if isinstance(obj, h5py.Dataset) else None)
    return out


def _assert_same_runs(a: Path, b: Path) -> None:
    sa, sb = (_without_wall_times(json.loads((d / "summary.json").read_text())) for d in (a, b))
    assert sa == sb
    da, db = _datasets(a), _datasets(b)
    assert da.keys() == db.keys() and any(k.startswith("fields/") for k in da)
    for k in da:
        assert da[k].dtype == db[k].dtype and np.array_equal(da[k], db[k], equal_nan=True), k  # NaN: never reached
    for name in ("fields.xdmf", "arrival.xdmf"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    csv = sorted(p.name for p in a.glob("*.csv"))
    assert csv == sorted(p.name for p in b.glob("*.csv")) and csv
    for name in csv:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


# the walking run's settling makes it the slower pair (minutes on a shared machine): slow
@pytest.mark.parametrize("scene, overrides", [("starfish", STARFISH),
                                              pytest.param("walking-sphere", WALKING, marks=pytest.mark.slow)])
def test_same_command_same_numbers(tmp_path, scene, overrides):
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("one rank")
    outs = [run_coupled(scenes.load(scene, overrides), tmp_path / f"run{k}", comm=MPI.COMM_SELF) for k in (0, 1)]
    s = json.loads((outs[0] / "summary.json").read_text())["shell"]
    if scene == "starfish":
        assert s["jacobian_refreshes"] > 0  # the refresh decision is exercised
    else:
        assert s["ground_solves"] > 0       # so is the split ground's chord budget
    _assert_same_runs(*outs)
