"""Shared test helpers: running a script or a test file under ``mpirun -n 2``; the membrane scene."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: a coarse membrane sphere inflated by p < 0 (uniform stretch: theory.uniform_equilibrium_stretch);
#: the fast scene of the run and sweep tests
MEMBRANE = """
[shell]
young = 1.0
bending_model = "none"
[mesh]
size = 0.35
[analysis.equilibrium]
pressure = -0.05
steps = 2
"""


def mpirun(args, n=2, timeout=900, **kw):
    """Run ``python args...`` on ``n`` MPI ranks (as root too); return the CompletedProcess."""
    # the launcher of the interpreter's own MPI (the venv's mpich for the PyPI stack), else PATH's
    here = Path(sys.executable).parent / "mpirun"
    exe = str(here) if here.exists() else shutil.which("mpirun") or shutil.which("mpiexec")
    if exe is None:
        pytest.fail("mpirun not found: install openmpi-bin (make setup does)")
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1", PYTHONPATH=str(ROOT))
    cmd = [exe, "-n", str(n), sys.executable, *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT, **kw)


@pytest.fixture
def run_mpi():
    return mpirun
