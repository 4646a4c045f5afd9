"""The mesh tests pass on two MPI ranks as they do serially."""
import pytest

from conftest import mpirun


@pytest.mark.mpi
def test_mesh_tests_pass_on_two_ranks():
    proc = mpirun(["-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_mesh.py"])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
