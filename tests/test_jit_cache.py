"""Processes that share a cold JIT cache wait for each other's compiles.

ffcx locks a form (or element) by creating its ``.c`` file in the cache; another process that
needs the same module polls for the ``.c.cached`` marker and, after dolfinx's ``timeout``
(10 s by default), raises ``TimeoutError: JIT compilation timed out``. Two runs started
together on an empty cache hit it whenever a compile takes longer than that. Importing
fem_shells must raise the wait for every entry point (run, sweep, demos, tests).

The test stages a compile in progress: it compiles a form into one cache, copies that cache
without the compiled modules and their markers (what a cache holds while another process is
compiling), starts a process on the copy, keeps the modules back for longer than dolfinx's
10 s, then puts them in place. The process must load them and finish.
"""
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from conftest import ROOT

DOLFINX_DEFAULT_WAIT = 10    # s, dolfinx's own JIT timeout on both stacks

SCRIPT = """
import fem_shells.compat                      # what every entry point imports first
from mpi4py import MPI
import dolfinx.fem, dolfinx.mesh, ufl
print("ready", flush=True)
mesh = dolfinx.mesh.create_unit_interval(MPI.COMM_SELF, 4)
x = ufl.SpatialCoordinate(mesh)
print(dolfinx.fem.assemble_scalar(dolfinx.fem.form(x[0] ** 3 * ufl.dx)), flush=True)
"""


def _start(cache: Path) -> subprocess.Popen:
    env = dict(os.environ, XDG_CACHE_HOME=str(cache), PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)


def test_a_process_waits_for_a_compile_another_process_has_under_way(tmp_path):
    warm, cold = tmp_path / "warm", tmp_path / "cold"
    first = _start(warm)
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert abs(float(out.split()[-1]) - 0.25) < 1e-12          # ∫_0^1 x³ dx

    # the cache as it is while another process compiles: the .c lock files, no modules yet
    held = [f for f in warm.rglob("*") if f.is_file() and (f.suffix == ".so" or f.name.endswith(".c.cached"))]
    assert any(f.name.endswith(".c.cached") for f in held)
    shutil.copytree(warm, cold, ignore=lambda d, names: [n for n in names if Path(d, n) in held])

    waiting = _start(cold)
    assert waiting.stdout.readline().strip() == "ready"
    time.sleep(DOLFINX_DEFAULT_WAIT + 2)
    still_waiting = waiting.poll() is None
    for f in sorted(held, key=lambda f: f.name.endswith(".c.cached")):   # modules before markers
        shutil.copy2(f, cold / f.relative_to(warm))
    out, err = waiting.communicate(timeout=300)
    assert still_waiting and waiting.returncode == 0, err
    assert abs(float(out.split()[-1]) - 0.25) < 1e-12
