"""PETSc helpers shared by every solver: converged-reason names, scene options scoped in the
options database, setFromOptions with defaults, callbacks that do not keep their owner alive."""

from __future__ import annotations

import weakref
from contextlib import contextmanager

from petsc4py import PETSc

from shellwave.errors import InputError


def reason_name(cls, reason: int) -> str:
    for name in dir(cls):
        if not name.startswith("_") and getattr(cls, name) == reason:
            return name
    return str(reason)


# every option some solver read while scoped_options had put it in the database: the scene's
# [petsc] keys that never get here are typos (cli warns, as for the command line's)
USED_OPTIONS: set[str] = set()


@contextmanager
def scoped_options(prefix: str, options: dict[str, object]):
    """``options`` in the PETSc options database for the duration of the block, except keys
    already there (the command line wins); removed afterwards, so objects with the same prefix
    but different options do not see each other's."""
    opts = PETSc.Options()
    added = [k for k in options if not opts.hasName(prefix + k)]
    for key in added:
        opts[prefix + key] = "" if options[key] is None else options[key]
    try:
        yield added
    finally:
        for key in added:
            if opts.used(prefix + key):
                USED_OPTIONS.add(prefix + key)
            opts.delValue(prefix + key)


def set_from_options(obj, prefix: str, defaults: dict[str, object]) -> None:
    """``obj.setFromOptions()`` with defaults for the keys the user did not set."""
    opts = PETSc.Options()
    with scoped_options(prefix, defaults) as added:
        try:
            obj.setFromOptions()
        except PETSc.Error as e:
            # e.g. -shell_snes_type bogus: PETSc's last message line names the bad value
            lines = [ln.split("] ", 1)[-1].strip() for ln in str(e).splitlines() if ln.strip()]
            given = " ".join(f"-{k}" + (f" {v}" if v else "") for k, v in opts.getAll().items()
                             if k.startswith(prefix) and k[len(prefix):] not in added)
            raise InputError(f"PETSc options -{prefix}…: {lines[-1] if lines else e} (given: {given or 'none'})") from None


def weak_callback(method):
    """A PETSc callback that does not keep its object alive. A bound method makes
    owner → solver → callback → owner a cycle through PETSc's C-side context, which the cycle
    collector did not free in practice: each coupled run kept its mesh and its MPI
    communicators, of which MPICH has only a limited number per process (docs/notes-solvers.md)."""
    ref = weakref.WeakMethod(method)

    def call(*args, **kwargs):
        return ref()(*args, **kwargs)

    return call
