"""Field output (shellwave.driver.series): one grid per output time with every field, the mesh
DOLFINx has, equal files on 1 and 2 ranks, crash safety, resumed series, static arrival files
with NaN, a full disk as one error. Read back with independent readers (meshio, xml + h5py)."""

import errno
import os
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI

from shellwave.driver import series
from shellwave.driver.series import FieldWriter, read_index, read_series, read_static, write_static
from shellwave.errors import OutputError


def _functions(mesh):
    """c: P1 (written at the geometry's degree), u: P2 vector, set per node from the node's input
    index (so equal on any partition, bitwise)."""
    V1 = fem.functionspace(mesh, ("Lagrange", 1))
    W = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
    c, u = fem.Function(V1, name="c"), fem.Function(W, name="u")
    return c, u


def _set(c, u, k):
    mesh = u.function_space.mesh
    c.interpolate(lambda x: x[0] + k)
    inp = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    dofs = np.asarray(u.function_space.dofmap.list)
    vals = u.x.array.reshape(-1, 3)
    node = inp[np.asarray(mesh.geometry.dofmaps[0])]
    vals[dofs] = (np.sin(node + k)[..., None] * np.array([1.0, 2.0, 3.0])) * 1e-2
    u.x.scatter_forward()


def _write(path, mesh, steps=(0.0, 0.5, 1.0), **kw):
    c, u = _functions(mesh)
    w = FieldWriter(path, mesh, [c, u], **kw)
    for k, t in enumerate(steps):
        _set(c, u, k)
        w.write(t)
    w.close()
    return c, u


def _dolfinx_nodes(mesh):
    """DOLFINx's geometry (all ranks' owned nodes) ordered by input index, on every rank."""
    geo = mesh.geometry
    n = geo.index_map().size_local
    parts = mesh.comm.allgather((np.asarray(geo.input_global_indices)[:n], geo.x[:n]))
    ids = np.concatenate([p[0] for p in parts])
    return np.concatenate([p[1] for p in parts])[np.argsort(ids)]


@pytest.mark.parallel
def test_each_step_is_one_grid_with_every_field_on_the_dolfinx_mesh(sphere_p2, shared_tmp):
    import meshio
    mesh = sphere_p2.mesh
    path = shared_tmp / "fields.xdmf"
    _write(path, mesh)
    X_dolfinx = _dolfinx_nodes(mesh)
    cells_global = mesh.topology.index_map(2).size_global
    if mesh.comm.rank == 0:
        # plain xml + h5py: a temporal collection of uniform grids, each with c and u on one mesh
        root = ET.parse(path).getroot()
        coll = root.find("Domain/Grid")
        assert coll.get("GridType") == "Collection" and coll.get("CollectionType") == "Temporal"
        grids = coll.findall("Grid")
        assert [float(g.find("Time").get("Value")) for g in grids] == [0.0, 0.5, 1.0]
        for g in grids:
            assert g.find("Topology").get("TopologyType") == "Triangle_6"
            assert [a.get("Name") for a in g.findall("Attribute")] == ["c", "u"]
            assert g.find("Geometry/DataItem").text == "fields/mesh.h5:/geometry"
        with h5py.File(shared_tmp / "fields" / "mesh.h5") as h:
            X, cells = h["geometry"][()], h["topology"][()]
        # the mesh DOLFINx has: its nodes, its cells, curved P2 edges in XDMF's node order
        assert np.array_equal(X, X_dolfinx) and cells.shape == (cells_global, 6)
        assert np.abs(np.linalg.norm(X, axis=1) - 1).max() < 1e-12            # nodes on the unit sphere
        for mid, (i, j) in zip((3, 4, 5), ((0, 1), (1, 2), (2, 0))):          # midside node of edge ij
            gap = np.linalg.norm(X[cells[:, mid]] - 0.5 * (X[cells[:, i]] + X[cells[:, j]]), axis=1)
            assert gap.max() < 0.05, (mid, gap.max())                          # the bulge, not another node
        # meshio's TimeSeriesReader sees both fields at every step (it saw only the last before)
        with meshio.xdmf.TimeSeriesReader(path) as r:
            pts, blocks = r.read_points_cells()
            assert np.array_equal(pts, X) and blocks[0].type == "triangle6"
            for k in range(r.num_steps):
                t, pd, _ = r.read_data(k)
                assert set(pd) == {"c", "u"} and pd["u"].shape == (len(X), 3) and pd["c"].shape == (len(X),)
                # c = x + k interpolated from P1: exact at the vertices, the chord's mean at the midside nodes
                vert = np.unique(cells[:, :3])
                assert np.abs(pd["c"][vert] - (X[vert, 0] + k)).max() < 1e-13
        Xs, times, c = read_series(path, "c")
        assert np.array_equal(Xs, X) and times == [0.0, 0.5, 1.0] and len(c) == 3


