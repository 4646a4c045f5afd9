"""The same shell problem on both supported stacks, in one run: numbers and speed.

    .venv/bin/python benchmarks/stacks.py      # needs .venv and .venv-current (make setup setup-current)

Each stack's interpreter (``.venv``: Debian 12's dolfinx 0.5.2 / PETSc 3.18;
``.venv-current``: PyPI dolfinx 0.11 / PETSc 3.25) runs the same child script
in a subprocess, serially, with one thread: the demo's shell (γ = 10³, P2 × HHJ1 on
one sphere mesh, the same node/cell arrays for both: Debian's gmsh 4.8 makes them
and the child reads them from a file; each gmsh meshes a spec differently), its form
compilation, one tangent assembly, one MUMPS LU factorisation + solve of that
tangent (best of 3), the pressure-controlled Newton solve to p = p_c/2 in 4 load
steps, and the linear buckling eigensolve about that state (SLEPc shift-and-invert,
10 modes). The JIT caches are warmed first on a coarse mesh (the forms do not depend
on it); ``--size H`` sets the measured mesh (default 0.2).
Writes the table into docs/stacks.md (section "Same problem on both stacks").
"""
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
from fem_shells.mesh import SphereMeshSpec, sphere_arrays  # noqa: E402
STACKS = {"Debian 12 (.venv)": ROOT / ".venv/bin/python", "current (.venv-current)": ROOT / ".venv-current/bin/python"}

CHILD = r"""
import json, time
t0 = time.perf_counter()
from fem_shells import compat
from fem_shells.mesh import GMSH_TRIANGLE
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.linear import LinearSolver
from fem_shells.solvers.newton import solve_equilibrium
from fem_shells.analyses.buckling import linear_buckling
from petsc4py import PETSc
import sys
import numpy as np
from mpi4py import MPI
t_import = time.perf_counter() - t0
params = ShellParameters.from_gamma(1e3, young=1e3)
with np.load(sys.argv[1]) as arrays:
    mesh = compat.mesh_from_arrays(MPI.COMM_WORLD, arrays["nodes"], arrays["cells"], GMSH_TRIANGLE[2])
t = time.perf_counter()
model = ShellModel(mesh, params)
t_build = time.perf_counter() - t
assembly, factor = [], []
A = model.assemble_jacobian()
b = model.assemble_dvolume()
x = b.duplicate()
for _ in range(3):
    t = time.perf_counter()
    model.assemble_jacobian(A)
    assembly.append(time.perf_counter() - t)
    solver = LinearSolver(model.comm, A)
    t = time.perf_counter()
    solver.solve(b, x)
    factor.append(time.perf_counter() - t)
    solver.destroy()
t = time.perf_counter()
res = solve_equilibrium(model, pressure=0.5 * params.critical_pressure, steps=4)
t_newton = time.perf_counter() - t
t = time.perf_counter()
buck = linear_buckling(model, nmodes=10)
t_eigen = time.perf_counter() - t
first = min(buck.levels, key=lambda m: m["pressure"])
print(json.dumps({"stack": compat.STACK, "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
                  "dofs": A.getSize()[0], "import": t_import, "build": t_build,
                  "assembly": min(assembly), "factor_and_solve": min(factor), "newton_wall": t_newton,
                  "newton_iterations": res.newton_iterations, "volume_ratio": res.volume_ratio,
                  "stretching": res.energy["stretching"], "bending": res.energy["bending"],
                  "compliance": b.dot(x), "x_norm": x.norm(),
                  "x_u_norm": float((x.getArray()[model.u_space[2]] ** 2).sum() ** 0.5), "eigen_wall": t_eigen,
                  "first_level": first["pressure"] / params.critical_pressure, "first_l": first["l"]}))
"""


def measure(python: Path, size: float) -> dict:
    """Run CHILD under ``python`` on the h = ``size`` sphere meshed by the parent's gmsh."""
    nodes, cells = sphere_arrays(SphereMeshSpec(1.0, size, 2))
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as folder:
        arrays = Path(folder) / "sphere.npz"
        np.savez(arrays, nodes=nodes, cells=cells)
        out = subprocess.run([str(python), "-c", CHILD, str(arrays)], env=env, capture_output=True, text=True, cwd=ROOT)
    if out.returncode:
        raise SystemExit(f"{python}: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    missing = [str(p) for p in STACKS.values() if not p.exists()]
    if missing:
        raise SystemExit(f"missing {', '.join(missing)}: run `make setup setup-current` first")
    size = float(sys.argv[sys.argv.index("--size") + 1]) if "--size" in sys.argv else 0.2
    for python in STACKS.values():   # warm the JIT caches: time warm runs only
        measure(python, 0.5)
    rows = {name: measure(python, size) for name, python in STACKS.items()}
    a, b = rows.values()
    lines = ["## Same problem on both stacks", "",
             f"`benchmarks/stacks.py --size {size}`: the demo's shell (γ = 10³, P2 × HHJ1, h = {size}, {a['dofs']} dofs), "
             "serial, one thread, warm JIT caches, both stacks measured in the same run "
             f"(2-core machine shared with other jobs: times are indicative, ratios within one run).", "",
             "| | " + " | ".join(f"{n}: {r['stack']}, PETSc {r['petsc']}" for n, r in rows.items()) + " |",
             "|---|" + "---|" * len(rows)]

    def row(label, key, fmt):
        lines.append(f"| {label} | " + " | ".join(format(r[key], fmt) for r in rows.values()) + " |")

    row("import fem_shells + dolfinx + petsc4py [s]", "import", ".2f")
    row("ShellModel (forms from the JIT cache) [s]", "build", ".2f")
    row("one tangent assembly [s]", "assembly", ".3f")
    row("one MUMPS LU factorisation + solve [s]", "factor_and_solve", ".2f")
    row("Newton to p = p_c/2, 4 load steps [s]", "newton_wall", ".2f")
    row("Newton iterations (total)", "newton_iterations", "d")
    row("buckling eigensolve, 10 modes, about p_c/2 [s]", "eigen_wall", ".2f")
    row("lowest buckling level p/p_c", "first_level", ".10f")
    row("its l", "first_l", "d")
    row("V/V0 at p = p_c/2", "volume_ratio", ".12f")
    row("stretching energy", "stretching", ".10e")
    row("bending energy", "bending", ".10e")
    row("dV/dwᵀ K⁻¹ dV/dw at the rest state", "compliance", ".12e")
    row("‖x‖, x = K⁻¹ dV/dw, all dofs", "x_norm", ".12e")
    row("‖x‖ over the displacement dofs", "x_u_norm", ".12e")
    keys = ("volume_ratio", "stretching", "bending", "compliance", "x_u_norm", "first_level")
    rel = max(abs(a[k] - b[k]) / abs(a[k]) for k in keys)
    lines += ["", f"Largest relative difference of the six invariants (V/V0, energies, dV/dwᵀ K⁻¹ dV/dw, "
              f"‖x_u‖, lowest level; not ‖x‖ over all dofs: the σ coefficients are in each basix's HHJ basis): {rel:.1e}. Time ratios (current / Debian 12): "
              + ", ".join(f"{k} {b[k] / a[k]:.2f}" for k in ("assembly", "factor_and_solve", "newton_wall",
                                                           "eigen_wall")) + ".", ""]
    write_section(ROOT / "docs" / "stacks.md", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
