"""Field output ParaView, meshio and h5py read alike, written so that a killed run keeps what it wrote.

A time series ``NAME.xdmf`` (``FieldWriter``) is an XDMF 3 index over HDF5 files in the folder
``NAME/`` beside it::

    fields.xdmf              the index: one temporal collection, one grid per output time
    fields/mesh.h5           /geometry (N, 3) node coordinates, /topology (M, 3 or 6) cells
    fields/000000.h5 ...     one file per output time: a dataset per field, /c (N,), /u (N, 3), ...

Every grid holds all written fields on the same mesh (Triangle_6 for P2 geometry, XDMF's node
order: vertices, then the midside nodes of edges 01, 12, 20), values at the geometry's nodes.
Nodes are in the mesh's input order (``geometry.input_global_indices``) and cells in their
original order, so 1 and 2 ranks write the same files. Rank 0 writes (h5py, serial) what the
ranks gathered to it.

Crash safety: a step's file is written under a temporary name, fsync'ed and renamed, and only
then the index is rewritten (temporary name, fsync, ``os.replace``): after ``write(t)`` returns,
a ``kill -9`` leaves a readable series of every step written so far; a step being written when
the process dies is not in the index. ``resume_at=t`` continues the existing series (entries
with a later time are dropped, their files removed: they are recomputed).

A static file ``NAME.xdmf`` + ``NAME.h5`` (``write_static``): one grid, no time collection, the
mesh and the fields in one HDF5 file, the time as its attribute ``t`` (``arrival.xdmf``: NaN where
the wave never arrived).

Any OSError on the way (a full disk, a removed folder) becomes one :class:`OutputError` naming
the file, raised on every rank.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from xml.sax.saxutils import quoteattr
from pathlib import Path

import numpy as np
from dolfinx import fem
from mpi4py import MPI

from shellwave.errors import InputError, OutputError, SolverError

# DOLFINx's node order of a cell -> XDMF's (Triangle_6: midside nodes of edges 01, 12, 20;
# DOLFINx/basix number the edges 12, 02, 01)
_TO_XDMF = {3: ("Triangle", [0, 1, 2]), 6: ("Triangle_6", [0, 1, 2, 5, 3, 4])}


def os_reason(e: OSError) -> str:
    """The reason of an OSError in a few words (h5py's carry it inside a long message)."""
    if e.errno:
        return os.strerror(e.errno)
    m = re.search(r"error message = '([^']*)'", str(e))
    if m:
        return m.group(1)
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(path: Path, write, mode: str = "wb") -> None:
    """Write ``path`` atomically: ``write(file)`` into a temporary name, flushed to disk and
    renamed, so a kill leaves the old file or the new one, never a part."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


def _write_h5(path: Path, datasets: dict[str, np.ndarray], attrs: dict | None = None) -> None:
    import h5py

    def write(fh):
        with h5py.File(fh, "w") as h:
            for k, v in datasets.items():
                h.create_dataset(k, data=v)
            for k, v in (attrs or {}).items():
                h.attrs[k] = v
    write_atomic(path, write)


def _write_text(path: Path, text: str) -> None:
    write_atomic(path, lambda fh: fh.write(text), mode="w")


class MeshLayout:
    """The mesh gathered on rank 0 in partition-independent order (nodes by input index, cells
    by original index), and how each rank's nodal values join it. Collective."""

    def __init__(self, mesh):
        self.comm = comm = mesh.comm
        geo = mesh.geometry
        n_own = geo.index_map().size_local
        n_cells = mesh.topology.index_map(2).size_local
        inp = np.asarray(geo.input_global_indices, dtype=np.int64)
        dm = np.asarray(geo.dofmaps[0])
        self.geo_dofmap = dm              # all local cells (owned and ghost)
        self.n_own, self.n_local = n_own, len(geo.x)
        if dm.shape[1] not in _TO_XDMF:
            raise InputError(f"output: cells of {dm.shape[1]} nodes cannot be written (triangles of 3 or 6)")
        self.cell_type, perm = _TO_XDMF[dm.shape[1]]
        orig = np.asarray(mesh.topology.original_cell_index[:n_cells], dtype=np.int64)
        parts = comm.gather((inp[:n_own], geo.x[:n_own], orig, inp[dm[:n_cells]]), root=0)
        self.X = self.cells = self.order = None
        if comm.rank == 0:
            ids = np.concatenate([p[0] for p in parts])
            self.order = np.argsort(ids, kind="stable")
            sorted_ids = ids[self.order]
            self.X = np.concatenate([p[1] for p in parts])[self.order].astype(np.float64)
            corig = np.concatenate([p[2] for p in parts])
            cnodes = np.concatenate([p[3] for p in parts])
            cells = np.searchsorted(sorted_ids, cnodes)[np.argsort(corig, kind="stable")]
            self.cells = np.ascontiguousarray(cells[:, perm]).astype(np.int64)

    def gather(self, g: fem.Function) -> np.ndarray | None:
        """Values of ``g`` (a Function of the geometry's degree) at the nodes, in file order, on
        rank 0 ((N,) or (N, k)); None elsewhere. Collective."""
        V = g.function_space
        bs = V.dofmap.index_map_bs
        vals = np.zeros((self.n_local, bs))
        vals[self.geo_dofmap] = g.x.array.reshape(-1, bs)[np.asarray(V.dofmap.list)]
        parts = self.comm.gather(vals[:self.n_own], root=0)
        if self.comm.rank != 0:
            return None
        out = np.concatenate(parts)[self.order]
        return out[:, 0].copy() if len(V.value_shape) == 0 else out


def _geometry_space(f: fem.Function) -> fem.FunctionSpace:
    mesh = f.function_space.mesh
    shape = f.function_space.value_shape
    return fem.functionspace(mesh, ("Lagrange", mesh.geometry.cmaps[0].degree, shape))


def _at_geometry_degree(functions: list[fem.Function]) -> list[tuple[fem.Function, fem.Function]]:
    pairs = []
    for f in functions:
        space = _geometry_space(f)
        if space.element == f.function_space.element:
            pairs.append((f, f))
        else:
            pairs.append((f, fem.Function(space, name=f.name)))
    return pairs


def _check_finite(comm: MPI.Comm, pairs, t: float, nan_ok: bool = False) -> None:
    """SolverError on every rank if a function holds a non-finite value (``nan_ok``: only ±inf
    is refused)."""
    for f, _ in pairs:
        a = f.x.array
        ok = not np.isinf(a).any() if nan_ok else bool(np.all(np.isfinite(a)))
        if not comm.allreduce(ok, op=MPI.LAND):
            raise SolverError(f"refusing to write non-finite values of '{f.name}' at t={t:.6g}")


def _gathered(layout: MeshLayout, pairs) -> dict[str, np.ndarray]:
    """Each function's values at the nodes in file order on rank 0 (None elsewhere). Collective."""
    out = {}
    for f, g in pairs:
        if g is not f:
            g.interpolate(f)
        g.x.scatter_forward()
        out[f.name] = layout.gather(g)
    return out


def _collective(comm: MPI.Comm, err: str | None) -> None:
    """Raise rank 0's output error on every rank."""
    err = comm.bcast(err, root=0)
    if err:
        raise OutputError(err)


# ---------------------------------------------------------------------------------------- XML

def _data_item(parent, ref: str, shape: tuple, dtype) -> None:
    kind = "Int" if np.issubdtype(dtype, np.integer) else "Float"
    ET.SubElement(parent, "DataItem", Dimensions=" ".join(str(s) for s in shape), Format="HDF",
                  NumberType=kind, Precision=str(np.dtype(dtype).itemsize)).text = ref


def _grid(parent, name: str, mesh_file: str, X_shape, cells_shape, cell_type: str,
          fields: list[tuple[str, str, tuple]]) -> ET.Element:
    g = ET.SubElement(parent, "Grid", Name=name, GridType="Uniform")
    top = ET.SubElement(g, "Topology", TopologyType=cell_type, NumberOfElements=str(cells_shape[0]),
                        NodesPerElement=str(cells_shape[1]))
    _data_item(top, f"{mesh_file}:/topology", cells_shape, np.int64)
    geo = ET.SubElement(g, "Geometry", GeometryType="XYZ")
    _data_item(geo, f"{mesh_file}:/geometry", X_shape, np.float64)
    for fname, ref, shape in fields:
        kind = "Scalar" if len(shape) == 1 else "Vector" if shape[1] == 3 else "Matrix"
        a = ET.SubElement(g, "Attribute", Name=fname, AttributeType=kind, Center="Node")
        _data_item(a, ref, shape, np.float64)
    return g


def _xml(domain_children) -> str:
    root = ET.Element("Xdmf", Version="3.0")
    dom = ET.SubElement(root, "Domain")
    domain_children(dom)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# ------------------------------------------------------------------------------------- writers

class FieldWriter:
    """A time series of several Functions in ``path`` (an .xdmf file) and the folder beside it,
    at the geometry's degree; one grid per :meth:`write` holding them all. Collective.

    ``resume_at=t``: continue the series already in ``path``, dropping its entries after ``t``
    (a resumed run recomputes them); without it an earlier series at ``path`` is replaced."""

    def __init__(self, path: Path, mesh, functions: list[fem.Function], *, resume_at: float | None = None):
        self.path = Path(path)
        self.comm = mesh.comm
        self.folder = self.path.with_suffix("")
        self.pairs = _at_geometry_degree(functions)
        self.layout = MeshLayout(mesh)
        self.steps: list[tuple[float, str]] = []   # (t, file name in the folder), rank 0
        self._texts: dict[tuple[float, str], str] = {}
        self.next = 0
        err = None
        if self.comm.rank == 0:
            try:
                err = self._start(resume_at)
            except OSError as e:
                err = f"cannot write '{getattr(e, 'filename', None) or self.folder}': {os_reason(e)}"
        _collective(self.comm, err)

    def _start(self, resume_at: float | None) -> str | None:
        mesh_file = self.folder / "mesh.h5"
        if resume_at is not None and self.path.is_file():
            try:
                steps = [(s.t, Path(s.fields[next(iter(s.fields))][0]).name) for s in read_index(self.path)
                         if s.fields]
            except InputError as e:
                return f"resume: {e}"
            self.steps = [(t, f) for t, f in steps if t <= resume_at]
            self.next = 1 + max((int(Path(f).stem) for _, f in self.steps if Path(f).stem.isdigit()), default=-1)
            self.folder.mkdir(parents=True, exist_ok=True)
            if not mesh_file.is_file():
                _write_h5(mesh_file, {"geometry": self.layout.X, "topology": self.layout.cells})
            self._write_index()
            keep = {f for _, f in self.steps} | {"mesh.h5"}
            for p in list(self.folder.glob("*.h5")) + list(self.folder.glob("*.tmp")):
                if p.name not in keep:  # recomputed steps, a step a killed run was writing
                    p.unlink()
            return None
        # a new series: nothing of an earlier one at this path stays
        if self.path.exists():
            self.path.unlink()
        if self.folder.is_dir():
            for p in list(self.folder.glob("*.h5")) + list(self.folder.glob("*.tmp")):
                p.unlink()
        self.folder.mkdir(parents=True, exist_ok=True)
        _write_h5(mesh_file, {"geometry": self.layout.X, "topology": self.layout.cells})
        return None

    def write(self, t: float) -> None:
        """Append the functions' values at time ``t``; refuses non-finite values (SolverError)."""
        _check_finite(self.comm, self.pairs, t)
        data = _gathered(self.layout, self.pairs)
        err = None
        if self.comm.rank == 0:
            name = f"{self.next:06d}.h5"
            target = self.folder / name
            try:
                _write_h5(target, data, {"t": float(t)})
                target = self.path
                self.steps.append((float(t), name))
                try:
                    self._write_index()
                except OSError:
                    self.steps.pop()
                    raise
                self.next += 1
            except OSError as e:
                err = f"cannot write '{target}': {os_reason(e)}"
        _collective(self.comm, err)

    def _grid_text(self, t: float, name: str) -> str:
        """One step's grid as XML text, made once (the index is rewritten at every step)."""
        if (t, name) not in self._texts:
            X_shape, c_shape, folder = self.layout.X.shape, self.layout.cells.shape, self.folder.name
            shapes = {f.name: (X_shape[0],) + tuple(f.function_space.value_shape) for f, _ in self.pairs}
            g = _grid(ET.Element("Grid"), f"{self.path.stem}-{Path(name).stem}", f"{folder}/mesh.h5", X_shape,
                      c_shape, self.layout.cell_type, [(k, f"{folder}/{name}:/{k}", s) for k, s in shapes.items()])
            g.insert(0, ET.Element("Time", Value=repr(float(t))))
            ET.indent(g, level=3)
            self._texts[(t, name)] = "      " + ET.tostring(g, encoding="unicode").strip() + "\n"
        return self._texts[(t, name)]

    def _write_index(self) -> None:
        name = quoteattr(self.path.stem)
        _write_text(self.path, '<?xml version="1.0"?>\n<Xdmf Version="3.0">\n  <Domain>\n'
                    f'    <Grid Name={name} GridType="Collection" CollectionType="Temporal">\n'
                    + "".join(self._grid_text(t, f) for t, f in self.steps)
                    + "    </Grid>\n  </Domain>\n</Xdmf>\n")

    def close(self) -> None:
        """Nothing is held open between writes; kept for the drivers' call shape."""


def _write_static(path: Path, layout: MeshLayout, data: dict[str, np.ndarray], t: float | None) -> None:
    path = Path(path)
    err = None
    if layout.comm.rank == 0:
        h5 = path.with_suffix(".h5")
        target = h5
        try:
            _write_h5(h5, {"geometry": layout.X, "topology": layout.cells, **data},
                      {"t": float(t)} if t is not None else None)
            target = path

            # the time only as the HDF5 file's attribute t: an XDMF Information element would stop meshio
            _write_text(path, _xml(lambda dom: _grid(dom, path.stem, h5.name, layout.X.shape, layout.cells.shape,
                                                     layout.cell_type,
                                                     [(k, f"{h5.name}:/{k}", v.shape) for k, v in data.items()])))
        except OSError as e:
            err = f"cannot write '{target}': {os_reason(e)}"
    _collective(layout.comm, err)


def write_static(path: Path, mesh, functions: list[fem.Function], t: float | None = None) -> None:
    """``path`` (.xdmf) and ``path.with_suffix('.h5')``: one grid, no time, with all ``functions``
    at the geometry's degree; NaN allowed (a value that does not exist), ±inf not. Collective."""
    pairs, layout = _at_geometry_degree(functions), MeshLayout(mesh)
    _check_finite(mesh.comm, pairs, float("nan") if t is None else t, nan_ok=True)
    _write_static(Path(path), layout, _gathered(layout, pairs), t)


# ------------------------------------------------------------------------------------- readers

class Step:
    """One grid of an index: its time (None for a static grid), mesh and fields as (file, dataset)."""

    def __init__(self, t, mesh, fields):
        self.t, self.mesh, self.fields = t, mesh, fields


def _ref(path: Path, item: ET.Element) -> tuple[str, str]:
    if item is None or item.get("Format") != "HDF" or ":" not in (item.text or ""):
        raise InputError(f"{path}: not a shellwave XDMF file (a DataItem that is not an HDF reference)")
    file, dset = item.text.strip().rsplit(":", 1)
    return str(path.parent / file), dset


def read_index(path: Path) -> list[Step]:
    """The grids of an XDMF file written here, in order (a static file: one Step, t None)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise InputError(f"{path}: cannot read ({os_reason(e) if isinstance(e, OSError) else e})") from None
    dom = root.find("Domain")
    if root.tag != "Xdmf" or dom is None:
        raise InputError(f"{path}: not an XDMF file")
    coll = dom.find("Grid[@GridType='Collection']")
    grids = list(coll.findall("Grid")) if coll is not None else list(dom.findall("Grid"))
    out = []
    for g in grids:
        tm = g.find("Time")
        try:
            mesh = (_ref(path, g.find("Geometry/DataItem")), _ref(path, g.find("Topology/DataItem")))
            fields = {a.get("Name"): _ref(path, a.find("DataItem")) for a in g.findall("Attribute")}
            out.append(Step(float(tm.get("Value")) if tm is not None else None, mesh, fields))
        except (TypeError, ValueError) as e:
            raise InputError(f"{path}: not a shellwave XDMF file ({e})") from None
    return out


def _read(ref: tuple[str, str]) -> np.ndarray:
    import h5py
    try:
        with h5py.File(ref[0], "r") as h:
            return h[ref[1]][()]
    except (OSError, KeyError) as e:
        why = os_reason(e) if isinstance(e, OSError) else f"no dataset {ref[1]}"
        raise InputError(f"{ref[0]}: cannot read ({why})") from None


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates (N, 3) and cells (M, 3 or 6, XDMF node order) of an XDMF file written here."""
    steps = read_index(path)
    if not steps:
        raise InputError(f"{path}: no grid written")
    return _read(steps[0].mesh[0]), _read(steps[0].mesh[1])


def field_names(path: Path) -> list[str]:
    """The fields of the first grid."""
    steps = read_index(path)
    return list(steps[0].fields) if steps else []


def read_series(path: Path, name: str) -> tuple[np.ndarray, list[float], list[np.ndarray]]:
    """Node coordinates, times and values (scalars (N,), vectors (N, 3)) of the field ``name`` of a
    series written by FieldWriter (``path``: its .xdmf file; serial reading, e.g. on rank 0)."""
    path = Path(path)
    steps = [s for s in read_index(path) if name in s.fields]
    if not steps:
        raise InputError(f"{path}: no field '{name}'")
    X = _read(steps[0].mesh[0])
    return X, [s.t for s in steps], [_read(s.fields[name]) for s in steps]


def read_static(path: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates and values of ``name`` in a static file (write_static), or at the last
    time of a series."""
    X, _, values = read_series(path, name)
    return X, values[-1]
