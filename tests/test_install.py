"""The project's interpreter ignores a user's own packages (~/.local), and says so when shadowed.

A fake user site (a temporary HOME) holds a dummy numpy 2.0.0, as `pip install --user
numpy` would leave it."""
import subprocess
import sys
from pathlib import Path

import pytest

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


@pytest.fixture
def fake_user_site(tmp_path):
    site = tmp_path / ".local" / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" / "site-packages"
    (site / "numpy").mkdir(parents=True)
    (site / "numpy" / "__init__.py").write_text('__version__ = "2.0.0"\n')
    return tmp_path, site


def _run(cmd, env):
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONNOUSERSITE", "PYTHONPATH")} | env
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)


def test_venv_python_and_console_script_ignore_the_user_site(fake_user_site):
    home, _ = fake_user_site
    proc = _run([sys.executable, "-c", "import numpy, site; print(numpy.__version__, site.ENABLE_USER_SITE)"],
                {"HOME": str(home)})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() != ["2.0.0", "True"] and proc.stdout.split()[1] == "False", proc.stdout
    proc = _run([str(BIN / "fem-shells"), "check", "scenes/sphere_buckling.toml"], {"HOME": str(home)})
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_a_shadowing_numpy_is_named_in_one_line_with_the_fix(fake_user_site):
    _, site = fake_user_site
    proc = _run([sys.executable, "-c", "import fem_shells"], {"PYTHONPATH": str(site)})
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "numpy 2.0.0" in lines[0] and "PYTHONNOUSERSITE=1" in lines[0]
