"""Compiling forms (shellwave.solvers.jit): the compiler's flags, the cache check, compiling side by side."""

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from shellwave.solvers import jit

pytestmark = pytest.mark.parallel


def test_jit_flags_follow_the_cpu_and_the_environment(monkeypatch):
    import platform
    import sysconfig
    monkeypatch.delenv("SHELLWAVE_JIT_OPT", raising=False)
    monkeypatch.setattr(sysconfig, "get_config_var", lambda key: "clang" if key == "CC" else None)
    monkeypatch.setattr(platform, "machine", lambda: "x86_64")
    monkeypatch.setattr(jit, "_cpu_flags", lambda: jit._V3 | {"sse2"})
    assert jit.jit_flags() == ["-O1", "-march=x86-64-v3", "-g0"]
    monkeypatch.setattr(jit, "_cpu_flags", lambda: jit._V3 - {"avx2"})  # an older CPU: no AVX2 code
    assert jit.jit_flags() == ["-O1", "-g0"]
    monkeypatch.setattr(platform, "machine", lambda: "aarch64")
    monkeypatch.setattr(jit, "_cpu_flags", lambda: jit._V3)
    assert jit.jit_flags() == ["-O1", "-g0"]
    # gcc: its two slowest passes on the kernels cut short (clang knows neither option)
    monkeypatch.setattr(sysconfig, "get_config_var", lambda key: "gcc -pthread" if key == "CC" else None)
    assert jit.jit_flags() == ["-O1", "--param=max-combine-insns=2", "-fno-dse", "-g0"]
    monkeypatch.setenv("SHELLWAVE_JIT_OPT", "-O3 -ffp-contract=off")
    assert jit.jit_flags() == ["-O3", "-ffp-contract=off", "-g0"]


def test_compile_forms_fills_the_cache_once(sphere_p1, shared_tmp):
    """Missing forms are compiled (side by side), then found: dolfinx.fem.form loads them."""
    mesh = sphere_p1.mesh if hasattr(sphere_p1, "mesh") else sphere_p1
    opts = {"cache_dir": str(shared_tmp / "jit-cache")}
    k = fem.Constant(mesh, 2.0)
    V = fem.functionspace(mesh, ("Lagrange", 1))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    # three forms of a kind no other test compiles (a fresh cache anyway)
    forms = [k * ufl.dx(domain=mesh), k * u * v * ufl.dx, ufl.inner(ufl.grad(u), ufl.grad(v)) * k * ufl.dx]
    assert jit.cached(forms, opts) == [False] * 3
    assert jit.compile_forms(MPI.COMM_WORLD, forms, opts) == 3
    assert jit.cached(forms, opts) == [True] * 3
    assert jit.compile_forms(MPI.COMM_WORLD, forms, opts) == 0
    area = mesh.comm.allreduce(fem.assemble_scalar(fem.form(forms[0], jit_options=opts)))
    assert abs(area - 2 * 4 * np.pi) < 0.1 * 4 * np.pi  # (a coarse sphere's area, twice)
