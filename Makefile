# Two commands on a fresh Debian 12 machine (as root):
#   make demo   set everything up, run the default demo
#   make test   set everything up, run the test suite
# Set-up is idempotent: a second run takes seconds.

PY       := /usr/bin/python3
VENV     := .venv
VPY      := $(VENV)/bin/python
# libopenblas0-pthread: without it MUMPS runs on the reference BLAS, 6.8x slower (benchmarks/blas_mumps.py)
APT_PKGS := python3-dolfinx python3-petsc4py python3-slepc4py python3-gmsh python3-meshio \
            python3-scipy python3-sympy python3-matplotlib python3-rich python3-pytest \
            python3-venv python3-pip python3-setuptools python3-hypothesis openmpi-bin libopenblas0-pthread
STAMP    := $(VENV)/.installed

.PHONY: setup demo test test-all benchmarks clean

setup: $(STAMP)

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

demo: setup
	$(VENV)/bin/fem-shells run scenes/sphere_buckling.toml -o results/sphere_buckling
	@echo "demo results: results/sphere_buckling/results.json (shape: results/sphere_buckling/shape.xdmf)"

test: setup
	$(VPY) -m pytest -q

test-all: setup
	$(VPY) -m pytest -q -m "slow or not slow"

benchmarks: setup
	$(VPY) benchmarks/buckling_accuracy.py
	$(VPY) benchmarks/blas_mumps.py
	$(VPY) benchmarks/spectroscopy_references.py

clean:
	rm -rf $(VENV) .apt-done results meshes/*.npz
