"""Run output: a folder per run with XDMF time series and a summary.json.

Layout of a run folder::

    fields.xdmf / fields.h5     time series of the run's fields (open in ParaView)
    arrival.xdmf / arrival.h5   per-node first arrival times (crossing and peak)
    summary.json                parameters, mesh, dofs, ranks, wall time per phase, diagnostics
    diagnostics.csv             scalar time series (t, total concentration, ...)

Fields are interpolated to the geometry degree because XDMFFile.write_function needs
equal degrees. Nothing is ever overwritten silently: an existing non-empty folder is an
error unless the caller asks for ``overwrite``.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
from dolfinx import fem
from dolfinx.io import XDMFFile
from mpi4py import MPI

from shellwave.errors import InputError, SolverError


def next_free_dir(base: Path) -> Path:
    """``base-001``, ``base-002``, ... : the first that does not exist."""
    i = 1
    while True:
        p = base.with_name(f"{base.name}-{i:03d}")
        if not p.exists():
            return p
        i += 1


# run folders this process created (rank 0): an input error found after that removes them if
# they are still empty (cli), so a refused run leaves nothing behind
CREATED: list[Path] = []


def remove_empty_created() -> None:
    while CREATED:
        p = CREATED.pop()
        if p.is_dir() and not any(p.iterdir()):
            p.rmdir()


def prepare_output_dir(comm: MPI.Comm, path: str | Path | None, default_base: Path,
                       overwrite: bool = False) -> Path:
    """Choose and create the run folder on rank 0; every rank gets the same path."""
    err, out = None, None
    if comm.rank == 0:
        if path is None:
            out = next_free_dir(default_base)
        else:
            out = Path(path)
            if out.exists() and not out.is_dir():
                err = f"--out: '{out}' exists and is not a folder"
            elif out.exists() and any(out.iterdir()) and not overwrite:
                err = f"--out: '{out}' is not empty; choose another folder or pass --overwrite"
        if err is None:
            try:
                if not out.exists():
                    CREATED.append(out)
                out.mkdir(parents=True, exist_ok=True)
            except OSError as e:  # reported on every rank: the others wait in the bcast
                err = f"--out: cannot create '{out}': {e.strerror}"
    err, out = comm.bcast((err, out), root=0)
    if err:
        raise InputError(err)
    return out


def _geometry_space(f: fem.Function) -> fem.FunctionSpace:
    mesh = f.function_space.mesh
    shape = f.function_space.value_shape
    return fem.functionspace(mesh, ("Lagrange", mesh.geometry.cmaps[0].degree, shape))


class FieldWriter:
    """XDMF time series of several Functions in one file, at the geometry degree."""

    def __init__(self, path: Path, mesh, functions: list[fem.Function]):
        self.file = XDMFFile(mesh.comm, str(path), "w")
        self.file.write_mesh(mesh)
        self.pairs = []
        for f in functions:
            space = _geometry_space(f)
            if space.element == f.function_space.element:
                self.pairs.append((f, f))
            else:
                g = fem.Function(space, name=f.name)
                self.pairs.append((f, g))

    def write(self, t: float) -> None:
        comm = self.file.comm
        for f, g in self.pairs:
            if not comm.allreduce(bool(np.all(np.isfinite(f.x.array))), op=MPI.LAND):
                raise SolverError(f"refusing to write non-finite values of '{f.name}' at t={t:.6g}")
            if g is not f:
                g.interpolate(f)
            self.file.write_function(g, t)

    def close(self) -> None:
        self.file.close()


def write_json(comm: MPI.Comm, path: Path, data: dict) -> None:
    """Rank 0 writes; collective, so the file exists on return on every rank (another rank
    reads summary.json right after a run)."""
    if comm.rank == 0:
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")
        os.replace(tmp, path)
    comm.barrier()


def write_csv(comm: MPI.Comm, path: Path, header: list[str], rows: list[list[float]]) -> None:
    if comm.rank == 0:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)
    comm.barrier()


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")


def read_summary(run: Path) -> dict:
    """A finished run's summary: that of its last resumed part (summary-resume-NNNNNN.json, the
    largest NNNNNN: the firing times, pulses and ranges of the whole run; its wall times are
    that part's), else summary.json."""
    run = Path(run)
    resumed = sorted(run.glob("summary-resume-[0-9]*.json"), key=lambda p: int(p.stem.rsplit("-", 1)[1]))
    return json.loads((resumed[-1] if resumed else run / "summary.json").read_text())


# a 6-node triangle as XDMF's Triangle_6 stores it (vertices 0-2, then the midside nodes of
# edges 01, 12, 20: not DOLFINx's own order) as 4 linear ones
TRIANGLE6_SPLIT = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])


def linear_triangles(cells: np.ndarray) -> np.ndarray:
    """(k, 3) linear triangles of a written mesh's topology: 3-node cells as they are, 6-node
    cells each split into 4 at its midside nodes."""
    return cells[:, TRIANGLE6_SPLIT].reshape(-1, 3) if cells.shape[1] == 6 else cells[:, :3]


def read_series(h5: Path, name: str) -> tuple[np.ndarray, list[float], list[np.ndarray]]:
    """Node coordinates, times and values of one function of an XDMF/HDF5 time series
    written by FieldWriter (serial reading, e.g. on rank 0 of a demo)."""
    import h5py

    with h5py.File(h5, "r") as f:
        X = f["Mesh/mesh/geometry"][:]
        g = f[f"Function/{name}"]
        keys = sorted(g, key=lambda k: float(k.replace("_", ".")))
        return X, [float(k.replace("_", ".")) for k in keys], [g[k][:] for k in keys]
