"""Every demo runs, small, and what it prints is physically right."""
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run_demo(name, tmp_path):
    env = dict(os.environ, FEM_SHELLS_DEMO_SMALL="1", FEM_SHELLS_DEMO_OUT=str(tmp_path))
    proc = subprocess.run([sys.executable, str(ROOT / "demos" / name)], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_buckling_modes_demo(tmp_path):
    """The demo's levels agree with the mode-by-mode theory to 1% even on its small mesh."""
    out = _run_demo("buckling_modes.py", tmp_path)
    errors = [float(e) for e in re.findall(r"error ([+-][0-9.e+-]+)", out)]
    assert len(errors) == 3 and max(abs(e) for e in errors) < 0.01
    assert (tmp_path / "buckling_modes.png").stat().st_size > 10_000
