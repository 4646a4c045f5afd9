# Two commands on a fresh Debian 12 machine (as root):
#   make demo   set everything up, run the default demo
#   make test   set everything up, run the test suite
# Set-up is idempotent: a second run takes seconds.
# The current FEniCSx stack (dolfinx 0.11 from PyPI, docs/stacks.md) beside it:
#   make setup-current / make test-current   (or make setup|test STACK=current)

PY       := /usr/bin/python3
VENV     := .venv
VPY      := $(VENV)/bin/python
# libopenblas0-pthread: without it MUMPS runs on the reference BLAS, 6.8x slower (benchmarks/blas_mumps.py)
# evolver-nox: Surface Evolver, only for benchmarks/evolver (its tests skip without it)
APT_PKGS := python3-dolfinx python3-petsc4py python3-slepc4py python3-gmsh python3-meshio \
            python3-scipy python3-sympy python3-matplotlib python3-rich python3-pytest \
            python3-venv python3-pip python3-setuptools python3-hypothesis python3-pytest-xdist openmpi-bin libopenblas0-pthread \
            evolver-nox
STAMP    := $(VENV)/.installed
STACK    ?= debian
# every suite run lists its 25 slowest tests, so that a new slow one is seen the day it arrives
PYTEST_REPORT := --durations=25
# one BLAS/OpenMP thread per process: the suite's factorisations are small (≤ 60k dofs) and CI
# runs two suites and 2-rank MPI tests on 2 cores, where more threads only contend (measured:
# a knockdown run's 89 LDLᵀ factorisations took 25.5 s with OpenBLAS's default threads, 18.6 s
# with one, beside another job)
TEST_ENV := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
# the suite on TEST_JOBS pytest-xdist workers (default: one per core); a module's tests stay on
# one worker (--dist loadscope), so a module's fixtures are built once. TEST_JOBS=0: one process.
TEST_JOBS ?= $(shell nproc)
PYTEST_JOBS := -n $(TEST_JOBS) --dist loadscope

.PHONY: setup demo test test-fast test-all benchmarks clean setup-current test-current test-fast-current test-all-current

ifeq ($(STACK),current)
setup: setup-current
test: test-current
else
setup: $(STAMP)
test: setup
	$(TEST_ENV) $(VPY) -m pytest -q $(PYTEST_JOBS) $(PYTEST_REPORT)
endif

.apt-done: Makefile
	@if ! dpkg -s $(APT_PKGS) >/dev/null 2>&1; then \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(APT_PKGS); fi
	@touch $@

$(STAMP): .apt-done pyproject.toml constraints.txt requirements.txt
	@test -x $(VPY) || $(PY) -m venv --system-site-packages $(VENV)
	@# No user site (~/.local: a `pip install --user numpy` there would shadow Debian's and break
	@# petsc4py): site.py turns the user site off in a venv that does not include the system
	@# site, so the venv is marked so and the system site directories are added back by a .pth
	@# (same order as --system-site-packages: venv first, then Debian's; their .pth files run).
	@$(PY) -c "import site; print('import site; ' + '; '.join(f'site.addsitedir({d!r})' for d in site.getsitepackages()))" \
	  > $$($(PY) -c "import sys; print('$(VENV)/lib/python%d.%d/site-packages' % sys.version_info[:2])")/00-system-site-packages.pth
	@sed -i 's/^include-system-site-packages = true/include-system-site-packages = false/' $(VENV)/pyvenv.cfg
	@$(VPY) -m pip install -q -c constraints.txt -r requirements.txt
	@$(VPY) -m pip install -q -c constraints.txt --no-deps --no-build-isolation -e .
	@$(VPY) -c "import dolfinx, petsc4py, slepc4py, gmsh, numpy, site; assert numpy.__version__ == '$$(grep ^numpy== constraints.txt | cut -d= -f3)'; assert not site.ENABLE_USER_SITE"
	@touch $@

# the icosahedral shell's deflation loop, snap and pop-back, on a coarse mesh (demos/icosahedron.py --demo):
# prints the jumps (volume, pressure before and after, in p_c) and where the P-V plot and the renders are
demo: setup
	$(VPY) demos/icosahedron.py --demo

# the inner loop of development: the tests marked fast (unit tests, no CLI solve, no shell continuation)
FAST := -m "fast and not slow and not mpi"

test-fast: setup
	$(TEST_ENV) $(VPY) -m pytest -q $(PYTEST_JOBS) $(FAST) $(PYTEST_REPORT)

test-all: setup
	$(TEST_ENV) $(VPY) -m pytest -q -m "slow or not slow"

