"""The shell Jacobian's assembly: split into its cell and hinge parts (what the shell does) against
one form, on the starfish at a given mesh size.

    mpiexec -n 2 python benchmarks/jacobian_split.py 0.039   (SHELLWAVE_JIT_OPT to compare flags)

Prints the median of 5 of KoiterShell.assemble_jacobian (the two parts with a flush between them,
the volume term's sparse part), of the Jacobian as one form, and of the two parts alone.
Results: docs/performance.md, "Multirate steps" (the 20k starfish).
"""
import time, sys
import shellwave  # noqa
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fp
from mpi4py import MPI
from shellwave.config import scenes
from shellwave.driver.build import build_surface
from shellwave.driver.coupled import build_coupled
from shellwave.solvers.jit import JIT
comm = MPI.COMM_WORLD
sc = scenes.load("starfish", [f"mesh.size={sys.argv[1]}"])
cs = build_coupled(sc, build_surface(sc, comm))
sh = cs.shell
x = sh.x.duplicate()
v, du = ufl.TestFunction(sh.V), ufl.TrialFunction(sh.V)
one = fem.form(ufl.derivative(ufl.derivative(sh.energy, sh.u, v), sh.u, du), jit_options=JIT)
def med(f, n=5):
    ts = []
    for _ in range(n):
        comm.Barrier(); t = time.perf_counter(); f(); comm.Barrier(); ts.append(time.perf_counter() - t)
    return sorted(ts)[n // 2]
def one_form():
    sh.A.zeroEntries(); fp.assemble_matrix(sh.A, one, sh.bcs); sh.A.assemble()
def parts():
    sh.A.zeroEntries()
    for a in sh._J:
        fp.assemble_matrix(sh.A, a, sh.bcs); sh.A.assemble()
t_split = med(lambda: sh.assemble_jacobian(x)); t_one = med(one_form); t_parts = med(parts)
if comm.rank == 0:
    print(f"cells {sh.mesh.topology.index_map(2).size_global} ranks {comm.size}: assemble_jacobian (split, flush) {t_split:.3f} s; one form {t_one:.3f} s; the two parts, no volume term {t_parts:.3f} s")
