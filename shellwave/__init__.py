"""shellwave: chemical waves on active deformable shells (Miller, Stoop & Dunkel, PRL 2018).

    import shellwave
    r = shellwave.run("starfish", mesh={"size": 0.3})   # a built-in scene, a TOML file or a Scene
    r.path, r.summary["steps"], r.last("c")

The package's layers, each importing only those before it: ``config`` (scenes, no DOLFINx) →
``geometry`` (meshes, geodesics) → ``physics`` (UFL: surface, reaction–diffusion, Koiter shell,
contact) → ``solvers`` (PETSc) → ``coupling`` (operator splitting) → ``driver`` (building a scene, the time loops, output)
→ ``analysis`` (figures) → ``verify`` → ``cli``. The model is stated in docs/model.md.
"""

import os

# one BLAS/OpenMP thread per rank under mpiexec: the ranks already use the cores, more threads
# oversubscribe them (docs/notes-runs.md). Must precede numpy's import; a user setting wins.
if max(int(os.environ.get(k, "1") or 1) for k in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS")) > 1:
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

try:
    import dolfinx_solver  # noqa: F401  (orders MPI before dolfinx/petsc4py; absent in the official image)
except ImportError:
    pass

# dolfinx waits only 10 s for a form another process is compiling, then raises TimeoutError:
# two runs (or parallel test workers) on a cold cache failed that way, and the shell's forms
# take much longer (docs/notes-runs.md). A compile killed midway leaves its .c file behind,
# and the next run waits this long for it.
import dolfinx.jit as _jit  # noqa: E402

_jit.DOLFINX_DEFAULT_JIT_OPTIONS["timeout"] = (300, _jit.DOLFINX_DEFAULT_JIT_OPTIONS["timeout"][1])

__version__ = "0.1.0"
__all__ = ["run", "load_scene", "Run", "__version__"]


def run(scene=None, **kwargs):
    """Run a scene; see :func:`shellwave.driver.api.run` (imported on first use)."""
    from shellwave.driver.api import run as _run
    return _run(scene, **kwargs)


def load_scene(name_or_path=None, overrides=None):
    """A validated scene: a built-in name or a TOML file, with ``section.key=value`` overrides."""
    from shellwave.config.scenes import load
    return load(name_or_path, overrides)


def __getattr__(name):
    if name == "Run":
        from shellwave.driver.api import Run
        return Run
    raise AttributeError(f"module 'shellwave' has no attribute {name!r}")