@pytest.mark.parallel
def test_one_and_two_ranks_write_equal_files(comm, shared_tmp):
    """The same mesh written from COMM_WORLD and from one rank: the index and the mesh and u
    (set per input node) files are bitwise equal; c, interpolated per cell, to round-off."""
    from shellwave.geometry import meshes
    world = shared_tmp / "world"
    _write(world / "fields.xdmf", meshes.build("sphere", size=0.4, order=2, comm=comm).mesh)
    if comm.rank == 0:
        one = shared_tmp / "one"
        _write(one / "fields.xdmf", meshes.build("sphere", size=0.4, order=2, comm=MPI.COMM_SELF).mesh)
        assert (world / "fields.xdmf").read_bytes() == (one / "fields.xdmf").read_bytes()
        names = sorted(p.name for p in (one / "fields").iterdir())
        assert names == sorted(p.name for p in (world / "fields").iterdir()) == ["000000.h5", "000001.h5",
                                                                                "000002.h5", "mesh.h5"]
        for name in names:
            with h5py.File(world / "fields" / name) as a, h5py.File(one / "fields" / name) as b:
                assert set(a) == set(b)
                for k in a:
                    if k == "c":
                        assert np.abs(a[k][()] - b[k][()]).max() < 1e-14
                    else:
                        assert np.array_equal(a[k][()], b[k][()]), (name, k)
    comm.barrier()


def test_interrupted_write_keeps_the_steps_before(sphere_p2, tmp_path, monkeypatch):
    """Dying between a step's data file and the index (or inside the data file) leaves the
    series of the steps done, readable; the half-written step is not in it."""
    c, u = _functions(sphere_p2.mesh)
    w = FieldWriter(tmp_path / "fields.xdmf", sphere_p2.mesh, [c, u])
    for k in range(2):
        _set(c, u, k)
        w.write(float(k))

    def die(*a, **kw):
        raise KeyboardInterrupt  # not an OSError: as if the process stopped here
    monkeypatch.setattr(series, "_write_text", die)                  # the data file written, the index not
    with pytest.raises(KeyboardInterrupt):
        w.write(2.0)
    monkeypatch.undo()
    real = series._write_h5

    def half(path, data, attrs=None):                                 # dies inside the data file
        real(path.with_name(path.name + ".tmp"), {"c": data["c"]})
        raise KeyboardInterrupt
    monkeypatch.setattr(series, "_write_h5", half)
    with pytest.raises(KeyboardInterrupt):
        w.write(3.0)
    X, times, U = read_series(tmp_path / "fields.xdmf", "u")
    assert times == [0.0, 1.0] and all(v.shape == (len(X), 3) for v in U)


KILLED = r"""
import sys, time
import shellwave
from pathlib import Path
from dolfinx import fem
from shellwave.geometry import meshes
from shellwave.driver.series import FieldWriter
mesh = meshes.build("sphere", size=0.25, order=2).mesh
c = fem.Function(fem.functionspace(mesh, ("Lagrange", 2)), name="c")
u = fem.Function(fem.functionspace(mesh, ("Lagrange", 2, (3,))), name="u")
w = FieldWriter(Path(sys.argv[1]), mesh, [c, u])
for k in range(100000):
    c.x.array[:] = k
    u.x.array[:] = k
    w.write(float(k))
    print(k, flush=True)
"""


def test_kill_9_leaves_a_readable_series(tmp_path):
    """A process writing steps as fast as it can, killed with SIGKILL after 5 steps: every step
    whose write had returned is in the series, and readable."""
    path = tmp_path / "fields.xdmf"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    p = subprocess.Popen([sys.executable, "-c", KILLED, str(path)], stdout=subprocess.PIPE, text=True, env=env)
    for line in p.stdout:
        if int(line) == 4:
            os.kill(p.pid, signal.SIGKILL)
            break
    p.wait(timeout=60)
    assert p.returncode == -signal.SIGKILL
    X, times, c = read_series(path, "c")
    _, _, u = read_series(path, "u")
    assert len(times) >= 5 and times == [float(k) for k in range(len(times))]
    assert all(np.all(ck == k) for k, ck in enumerate(c)) and all(np.all(uk == k) for k, uk in enumerate(u))


