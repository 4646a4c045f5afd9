"""`mpirun -n 2` gives the serial equilibrium energies and pressure (1e-10 relative)."""
import json
import os
import subprocess
import sys

import pytest

from conftest import ROOT, mpirun

SCRIPT = ROOT / "tests" / "scripts" / "shell_mpi_case.py"


def _result(stdout):
    lines = [l for l in stdout.splitlines() if l.startswith("RESULT ")]
    assert lines, stdout
    return json.loads(lines[-1][len("RESULT "):])


@pytest.mark.mpi
def test_two_ranks_match_serial():
    serial = subprocess.run([sys.executable, str(SCRIPT), "0.4"], capture_output=True, text=True,
                            cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=900)
    assert serial.returncode == 0, serial.stderr[-3000:]
    par = mpirun([SCRIPT, "0.4"], n=2)
    assert par.returncode == 0, par.stderr[-3000:]
    s, p = _result(serial.stdout), _result(par.stdout)
    for case in ("pressure_control", "volume_control"):
        for key in ("stretching", "bending", "total"):
            a, b = s[case]["energy"][key], p[case]["energy"][key]
            assert abs(a - b) <= 1e-10 * abs(a), (case, key, a, b)
        a, b = s[case]["pressure"], p[case]["pressure"]
        assert abs(a - b) <= 1e-10 * abs(a), (case, a, b)
        assert abs(s[case]["volume_ratio"] - p[case]["volume_ratio"]) <= 1e-10
