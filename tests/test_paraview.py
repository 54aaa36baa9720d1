"""`shellwave paraview`: ParaView's Xdmf3 reader opens fields.xdmf as one grid per time with c
and u; the script warps by u, colours by c and renders a PNG (skipped where pvpython is absent;
`make paraview-check`)."""

import numpy as np
import pytest
from dolfinx import fem

from conftest import cli_in_process
from shellwave.analysis import paraview
from shellwave.driver.series import FieldWriter

pytestmark = pytest.mark.skipif(paraview.pvpython_command() is None, reason="ParaView (pvpython) is not installed")


def _run_folder(mesh, path, with_u=True):
    """A run folder's fields.xdmf: c = z (P2) at t = 0, 1; u pushes the northern half out."""
    c = fem.Function(fem.functionspace(mesh, ("Lagrange", 2)), name="c")
    u = fem.Function(fem.functionspace(mesh, ("Lagrange", 2, (3,))), name="u")
    w = FieldWriter(path / "fields.xdmf", mesh, [c, u] if with_u else [c])
    for t in (0.0, 1.0):
        c.interpolate(lambda x: t * x[2])
        u.interpolate(lambda x: t * np.maximum(x[2], 0.0) * x)
        w.write(t)
    return path


PROBE = """
from paraview.simple import Xdmf3ReaderS, WarpByVector, servermanager
import json, sys
r = Xdmf3ReaderS(FileName=[sys.argv[1]])
r.UpdatePipelineInformation()
r.UpdatePipeline(1.0)
d = servermanager.Fetch(r)
w = WarpByVector(Input=r, Vectors=["POINTS", "u"])
w.UpdatePipeline(1.0)
b = servermanager.Fetch(w).GetBounds()
print(json.dumps([d.GetClassName(), list(r.TimestepValues), sorted(r.PointData.keys()), d.GetCellType(0),
                  list(r.PointData["c"].GetRange()), b[5]]))
"""


def test_paraview_reads_one_block_and_renders_c_on_the_warped_shell(sphere_p2, tmp_path, capfd):
    import json

    import matplotlib.image

    run = _run_folder(sphere_p2.mesh, tmp_path)
    probe = tmp_path / "probe.py"
    probe.write_text(PROBE)
    out = paraview.pvpython([str(probe), str(run / "fields.xdmf")], timeout=300).stdout.strip().splitlines()[-1]
    # one unstructured grid (not two blocks) with both fields, 2 times, quadratic triangles (VTK 22);
    # c = z at t = 1; warped by u the north pole moves from z = 1 to 2
    cls, times, names, cell, c_range, z_top = json.loads(out)
    assert (cls, times, names, cell) == ("vtkUnstructuredGrid", [0.0, 1.0], ["c", "u"], 22), out
    assert np.allclose(c_range, [-1, 1], atol=1e-12) and abs(z_top - 2.0) < 1e-9, out

    png = tmp_path / "shell.png"
    r = cli_in_process(capfd, "paraview", run, "--png", png)
    assert r.returncode == 0, r.stderr
    assert "2 output times" in r.stdout and "warped by u, coloured by c" in r.stdout
    assert (run / "paraview-pipeline.py").is_file()
    img = matplotlib.image.imread(png)[..., :3]
    background = img[0, 0]
    shell = np.abs(img - background).sum(axis=2) > 0.05
    # c on the shown (warped) surface, seen from the side: viridis' yellow (c = 1, top) and its
    # purple (c = -1, bottom), not one plain white/grey surface
    assert shell.mean() > 0.05
    r, g, b = img[shell].T
    yellow, purple = (r > 0.6) & (g > 0.6) & (b < 0.4), (r > g) & (b > g + 0.05)
    assert yellow.mean() > 0.02 and purple.mean() > 0.01, (yellow.mean(), purple.mean())


def test_paraview_without_u_and_bad_input(sphere_p2, tmp_path, capfd):
    run = _run_folder(sphere_p2.mesh, tmp_path, with_u=False)
    r = cli_in_process(capfd, "paraview", run)
    assert r.returncode == 0 and "not warped (no u)" in r.stdout, r.stderr
    r = cli_in_process(capfd, "paraview", tmp_path / "nothing")
    assert r.returncode == 2 and r.stderr.strip().startswith("shellwave: error: paraview:") and "fields.xdmf" in r.stderr
