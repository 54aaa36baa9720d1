"""Checkpoints: the state a run needs to continue exactly (``shellwave run --resume DIR``),
restartable on any number of ranks.

A state is a nested dict of arrays and plain values (what the steppers' ``snapshot()`` and the
loop's records give). Its nodal arrays (one value, or a block of values, per node of a function
space, with or without ghosts) are gathered to rank 0 and stored once, by node coordinates, so a
run written on N ranks resumes on M: every rank takes its nodes' values back by their
coordinates (a node not found is a different mesh). Arrays of the same length on every rank
that belong to no node set (a few past times) are stored once as they are.

Files, in the run folder's ``checkpoint/``::

    state-NNNNNN.npz    the arrays at step NNNNNN
    manifest.json       step, time, ranks, the arrays file and its SHA-256, the records

Writing is atomic: the arrays go to a temporary name, are flushed to disk and renamed; then the
manifest is replaced the same way; only then is the previous arrays file removed. A kill at any
point leaves the previous or the new checkpoint whole, and :func:`load` refuses anything that
does not match its manifest, with one line naming the problem.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
from mpi4py import MPI

from shellwave.driver.series import write_atomic
from shellwave.errors import InputError

__all__ = ["save", "load", "Layout"]

FORMAT = "shellwave-checkpoint-2"


def _flatten(obj, key: str, arrays: dict):
    """``obj`` with every array replaced by ``{"__array__": key}`` (the array goes to ``arrays``)."""
    if isinstance(obj, np.ndarray):
        arrays[key] = obj
        return {"__array__": key}
    if isinstance(obj, dict):
        return {k: _flatten(v, f"{key}/{k}", arrays) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_flatten(v, f"{key}/{i}", arrays) for i, v in enumerate(obj)]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    return obj


def _unflatten(obj, arrays):
    if isinstance(obj, dict):
        if set(obj) == {"__array__"}:
            return arrays[obj["__array__"]]
        return {k: _unflatten(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unflatten(v, arrays) for v in obj]
    return obj


class Layout:
    """The node sets of a run's function spaces: ``{name: (space, allowed block sizes)}``."""

    def __init__(self, spaces: dict):
        self.sets = {}
        for name, (V, blocks) in spaces.items():
            im = V.dofmap.index_map
            n_own, n_all = im.size_local, im.size_local + im.num_ghosts
            X = V.tabulate_dof_coordinates()[:n_all]
            self.sets[name] = {"own": n_own, "all": n_all, "X": X, "blocks": tuple(blocks), "comm": V.mesh.comm}

    def candidates(self, length: int, part: str) -> set[tuple[str, str, int]]:
        """(node set, part, block size) an array of this length could be on this rank; ``part``
        "all" for an array over owned and ghost nodes (a Function's), "own" for owned ones only."""
        return {(name, part, b) for name, s in self.sets.items() for b in s["blocks"] if length and s[part] * b == length}


def _kind(comm, layout: Layout, length: int, part: str) -> tuple | str:
    """What an array of this (per-rank) length is, agreed by every rank: a nodal kind, or
    "global" (the same length everywhere and no nodal fit on some rank)."""
    cands = comm.allgather(layout.candidates(length, part))
    lengths = comm.allgather(length)
    common = set.intersection(*cands)
    if len(common) == 1:
        return common.pop()
    if len(set(lengths)) == 1 and not common:
        return "global"
    raise ValueError(f"checkpoint: an array of {lengths} entries per rank fits {len(common)} node sets")


def _gather(comm, layout: Layout, kind, a: np.ndarray) -> np.ndarray:
    """A nodal array (..., n·b) of every rank as rank 0's (..., N, b) in the node order of
    the set's gathered coordinates (None on the other ranks)."""
    name, part, b = kind
    s = layout.sets[name]
    n = s["own"]
    lead = a.shape[:-1]
    vals = a.reshape(*lead, -1, b)[..., :n, :]  # owned nodes only: each node once
    parts = comm.gather(vals, root=0)
    return np.concatenate(parts, axis=-2) if comm.rank == 0 else None


