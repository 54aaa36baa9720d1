"""Every demo runs at tiny size as a user runs it (SHELLWAVE_DEMO_QUICK=1), and a number it
writes is checked against a tolerance, not only its exit code and figure. In make test: the
rigid-surface demo, serially and on 2 ranks (seconds); the coupled demos (minutes each, on 2
ranks) are slow: make test-full runs them. Their code paths run in make test through
test_coupled, test_splitting, test_locomotion and test_plots (run_coupled, walking_figure, the overview)."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import mpiexec

ROOT = Path(__file__).resolve().parents[1]
DEMOS = sorted((ROOT / "demos").glob("demo_*.py"))


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _telegraph(out: Path, np_: int) -> None:
    """Max nodal error against the Legendre series at T/4, T/2, 3T/4, T (measured at the quick
    size, P2 on P2: 2.8e-2, 3.1e-2, 7.1e-2, 8.8e-2 of a unit-height pulse)."""
    rows = _rows(out / "demo_telegraph_sphere" / "errors.csv")
    t = np.array([float(r["t"]) for r in rows])
    err = np.array([float(r["max_nodal_error"]) for r in rows])
    assert np.allclose(t, np.pi * np.array([0.25, 0.5, 0.75, 1.0]), atol=0.01), t
    assert np.all(err < 0.15), err


def _walking(out: Path, np_: int) -> None:
    """Both modes: the ground carries the weight (N/W, as test_locomotion at the same settings),
    shallow contact, and a small finite drift (measured 1.8e-3 R in 8 time units)."""
    rows = _rows(out / "demo_walking" / "walking.csv")
    assert [(r["shape"], r["mode"]) for r in rows] == [("sphere", "sensitive"), ("sphere", "insensitive")]
    for r in rows:
        assert abs(float(r["N_over_W_min"]) - 1) < 2e-3 and abs(float(r["N_over_W_max"]) - 1) < 2e-3, r
        assert float(r["max_penetration_over_h"]) < 0.05, r
        assert 0 < float(r["distance_R"]) < 0.01, r


def _faceted(out: Path, np_: int) -> None:
    """Arrival against the Eikonal d/γ: the peak leads it (≈ 0.3 σ/γ on a rigid flat face; the
    contracting metric shortens the paths further). Measured: median -1.45 (cube vertex) and
    -1.37 σ/γ (prism vertex), 95 % within ±0.44 / ±0.48 of it."""
    rows = _rows(out / "demo_faceted" / "errors.csv")
    assert [r["scene"] for r in rows] == ["cube-vertex", "prism-vertex"]
    for r in rows:
        assert int(r["nodes"]) > 100, r
        assert -2.0 < float(r["median_offset_sigma_over_gamma"]) < -0.9, r
        assert 0 < float(r["p95_spread"]) < 1.0, r


def _buckling(out: Path, np_: int) -> None:
    """The contracting wave reaches the equator before its rigid twin's (measured -0.46 %: 1.0769
    vs 1.0818) and a clear azimuthal mode forms (measured: 3 of 9 outputs, m = 6, |c_m| = 4.5e-3 R)."""
    with open(out / "demo_buckling" / "buckling.csv", newline="") as fh:
        v = {r["quantity"]: float(r["value"]) for r in csv.DictReader(fh)}
    assert -0.02 < v["arrival_equator_relative_change"] < 0, v
    assert abs(v["arrival_equator_coupled"] / v["arrival_equator_rigid"] - 1
               - v["arrival_equator_relative_change"]) < 1e-9, v
    assert v["clear_outputs"] >= 1 and v["dominant_mode"] >= 2 and 0 < v["mode_amplitude"] < 0.05, v


def _oocytes(out: Path, np_: int) -> None:
    """Starfish: the r_H peak travels at the wave speed γ away from the poles (measured 0.982 γ,
    R² 1.0000 of the linear fit); the volume penalty and the symmetry hold as in test_coupled
    (measured 3.6e-4 and 9.8e-3)."""
    rows = _rows(out / "demo_oocytes" / "speeds.csv")
    assert [r["scene"] for r in rows] == ["starfish"]
    r = rows[0]
    assert abs(float(r["peak_speed_mid"]) / float(r["gamma"]) - 1) < 0.05 and float(r["fit_r2"]) > 0.99, r
    assert 0 < float(r["volume_rel_error_max"]) < 5e-3 and float(r["rotational_asymmetry_max"]) < 0.02, r


CHECKS = {"demo_telegraph_sphere": _telegraph, "demo_walking": _walking, "demo_faceted": _faceted,
          "demo_buckling": _buckling, "demo_oocytes": _oocytes}
CASES = [(d, n) for d in DEMOS for n in ((1, 2) if d.stem == "demo_telegraph_sphere" else (2,))]


@pytest.mark.parametrize("demo,np_", [pytest.param(d, n, id=f"{d.stem}-np{n}",
                                                   marks=() if d.stem == "demo_telegraph_sphere" else pytest.mark.slow)
                                      for d, n in CASES])
def test_demo_runs(demo, np_, tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "MPI", "HYDRA"))}
    env["SHELLWAVE_DEMO_QUICK"] = "1"
    cmd = [sys.executable, str(demo)]
    if np_ > 1:
        cmd = [mpiexec(), "-n", str(np_)] + cmd
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "wrote" in r.stdout
    assert list((tmp_path / "results").rglob("*.png")), "the demo must write its figure"
    CHECKS[demo.stem](tmp_path / "results", np_)
