"""PETSc helpers shared by every solver: converged-reason names, scene options scoped in the
options database, setFromOptions with defaults, callbacks that do not keep their owner alive,
and the check of a run's options on tiny probe solvers before the run creates anything."""

from __future__ import annotations

import re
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


# -- options checked before a run --------------------------------------------------------------
# PETSc reads some options only where they apply, some as late as the first factorisation inside
# the first time step (-chem_pc_factor_mat_solver_type, -chem_mat_mumps_icntl_14), so a bad
# value would stop a run only after its output folder is written. A probe solver of the same
# kind, with the same defaults, on a tiny system, reads them all cheaply before the run; PETSc
# itself decides what it accepts.

# options that print (monitors, views) are left out of the probe: its solves are not the user's
_PRINTING = re.compile(r"monitor|view|converged_reason|_log|_info|_test")


def _last_line(e: Exception) -> str:
    lines = [ln.split("] ", 1)[-1].strip() for ln in str(e).splitlines() if ln.strip()]
    return lines[-1] if lines else str(e)


def _tiny_matrix(comm, n: int = 3) -> PETSc.Mat:
    """A tridiagonal, diagonally dominant matrix with ``n`` rows on each rank."""
    A = PETSc.Mat().createAIJ(((n, PETSc.DECIDE), (n, PETSc.DECIDE)), nnz=(3, 1), comm=comm)
    A.setUp()
    lo, hi = A.getOwnershipRange()
    N = A.getSize()[0]
    for i in range(lo, hi):
        A.setValue(i, i, 4.0)
        if i > 0:
            A.setValue(i, i - 1, -1.0)
        if i < N - 1:
            A.setValue(i, i + 1, -1.0)
    A.assemble()
    return A


def _probe_once(comm, kind: str, prefix: str, options: dict[str, object]) -> None:
    """Set up and run a ``kind`` solver ("ts": one implicit step of y' + A y = 0, "ksp": one
    solve, "snes": a linear solve by Newton) under ``prefix`` with ``options`` scoped in the
    database; PETSc errors propagate."""
    A = _tiny_matrix(comm)
    x, b = A.createVecs()
    b.set(1.0)
    x.set(0.0)
    objs = [A, x, b]
    try:
        with scoped_options(prefix, options):
            if kind == "ksp":
                ksp = PETSc.KSP().create(comm)
                objs.append(ksp)
                ksp.setOptionsPrefix(prefix)
                ksp.setOperators(A)
                ksp.setFromOptions()
                ksp.setUp()
                ksp.solve(b, x)
            elif kind == "snes":
                snes = PETSc.SNES().create(comm)
                objs.append(snes)
                snes.setOptionsPrefix(prefix)
                r = b.duplicate()
                objs.append(r)

                def residual(snes, x, f):
                    A.mult(x, f)
                    f.axpy(-1.0, b)
                snes.setFunction(residual, r)
                snes.setJacobian(lambda snes, x, J, P: None, A, A)
                snes.setFromOptions()
                snes.solve(None, x)
            else:
                ts = PETSc.TS().create(comm)
                objs.append(ts)
                ts.setOptionsPrefix(prefix)
                J = A.duplicate(copy=True)
                f0 = b.duplicate()
                objs += [J, f0]

                def ifunction(ts, t, y, ydot, f):
                    A.mult(y, f)
                    f.axpy(1.0, ydot)

                def ijacobian(ts, t, y, ydot, shift, Jm, P):
                    A.copy(P, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
                    P.shift(shift)
                ts.setIFunction(ifunction, f0)
                ts.setIJacobian(ijacobian, J, J)
                ts.setTime(0.0)
                ts.setTimeStep(0.1)
                ts.setMaxTime(1e300)
                ts.setMaxSteps(2**31 - 1)
                ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
                ts.setErrorIfStepFails(False)
                x.set(1.0)
                ts.setFromOptions()
                ts.setSolution(x)
                ts.setUp()
                ts.step()
    finally:
        for o in reversed(objs):
            o.destroy()


def check_options(comm, kind: str, prefix: str, options_for, scene: dict[str, object]) -> None:
    """InputError naming the option if PETSc refuses one of the options a ``kind`` solver under
    ``prefix`` would read: the command line's (in the database) or the scene's ``scene``
    (its ``[petsc]`` keys ``prefix + key``). ``options_for(scene)``: the options the solver
    sets for those scene options (its defaults, the scene's over them). Collective. Leaves the database, the used flags and USED_OPTIONS as
    they were, so the unused-option warnings still report what the run's solvers read."""
    opts = PETSc.Options()
    given = {k: "" if v is None else v for k, v in opts.getAll().items() if k.startswith(prefix)}
    used_before = set(USED_OPTIONS)
    quiet = {k: v for k, v in given.items() if _PRINTING.search(k[len(prefix):])}
    for k in quiet:
        opts.delValue(k)
    scene = {k: v for k, v in scene.items() if not _PRINTING.search(k)}
    cmdline = [k for k in given if k not in quiet]

    def attempt(drop_cmdline=(), drop_scene=()) -> str:
        """PETSc's message if the probe fails with these options left out ("" if it passes)."""
        held = {k: given[k] for k in drop_cmdline}
        for k in held:
            opts.delValue(k)
        try:
            options = options_for({k: v for k, v in scene.items() if k not in drop_scene})
            _probe_once(comm, kind, prefix, {k: v for k, v in options.items() if not _PRINTING.search(k)})
            return ""
        except PETSc.Error as e:
            return _last_line(e)
        finally:
            for k, v in held.items():
                opts[k] = v

    try:
        err = attempt()
        if not err:
            return
        if attempt(cmdline, scene):  # the solver's own defaults fail: not the user's options
            return
        culprits = [("-" + k, given[k], True) for k in cmdline if not attempt([k], ())]
        culprits += [(f"petsc.{prefix}{k}", scene[k], False) for k in scene if not attempt((), [k])]
        # several options can make one error (a solver type and its option): prefer the one
        # whose value PETSc's message names
        named = [c for c in culprits if str(c[1]) != "" and str(c[1]) in err]
        culprits = named or culprits
        if len(culprits) == 1:
            name, value, cmd = culprits[0]
            shown = f"{name} {value}".strip() if cmd else f"{name} = {value!r}"
            raise InputError(f"PETSc option {shown}: PETSc refuses it: {err}")
        shown = " ".join(f"-{k} {given[k]}".strip() for k in cmdline) + "".join(
            f" petsc.{prefix}{k} = {v!r}" for k, v in scene.items())
        raise InputError(f"PETSc options -{prefix}…: PETSc refuses them: {err} (given: {shown.strip() or 'none'})")
    except InputError:
        for k in cmdline:  # the run stops here: no "unused option" notes (a query marks it read)
            opts.hasName(k)
        cmdline = []
        raise
    finally:
        for k in cmdline:  # what the probe read is not "used" by the run: clear the flags
            opts.delValue(k)
            opts[k] = given[k]
        for k, v in quiet.items():
            opts[k] = v
        USED_OPTIONS.clear()
        USED_OPTIONS.update(used_before)
