"""Laplace–Beltrami spectra: verification cases at level "test" and rank-count independence.

The rank-count tests are marked ``parallel`` and skip on one rank (where COMM_WORLD is a
serial run and the comparison would be with itself): ``mpiexec -n 2`` runs them.
"""

import json

import numpy as np
import pytest

import shellwave  # noqa: F401  (dolfinx_solver before dolfinx)
from mpi4py import MPI
from dolfinx import fem

from shellwave.geometry import meshes
from shellwave.solvers import spectra
from shellwave.verify import load_all

COMM = MPI.COMM_WORLD


def _print(result) -> None:
    if COMM.rank == 0:
        print(json.dumps(result.as_dict(), indent=1, default=float))


def test_lb_eigen_sphere():
    r = load_all()["lb-eigen-sphere"].run("test")
    _print(r)
    assert r.passed, r
    # CaseResult only sees the worst combination's error: check each one's own tolerance.
    for label in ("P1/geom1", "P2/geom1", "P1/geom2", "P2/geom2"):
        d = r.details[label]
        assert d["within_tolerance"], (label, d)
        assert d["order"] >= d["expected_order"] - 0.3, (label, d)
        assert d["lambda0_max_abs"] < 1e-10, (label, d)


def test_lb_eigen_sphere_sweep():
    samples = load_all()["lb-eigen-sphere"].sweep("test")
    assert sorted({s.series for s in samples}) == ["P1/geom1", "P1/geom2", "P2/geom1", "P2/geom2"]
    assert all(np.isfinite(s.error) and s.wall > 0 and s.params["dofs"] > 0 for s in samples)


def test_lb_eigen_dilated():
    r = load_all()["lb-eigen-dilated"].run("test")
    _print(r)
    assert r.passed, r


@pytest.mark.parallel
def test_eigenvalues_identical_on_every_rank():
    if COMM.size == 1:
        pytest.skip("one rank has nothing to compare with: the 2-rank session")
    m = meshes.build("sphere", size=0.3, order=2).mesh
    ev = spectra.laplace_beltrami_eigenvalues(m, degree=2, n=10)
    gathered = COMM.allgather(ev)
    assert all(np.array_equal(ev, other) for other in gathered)


@pytest.mark.parallel
def test_parallel_matches_serial():
    """Distributed eigenvalues equal a COMM_SELF computation on rank 0 to 1e-10 (absolute)."""
    if COMM.size == 1:
        pytest.skip("on one rank COMM_WORLD is a serial run: the 2-rank session compares")
    size, n, lam = 0.2, 25, 1.3

    def spectra_on(comm):
        m = meshes.build("sphere", size=size, order=2, comm=comm).mesh
        u = fem.Function(fem.functionspace(m, ("Lagrange", 2, (3,))))
        u.interpolate(lambda x: (lam - 1.0) * x)
        return np.concatenate([spectra.laplace_beltrami_eigenvalues(m, degree=k, n=n)
                               for k in (1, 2)]
                              + [spectra.laplace_beltrami_eigenvalues(m, degree=2, n=n,
                                                                      displacement=u)])

    distributed = spectra_on(COMM)
    serial = spectra_on(MPI.COMM_SELF) if COMM.rank == 0 else None
    serial = COMM.bcast(serial, root=0)
    diff = float(np.max(np.abs(distributed - serial)))
    if COMM.rank == 0:
        print(f"ranks={COMM.size}: max |distributed - serial| = {diff:.3e}")
    assert diff <= 1e-10


def test_rejects_bad_n():
    m = meshes.build("sphere", size=0.4, order=1, comm=MPI.COMM_SELF).mesh
    with pytest.raises(ValueError):
        spectra.laplace_beltrami_eigenvalues(m, degree=1, n=0)
