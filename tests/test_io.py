"""Output folders are never overwritten silently; non-finite fields are never written."""

import numpy as np
import pytest
from dolfinx import fem

from shellwave.errors import InputError, SolverError
from shellwave.driver.io import FieldWriter, next_free_dir, prepare_output_dir


@pytest.mark.parallel
def test_existing_nonempty_folder_is_refused(shared_tmp, comm):
    out = shared_tmp / "run"
    prepare_output_dir(comm, out, shared_tmp / "unused")
    comm.barrier()
    if comm.rank == 0:
        (out / "keep.txt").write_text("precious")
    comm.barrier()
    with pytest.raises(InputError, match="is not empty"):
        prepare_output_dir(comm, out, shared_tmp / "unused")
    assert (out / "keep.txt").read_text() == "precious"


@pytest.mark.parallel
def test_default_folders_are_numbered(shared_tmp, comm):
    a = prepare_output_dir(comm, None, shared_tmp / "scene")
    b = prepare_output_dir(comm, None, shared_tmp / "scene")
    assert a.name == "scene-001" and b.name == "scene-002"
    assert next_free_dir(shared_tmp / "scene").name == "scene-003"


@pytest.mark.parallel
def test_field_writer_interpolates_to_geometry_degree_and_refuses_nan(sphere_p2, shared_tmp):
    """A P1 field on the P2 sphere is written at the geometry's degree: one value per geometry
    node (not per vertex), equal to x at the vertices and to the P1 interpolant (the mean of
    the edge's ends, off the curved surface) at the edge nodes."""
    from shellwave.driver.io import read_series
    mesh = sphere_p2.mesh
    V = fem.functionspace(mesh, ("Lagrange", 1))
    f = fem.Function(V, name="c")
    f.interpolate(lambda x: x[0])
    w = FieldWriter(shared_tmp / "f.xdmf", mesh, [f])
    w.write(0.0)
    if mesh.comm.rank == 0:
        f.x.array[0] = np.nan
    with pytest.raises(SolverError, match="non-finite"):
        w.write(1.0)
    w.close()
    mesh.comm.barrier()
    X, times, (c,) = read_series(shared_tmp / "f.xdmf", "c")
    assert times == [0.0]                                       # the refused write left nothing
    nodes, vertices = mesh.geometry.index_map().size_global, mesh.topology.index_map(0).size_global
    assert len(X) == len(c) == nodes > vertices
    off = np.abs(c - X[:, 0])
    assert np.count_nonzero(off < 1e-14) == vertices, (np.count_nonzero(off < 1e-14), vertices)
    assert 0 < off.max() < 0.25**2  # the P2 geometry's bulge over a chord of length ~ h


def test_read_summary_takes_the_last_resumed_part(tmp_path):
    """A resumed run's figures use its last summary (the whole run's pulses and t_final)."""
    import json
    from shellwave.driver.io import read_summary
    (tmp_path / "summary.json").write_text(json.dumps({"t_final": 300.0}))
    assert read_summary(tmp_path)["t_final"] == 300.0
    for step, t in ((933, 1400.0), (300, 850.0)):
        (tmp_path / f"summary-resume-{step:06d}.json").write_text(json.dumps({"t_final": t}))
    assert read_summary(tmp_path)["t_final"] == 1400.0