benchmarks: setup
	$(VPY) benchmarks/buckling_accuracy.py
	$(VPY) benchmarks/blas_mumps.py
	$(VPY) benchmarks/spectroscopy_references.py
	$(VPY) benchmarks/defect_layouts.py
	$(VPY) benchmarks/sweep_sphere.py
	$(VPY) benchmarks/evolver/evolver_benchmark.py --P 4 8 --dv 0.01 --vmin 0.75
	$(VPY) benchmarks/evolver/evolver_benchmark.py --add-runs --P 8 --rest flat --dv 0.01 --vmin 0.75 \
	  --fine 0.80 0.81 0.002 --fine 0.87 0.88 0.002
	$(VPY) benchmarks/evolver/evolver_benchmark.py --side-by-side --fem "" \
	  --fem "mesh.size=0.4 mesh.core_size=0.12 analysis.cycle.p_step=16.24" --fem "shell.bending_model=helfrich"
	$(VPY) benchmarks/evolver/evolver_benchmark.py --loop-convergence --P 8 16 \
	  --fine 0.874 0.886 0.0005 --fine 0.80 0.83 0.002 --fine 0.86 0.90 0.002
	$(VPY) benchmarks/evolver/evolver_benchmark.py --sphere-cycle \
	  --fine 0.868 0.876 0.0005 --fine 0.80 0.84 0.002 --fine 0.85 0.90 0.002
	$(VPY) benchmarks/evolver/lattice_convergence.py
	$(VPY) benchmarks/evolver/lattice_convergence.py --only fem --P 8 --models koiter --ramp-gamma 100
	$(VPY) benchmarks/evolver/lattice_convergence.py --only fem --size 0.14 --core-fraction 0.33
	$(VPY) benchmarks/hybrid_hhj.py --sizes 0.15 0.08
	$(VPY) benchmarks/newton_iteration.py --sizes 0.08 0.05 --ranks 1 2 --path-sizes 0.08 0.05 --rounds 2
	$(VPY) benchmarks/largest_problem.py --sizes 0.05 0.03
	$(VPY) benchmarks/mumps_orderings.py --size 0.08
	$(VPY) benchmarks/eigensolve.py --gamma 1000 --size 0.15
	$(VPY) benchmarks/eigensolve_defected.py --gamma 1000 --size 0.15 --core 0.1
	$(VPY) benchmarks/path_factorisations.py --sizes 0.3 0.15
	$(VPY) benchmarks/cycle_accuracy.py --jobs 2 --rerun
	$(VPY) benchmarks/platonic_demos.py --size small
	$(VPY) benchmarks/platonic_demos.py --size small --demos icosahedron,octahedron defects.branch=inward
	$(VPY) benchmarks/platonic_demos.py --size demo
	$(VPY) benchmarks/platonic_demos.py --size demo --demos cube,octahedron analysis.cycle.v_min=0.7
	$(VPY) benchmarks/platonic_demos.py --size full
	$(VPY) benchmarks/platonic_demos.py --size full --demos icosahedron mesh.size=0.2 mesh.core_size=0.07
	$(VPY) benchmarks/platonic_from_defects.py --size 0.25 --gamma 5000
	$(VPY) benchmarks/sphere_dimple.py --run 1e3:0.1 --run 1e4:0.05
	$(VPY) benchmarks/sphere_dimple.py --run 1e3:0.1 --ranks 2
	$(VPY) benchmarks/shallow_knockdown.py
	$(VPY) benchmarks/axisymmetric_knockdown.py
	$(VPY) benchmarks/fem_knockdown.py -j 2
	$(VPY) benchmarks/probe_landscape.py -j 2
	$(VPY) benchmarks/platonic_knockdown.py -j 2
	$(VPY) benchmarks/ensemble_knockdown.py -n 64 -j 2

# -- the current stack: .venv-current from a Python >= 3.12 (the dolfinx-solver-real wheel needs it)
VENV_CUR  := .venv-current
VPY_CUR   := $(VENV_CUR)/bin/python
STAMP_CUR := $(VENV_CUR)/.installed
# PYTHON_CURRENT=/path/to/python3.12 overrides the search: python3.12..3.14 on PATH (a pyenv
# shim counts only if it runs), then pyenv's installed 3.12+ versions.
FIND_PY312 := for p in $(PYTHON_CURRENT) python3.12 python3.13 python3.14 \
	  $$(ls -d $${PYENV_ROOT:-$$HOME/.pyenv}/versions/3.1[2-9]*/bin/python3 2>/dev/null | sort -V); do \
	  if "$$p" -c 'import sys; sys.exit(sys.version_info < (3, 12))' >/dev/null 2>&1; then \
	    "$$p" -c 'import sys; print(sys.executable)'; break; fi; done

setup-current: $(STAMP_CUR)

$(STAMP_CUR): pyproject.toml constraints-current.txt requirements-current.txt
	@test -x $(VPY_CUR) || { py=$$($(FIND_PY312)); \
	  if [ -z "$$py" ]; then echo "make setup-current: no Python >= 3.12 found (dolfinx-solver-real needs one):" \
	    "install one (e.g. pyenv install 3.12) or pass PYTHON_CURRENT=/path/to/python3.12" >&2; exit 1; fi; \
	  echo "creating $(VENV_CUR) with $$py"; "$$py" -m venv $(VENV_CUR); }
	@$(VPY_CUR) -m pip install -q -c constraints-current.txt -r requirements-current.txt
	@$(VPY_CUR) -m pip install -q -c constraints-current.txt --no-deps --no-build-isolation -e .
	@# the wheels' libraries need the venv's libmpi.so.12: preload it at interpreter start
	@# (otherwise `import dolfinx` / petsc4py fails unless mpi4py.MPI was imported first)
	@printf '%s\n' 'import ctypes, os, sys; _p = os.path.join(sys.prefix, "lib", "libmpi.so.12"); os.path.exists(_p) and ctypes.CDLL(_p, mode=ctypes.RTLD_GLOBAL)' \
	  > "$$($(VPY_CUR) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/fem_shells_libmpi.pth"
	@$(VPY_CUR) -c "import petsc4py, slepc4py, dolfinx, gmsh, fem_shells.compat as c; assert c.DOLFINX_VERSION >= (0, 10), c.STACK"
	@touch $@

test-current: setup-current
	$(TEST_ENV) $(VPY_CUR) -m pytest -q $(PYTEST_JOBS) $(PYTEST_REPORT)

test-fast-current: setup-current
	$(TEST_ENV) $(VPY_CUR) -m pytest -q $(PYTEST_JOBS) $(FAST) $(PYTEST_REPORT)

test-all-current: setup-current
	$(TEST_ENV) $(VPY_CUR) -m pytest -q -m "slow or not slow"

clean:
	rm -rf $(VENV) $(VENV_CUR) .apt-done results meshes/*.npz
