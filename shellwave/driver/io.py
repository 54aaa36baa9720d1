"""Run output: a folder per run with XDMF files of its fields and a summary.json.

Layout of a run folder::

    fields.xdmf                 time series of the run's fields, one grid per output time with all
                                of them (c, v/w, u, p); open in ParaView with the Xdmf3 reader
    fields/mesh.h5              its mesh: /geometry (N, 3), /topology (M, 6) (Triangle_6 on P2 geometry)
    fields/NNNNNN.h5            one file per output time: /c (N,), /u (N, 3), ... ; attribute t
    arrival.xdmf / arrival.h5   one static grid: per-node first arrival times arrival_crossing and
                                arrival_peak (NaN where the wave never arrived), mesh included
    paraview-pipeline.py        written by ``shellwave paraview DIR``: the ParaView pipeline
    summary.json                parameters, mesh, dofs, ranks, wall time per phase, diagnostics
    diagnostics.csv             scalar time series (t, total concentration, ...)

Values are at the geometry's nodes (a field of another degree is interpolated to it), nodes in
the mesh's input order, so 1 and 2 ranks write equal files. Writing is crash-safe: after each
output time a ``kill -9`` leaves a readable series of what was written (shellwave.driver.series,
which writes and reads these files; ``read_series``, ``read_static``, ``read_mesh`` here too).
A resumed run continues the same fields.xdmf (``FieldWriter(..., resume_at=t)``). A write that
fails (a full disk) raises one OutputError naming the file. Nothing is ever overwritten
silently: an existing non-empty folder is an error unless the caller asks for ``overwrite``.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
from mpi4py import MPI

from shellwave.errors import InputError, OutputError
from shellwave.driver.series import (FieldWriter, field_names, read_index, read_mesh, read_series,  # noqa: F401
                                     read_static, write_static)
from shellwave.driver.series import os_reason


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
                # every folder mkdir will create, outermost first (results/ too): pop() removes the deepest
                CREATED.extend(reversed([p for p in (out, *out.absolute().parents) if not p.exists()]))
                out.mkdir(parents=True, exist_ok=True)
            except OSError as e:  # reported on every rank: the others wait in the bcast
                err = f"--out: cannot create '{out}': {e.strerror}"
    err, out = comm.bcast((err, out), root=0)
    if err:
        raise InputError(err)
    return out


def write_json(comm: MPI.Comm, path: Path, data: dict) -> None:
    """Rank 0 writes; collective, so the file exists on return on every rank (another rank
    reads summary.json right after a run)."""
    err = None
    if comm.rank == 0:
        tmp = path.with_suffix(".json.tmp")
        try:
            tmp.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")
            os.replace(tmp, path)
        except OSError as e:
            err = f"cannot write '{path}': {os_reason(e)}"
    _raise_everywhere(comm, err)


def write_csv(comm: MPI.Comm, path: Path, header: list[str], rows: list[list[float]]) -> None:
    err = None
    if comm.rank == 0:
        try:
            with open(path, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                w.writerows(rows)
        except OSError as e:
            err = f"cannot write '{path}': {os_reason(e)}"
    _raise_everywhere(comm, err)


def _raise_everywhere(comm: MPI.Comm, err: str | None) -> None:
    """Rank 0's output error on every rank (also the barrier the callers rely on)."""
    err = comm.bcast(err, root=0)
    if err:
        raise OutputError(err)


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
    path = resumed[-1] if resumed else run / "summary.json"
    try:
        return json.loads(path.read_text())
    except OSError as e:
        raise InputError(f"{path}: cannot read ({os_reason(e)})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None


# a 6-node triangle as XDMF's Triangle_6 stores it (vertices 0-2, then the midside nodes of
# edges 01, 12, 20: not DOLFINx's own order) as 4 linear ones
TRIANGLE6_SPLIT = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])


def linear_triangles(cells: np.ndarray) -> np.ndarray:
    """(k, 3) linear triangles of a written mesh's topology: 3-node cells as they are, 6-node
    cells each split into 4 at its midside nodes."""
    return cells[:, TRIANGLE6_SPLIT].reshape(-1, 3) if cells.shape[1] == 6 else cells[:, :3]
