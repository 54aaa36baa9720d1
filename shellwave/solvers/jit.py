"""Compiling forms: the C compiler's flags, and several forms compiled at once.

A shell's Jacobian is a large C file per integral type; FFCx compiles one form after another,
each by one gcc. ``compile_forms`` compiles a list of forms side by side in forked processes
(FFCx's code generation is Python: threads would take turns) and, under MPI, spreads the forms
over the ranks, so a cold start costs about its longest form, not the sum (docs/performance.md,
"Cold start"). It only fills FFCx's cache: ``dolfinx.fem.form`` then loads from it, and
compiles whatever the cache lacks itself, so a failure here costs time, never correctness.
"""

from __future__ import annotations

import logging
import os
import platform
import sysconfig
import time
import warnings
from pathlib import Path

import ffcx.codegeneration.jit as ffcx_jit
import ffcx.naming
import ufl
from dolfinx import default_scalar_type, jit
from mpi4py import MPI

__all__ = ["JIT", "jit_flags", "compile_forms", "cached"]

log = logging.getLogger("shellwave")

# -O1 and, with gcc, RTL combine limited to pairs and no dead-store elimination: on FFCx's long
# straight-line kernels those passes cost compile time out of proportion and change no arithmetic
# (the choice and its figures: docs/performance.md, "Cold start"). -march=x86-64-v3 (AVX2 + FMA)
# only where this CPU has those instructions: the flags are part of the JIT cache's key, so a
# cache shared with an older CPU cannot hand it AVX2 code (-march=native could).
# SHELLWAVE_JIT_OPT (e.g. "-O0", what `make test` uses on its coarse meshes) replaces the choice.
_V3 = {"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"}


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            return next((set(line.split(":", 1)[1].split()) for line in f if line.startswith("flags")), set())
    except OSError:
        return set()


def jit_flags() -> list[str]:
    """The C compiler's flags for the shell's forms (see above)."""
    if "SHELLWAVE_JIT_OPT" in os.environ:
        return os.environ["SHELLWAVE_JIT_OPT"].split() + ["-g0"]
    gcc = ["--param=max-combine-insns=2", "-fno-dse"] if "gcc" in str(sysconfig.get_config_var("CC")) else []
    if platform.machine() in ("x86_64", "AMD64") and _V3 <= _cpu_flags():
        return ["-O1", "-march=x86-64-v3", *gcc, "-g0"]
    return ["-O1", *gcc, "-g0"]


JIT = {"cffi_extra_compile_args": jit_flags()}

def _options(jit_options: dict | None) -> tuple[dict, dict]:
    """FFCx's and the JIT's options exactly as ``dolfinx.fem.form`` passes them (the cache key)."""
    return jit.ffcx.get_options({"scalar_type": default_scalar_type}), jit.get_options(jit_options)


def _module(form: ufl.Form, p_ffcx: dict, p_jit: dict) -> Path:
    """The file whose presence says FFCx's cache holds ``form`` (ffcx.codegeneration.jit)."""
    name = "libffcx_forms_" + ffcx.naming.compute_signature(
        [form], ffcx_jit._compute_option_signature(p_ffcx)
        + ffcx_jit._compilation_signature(p_jit["cffi_extra_compile_args"], p_jit["cffi_debug"]))
    return Path(p_jit["cache_dir"]) / f"{name}.c.cached"


def cached(forms: list[ufl.Form], jit_options: dict | None = None) -> list[bool]:
    """Whether FFCx's cache holds each form (compiled with ``jit_options``)."""
    p_ffcx, p_jit = _options(jit_options)
    return [_module(f, p_ffcx, p_jit).exists() for f in forms]


def compile_forms(comm, forms: list[ufl.Form], jit_options: dict | None = None,
                  what: str = "forms") -> int:
    """Put the forms the cache lacks into it, side by side; returns how many were compiled.

    Each rank compiles every ``comm.size``-th missing form (list the largest first), with as
    many processes at once as it has cores; then all ranks wait for all. Says "compiling …" once when anything
    is missing, nothing when the cache holds it all.
    """
    p_ffcx, p_jit = _options(jit_options)
    missing = [f for f in forms if not _module(f, p_ffcx, p_jit).exists()]
    # the ranks agree on what to compile (the cache is the same file system for all here)
    n = comm.allreduce(len(missing), op=MPI.MAX)
    if n == 0:
        return 0
    if comm.rank == 0:
        log.info("compiling %d %s (first run with these terms and flags: a few seconds to a minute)", n, what)
    t0 = time.perf_counter()
    mine = missing[comm.rank::comm.size]
    workers = max(1, min(len(mine), len(os.sched_getaffinity(0)) // comm.size))
    if workers == 1 or not hasattr(os, "fork"):
        failed = sum(not _compile(f, p_ffcx, p_jit) for f in mine)
    else:
        failed = _compile_forked(mine, p_ffcx, p_jit, workers)
    if failed:
        log.debug("%d of %d forms failed to compile side by side (compiled again in turn)", failed, len(mine))
    comm.Barrier()
    log.debug("compiled %d %s in %.1f s (%d at a time per rank)", n, what, time.perf_counter() - t0, workers)
    return n


def _compile(form: ufl.Form, p_ffcx: dict, p_jit: dict) -> bool:
    try:
        ffcx_jit.compile_forms([form], options=dict(p_ffcx), **p_jit)
        return True
    except Exception:  # noqa: BLE001  (dolfinx.fem.form compiles it again and reports why)
        return False


def _compile_forked(forms: list[ufl.Form], p_ffcx: dict, p_jit: dict, workers: int) -> int:
    """Each form in a child process (no MPI, no PETSc there: it only writes the cache and
    leaves by os._exit), at most ``workers`` at a time; returns how many failed."""
    running, failed, todo = {}, 0, list(forms)
    while todo or running:
        while todo and len(running) < workers:
            form = todo.pop(0)
            with warnings.catch_warnings():
                # (Python warns of fork() in a threaded process: the child runs no other thread's code)
                warnings.simplefilter("ignore", DeprecationWarning)
                pid = os.fork()
            if pid == 0:
                code = 1
                try:
                    code = 0 if _compile(form, p_ffcx, p_jit) else 1
                finally:
                    os._exit(code)
            running[pid] = time.perf_counter()
        # only our own children: os.wait() could reap a process someone else started
        ended = [(pid, status) for pid in running for pid_, status in [os.waitpid(pid, os.WNOHANG)] if pid_]
        if not ended:
            time.sleep(0.05)
        for pid, status in ended:
            log.debug("  a form compiled in %.1f s", time.perf_counter() - running.pop(pid))
            failed += os.waitstatus_to_exitcode(status) != 0
    return failed
