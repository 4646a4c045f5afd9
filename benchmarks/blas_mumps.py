"""MUMPS factorisation time with the reference BLAS and with OpenBLAS, in one run.

    .venv/bin/python benchmarks/blas_mumps.py

Debian's PETSc calls whatever libblas.so.3 the alternatives system points to.
Without an optimised BLAS that is the reference (netlib) one, and the MUMPS
factorisation of the shell tangent is several times slower. This script
factorises the same tangent (the demo's mesh, 16k dofs) in two subprocesses
that differ only in which BLAS/LAPACK the dynamic loader finds first, and
writes the table to docs/benchmarks.md (section "BLAS under MUMPS").
"""
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
REFERENCE = "/usr/lib/x86_64-linux-gnu/blas:/usr/lib/x86_64-linux-gnu/lapack"

CHILD = r"""
import json, time
from fem_shells.mesh import sphere_mesh
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.linear import LinearSolver
model = ShellModel(sphere_mesh(1.0, 0.15, 2), ShellParameters.from_gamma(1e3))
A = model.assemble_jacobian()
b = model.assemble_dvolume()
x = b.duplicate()
times = []
for _ in range(3):
    solver = LinearSolver(model.comm, A)
    t = time.perf_counter()
    solver.solve(b, x)
    times.append(time.perf_counter() - t)
    solver.destroy()
print(json.dumps({"dofs": A.getSize()[0], "factor_and_solve": min(times)}))
"""


def measure(library_path: str | None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    if library_path:
        env["LD_LIBRARY_PATH"] = library_path + ":" + env.get("LD_LIBRARY_PATH", "")
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ref, opt = measure(REFERENCE), measure(None)
    blas = os.path.realpath("/usr/lib/x86_64-linux-gnu/libblas.so.3")
    lines = ["## BLAS under MUMPS", "",
             "One MUMPS LU factorisation + solve of the shell tangent (P2 × HHJ1, h = 0.15, "
             f"{ref['dofs']} dofs), best of 3, both measured in the same run of "
             "`benchmarks/blas_mumps.py` (serial, 2-core machine).", "",
             "| BLAS | factor + solve [s] |", "|---|---|",
             f"| reference (netlib) | {ref['factor_and_solve']:.2f} |",
             f"| default: `{blas}` | {opt['factor_and_solve']:.2f} |", "",
             f"Ratio: {ref['factor_and_solve'] / opt['factor_and_solve']:.1f}×. This is why the "
             "Makefile installs `libopenblas0-pthread`.", ""]
    write_section(ROOT / "docs" / "benchmarks.md", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
