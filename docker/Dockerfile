# shellwave in the official DOLFINx image (the dolfinx-solver-real wheel is not used here:
# the image brings DOLFINx, PETSc and MPI; `import shellwave` skips dolfinx_solver).
# Not buildable on the development machines (no Docker engine): `make docker-test` where one exists.
# The Python packages the image lacks, pinned as in requirements.txt (the rest of that file is the
# wheel's stack, which the image replaces). .dockerignore keeps a host .venv, results and caches out.
FROM dolfinx/dolfinx:v0.11.0
WORKDIR /opt/shellwave
COPY . .
RUN python3 -m pip install --no-cache-dir gmsh==4.15.2 meshio==5.3.5 h5py==3.16.0 matplotlib==3.11.2 \
        scipy==1.17.1 pygeodesic==0.1.11 pytest==9.2.0 pytest-xdist==3.8.0 \
 && python3 -m pip install --no-cache-dir --no-deps -e .
# mpiexec: the image's own, on PATH (tests/conftest.py mpiexec() falls back to it)
CMD ["sh", "-c", "python3 -m pytest -q && mpiexec -n 2 python3 -m pytest -q -m 'parallel and not slow' -p no:cacheprovider"]
