# shellwave: `make demo` and `make test` set up .venv on first use.
VENV   := .venv
PY     := $(VENV)/bin/python
MPIEXEC:= $(VENV)/bin/mpiexec
STAMP  := $(VENV)/.shellwave-installed
NP     ?= 2
JOBS   ?= 2
PYTEST_ARGS ?=
# markers of the two phases; make test-full runs the slow tests too
SERIAL_MARKS   ?= not slow
PARALLEL_MARKS ?= parallel and not slow

.PHONY: setup demo test test-full test-serial test-parallel paraview-check verify report bench docker-test clean

setup: $(STAMP)

$(STAMP): requirements.txt pyproject.toml scripts/setup-venv.sh
	@bash scripts/setup-venv.sh

demo: $(STAMP)
	$(VENV)/bin/shellwave run --plot

test: test-serial test-parallel

# everything: the slow tests (coupled demos, settling, benchmark levels) as well
test-full:
	$(MAKE) test-serial SERIAL_MARKS=
	$(MAKE) test-parallel PARALLEL_MARKS=parallel

# Tests run coarse meshes: compile the shell forms at -O0 (4x faster JIT, see shellwave/solvers/shell.py).
test-serial test-parallel test-full: export SHELLWAVE_JIT_OPT ?= -O0

# The serial tests in JOBS worker processes, a test file on one worker (its module fixtures are
# built once; tests/conftest.py groups them), each demo on whichever worker is free; the demos'
# mpiexec runs share the cores with the other worker. One BLAS
# thread per worker, as under mpiexec (shellwave/__init__.py): spinning threads oversubscribe.
test-serial: export OPENBLAS_NUM_THREADS ?= 1
test-serial: export OMP_NUM_THREADS ?= 1
test-serial: $(STAMP)
	$(PY) -m pytest -q -n $(JOBS) --dist loadgroup --durations=10 -m "$(SERIAL_MARKS)" $(PYTEST_ARGS)

test-parallel: $(STAMP)
	$(MPIEXEC) -n $(NP) $(PY) -m pytest -q --durations=10 -m "$(PARALLEL_MARKS)" -p no:cacheprovider $(PYTEST_ARGS)

# ParaView's Xdmf3 reader on a written fields.xdmf, warped by u, coloured by c, rendered to PNG
# (needs pvpython; xvfb-run without a display: apt-get install paraview xvfb)
paraview-check: export SHELLWAVE_JIT_OPT ?= -O0
paraview-check: $(STAMP)
	$(PY) -m pytest -q -rs tests/test_paraview.py -p no:cacheprovider

verify: $(STAMP)
	$(VENV)/bin/shellwave verify --json results/verify.json

report: $(STAMP)
	$(VENV)/bin/shellwave verify --report results/report

# the coupled-loop benchmark of issue 4 (12–19 min on 2 ranks); the others: README, benchmarks/
bench: $(STAMP)
	$(MPIEXEC) -n $(NP) $(PY) benchmarks/coupled_starfish.py

# the tests in the official dolfinx/dolfinx:v0.11.0 image (docker/Dockerfile), where Docker exists
DOCKER ?= docker
docker-test:
	@$(DOCKER) info >/dev/null 2>&1 || { echo "docker-test: no Docker engine here ('$(DOCKER) info' failed: the development machines have none); run it where Docker is installed and running"; exit 1; }
	$(DOCKER) build -f docker/Dockerfile -t shellwave-test .
	$(DOCKER) run --rm shellwave-test

clean:
	rm -rf results .pytest_cache