def _coords(comm, layout: Layout, name: str):
    s = layout.sets[name]
    parts = comm.gather(s["X"][: s["own"]], root=0)
    return np.concatenate(parts) if comm.rank == 0 else None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save(outdir: Path, state: dict, meta: dict, comm, layout: Layout, owned=lambda key: False) -> None:
    """Write ``state`` (this rank's arrays) and ``meta`` (plain values, the same on every rank;
    ``meta["step"]`` names the files) to ``outdir/checkpoint``. Collective. ``owned(key)``: the
    flattened key (``state/a/b``) is an array over owned nodes only (a PETSc vector's), not over
    owned and ghost nodes."""
    ck = Path(outdir) / "checkpoint"
    arrays: dict[str, np.ndarray] = {}
    skeleton = _flatten(state, "state", arrays)
    out: dict[str, np.ndarray] = {}
    kinds = {}
    used_sets = set()
    for key in sorted(arrays):  # the same order on every rank: the gathers match
        a = np.asarray(arrays[key])
        kind = _kind(comm, layout, a.shape[-1], "own" if owned(key) else "all") if a.ndim else "global"
        if kind == "global":
            out[key] = a
        else:
            out[key] = _gather(comm, layout, kind, a)
            used_sets.add(kind[0])
        kinds[key] = kind if kind == "global" else list(kind)
    for name in sorted(used_sets):
        X = _coords(comm, layout, name)
        if comm.rank == 0:
            out[f"nodes/{name}"] = X
    err = None
    if comm.rank == 0:
        step = int(meta["step"])
        name = f"state-{step:06d}.npz"
        try:
            ck.mkdir(exist_ok=True)
            write_atomic(ck / name, lambda f: np.savez(f, **out))
            manifest = {"format": FORMAT, **meta, "ranks": comm.size, "arrays": name, "sha256": _sha256(ck / name),
                        "kinds": kinds, "state": skeleton}
            write_atomic(ck / "manifest.json", lambda f: f.write((json.dumps(manifest, indent=1) + "\n").encode()))
            for old in ck.glob("state-*.npz"):
                if old.name != name:
                    old.unlink()
        except OSError as e:
            err = f"checkpoint: cannot write {ck}: {e.strerror}"
    err = comm.bcast(err, root=0)
    if err:
        from shellwave.errors import OutputError
        raise OutputError(err)


def _read_manifest(resume: Path) -> tuple[dict, dict]:
    """(manifest, global arrays), checked against each other; InputError naming the problem."""
    ck = Path(resume) / "checkpoint"
    mp = ck / "manifest.json"
    if not mp.is_file():
        if (ck / "meta.json").is_file():
            raise InputError(f"--resume: {ck} is of an older format (meta.json); rerun the scene")
        raise InputError(f"--resume: '{resume}' has no checkpoint (checkpoint/manifest.json)")
    try:
        m = json.loads(mp.read_text())
        keys = ("format", "step", "t", "arrays", "sha256", "kinds", "state", "scene")
        if not isinstance(m, dict) or any(k not in m for k in keys):
            raise ValueError("keys missing")
    except (ValueError, UnicodeDecodeError) as e:
        raise InputError(f"--resume: {mp} is damaged ({e})") from None
    if m["format"] != FORMAT:
        raise InputError(f"--resume: {mp} is of format '{m['format']}', this shellwave reads '{FORMAT}'")
    ap = ck / str(m["arrays"])
    if ap.name != m["arrays"] or not ap.is_file():
        raise InputError(f"--resume: {ap} (named by the manifest, step {m['step']}) is missing")
    if _sha256(ap) != m["sha256"]:
        raise InputError(f"--resume: {ap} is damaged (its SHA-256 differs from the manifest's)")
    try:
        with np.load(ap) as z:
            data = {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001  (zip, pickle and format errors of a damaged file)
        raise InputError(f"--resume: {ap} cannot be read ({type(e).__name__})") from None
    missing = [k for k in m["kinds"] if k not in data]
    if missing:
        raise InputError(f"--resume: {ap} lacks the array '{missing[0]}' its manifest names")
    return m, data


def load(resume: Path, comm) -> tuple[dict, dict]:
    """(meta, reader) of the checkpoint in the run folder ``resume``: ``meta`` is the manifest
    (step, t, scene, the records); ``reader(layout)`` gives this rank's state on its own nodes.
    Errors are InputErrors on every rank."""
    err, m, data = None, None, None
    if comm.rank == 0:
        try:
            m, data = _read_manifest(Path(resume))
        except InputError as e:
            err = str(e)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    m, data = comm.bcast((m, data), root=0)

    def reader(layout: Layout) -> dict:
        from scipy.spatial import cKDTree
        local: dict[str, np.ndarray] = {}
        where = {}
        for name, s in layout.sets.items():
            key = f"nodes/{name}"
            if key not in data:
                continue
            Xg = data[key]
            d, idx = cKDTree(Xg).query(s["X"]) if len(s["X"]) else (np.zeros(0), np.zeros(0, int))
            scale = max(float(np.abs(Xg).max()), 1e-300) if len(Xg) else 1.0
            ok = bool(np.all(d <= 1e-9 * scale)) and Xg.shape[0] == s["comm"].allreduce(s["own"])
            if not s["comm"].allreduce(ok, op=MPI.LAND):
                raise InputError("--resume: the mesh differs from the checkpoint's (its nodes are not this "
                                 "scene's; the scene's mesh must be the one checkpointed)")
            where[name] = idx
        for key, kind in m["kinds"].items():
            a = data[key]
            if kind == "global":
                local[key] = a
            else:
                name, part, b = kind
                idx = where[name][: layout.sets[name][part]]
                v = a[..., idx, :]
                local[key] = v.reshape(*v.shape[:-2], -1)
        return _unflatten(m["state"], local)

    meta = {k: v for k, v in m.items() if k not in ("state", "kinds", "sha256", "arrays", "format")}
    return meta, reader