@pytest.mark.parallel
def test_resume_continues_the_series(sphere_p2, shared_tmp):
    """resume_at=t: one series with what was written up to t; later entries (and files) dropped."""
    mesh = sphere_p2.mesh
    path = shared_tmp / "fields.xdmf"
    _write(path, mesh, steps=(0.0, 1.0, 2.0, 3.0))
    if mesh.comm.rank == 0:  # what a killed run leaves: a step written but not indexed, a half-written one
        (shared_tmp / "fields" / "000004.h5").write_bytes(b"")
        (shared_tmp / "fields" / "000005.h5.tmp").write_bytes(b"")
    mesh.comm.barrier()
    c, u = _functions(mesh)
    w = FieldWriter(path, mesh, [c, u], resume_at=1.0)
    for k, t in ((7, 1.5), (8, 2.5)):
        _set(c, u, k)
        w.write(t)
    if mesh.comm.rank == 0:
        import meshio
        _, times, U = read_series(path, "u")
        assert times == [0.0, 1.0, 1.5, 2.5]
        with meshio.xdmf.TimeSeriesReader(path) as r:
            r.read_points_cells()
            assert r.num_steps == 4 and np.array_equal(r.read_data(3)[1]["u"], U[3])
        assert sorted(p.name for p in (shared_tmp / "fields").iterdir()) == [
            "000000.h5", "000001.h5", "000002.h5", "000003.h5", "mesh.h5"]
        assert [s.fields["u"][0].rsplit("/", 1)[1] for s in read_index(path)] == [
            "000000.h5", "000001.h5", "000002.h5", "000003.h5"]
    mesh.comm.barrier()
    # a new (not resumed) series at the same path replaces the old one
    _write(path, mesh, steps=(0.0,))
    assert read_series(path, "c")[1] == [0.0]


@pytest.mark.parallel
def test_arrival_is_one_static_grid_with_nan_where_never_reached(sphere_p2, shared_tmp):
    from shellwave.driver.diagnostics import ArrivalTimes
    mesh = sphere_p2.mesh
    V = fem.functionspace(mesh, ("Lagrange", 2))
    z = V.tabulate_dof_coordinates()[:, 2]
    arr = ArrivalTimes(V, 0.5)
    for n in range(4):
        arr.update(0.1 * n, np.where(z > 0.5 - 0.3 * n, 1.0, 0.0))  # reaches z > -0.4 only
    # as the run loop writes it
    for name, write in (("arrival.xdmf", lambda p: write_static(p, mesh, list(arr.as_functions()), 0.3)),):
        write(shared_tmp / name)
        if mesh.comm.rank == 0:
            root = ET.parse(shared_tmp / name).getroot()
            grids = root.findall("Domain/Grid")
            assert len(grids) == 1 and grids[0].get("GridType") == "Uniform" and grids[0].find("Time") is None
            assert [a.get("Name") for a in grids[0].findall("Attribute")] == ["arrival_crossing", "arrival_peak"]
            X, a = read_static(shared_tmp / name, "arrival_crossing")
            assert np.all(np.isnan(a[X[:, 2] < -0.45])) and np.all(a[X[:, 2] > -0.35] >= 0)
            assert not (a == -1).any()
            import meshio
            m = meshio.read(shared_tmp / name)
            assert set(m.point_data) == {"arrival_crossing", "arrival_peak"}
    mesh.comm.barrier()


def test_disk_full_is_one_output_error(sphere_p2, tmp_path, capfd):
    """A real ENOSPC (the step file's temporary name a link to /dev/full): one OutputError
    naming the file, nothing printed (no HDF5 error stack); the series before stays readable."""
    c, u = _functions(sphere_p2.mesh)
    w = FieldWriter(tmp_path / "fields.xdmf", sphere_p2.mesh, [c, u])
    w.write(0.0)
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    (tmp_path / "fields" / "000001.h5.tmp").symlink_to("/dev/full")
    capfd.readouterr()
    with pytest.raises(OutputError) as e:
        w.write(1.0)
    out, err = capfd.readouterr()
    assert str(e.value) == f"cannot write '{tmp_path / 'fields' / '000001.h5'}': No space left on device"
    assert out == "" and err == ""
    assert read_series(tmp_path / "fields.xdmf", "c")[1] == [0.0]


def test_disk_full_in_a_run_is_one_line(tmp_path, capfd, monkeypatch):
    """A rigid run whose field output hits a full disk stops with one line (status 1), not
    HDF5 error stacks and an abort."""
    from conftest import cli_in_process
    real = series._write_h5
    calls = []

    def full(path, data, attrs=None):
        calls.append(path)
        if len(calls) == 3:  # the mesh, the first step, then the disk is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, data, attrs)
    monkeypatch.setattr(series, "_write_h5", full)
    r = cli_in_process(capfd, "-q", "run", "telegraph-sphere", "--set", "mesh.size=0.4", "--set", "time.t_end=0.2",
                       "--set", "output.every=5", "--out", tmp_path / "run")
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines() == [
        f"shellwave: error: cannot write '{tmp_path / 'run' / 'fields' / '000001.h5'}': No space left on device"]
    assert "HDF5" not in r.stdout + r.stderr
