"""The same shell problem on both supported stacks, in one run: numbers and speed.

    .venv/bin/python benchmarks/stacks.py      # needs .venv and .venv-current (make setup setup-current)

Each stack's interpreter (``.venv``: Debian 12's dolfinx 0.5.2 / PETSc 3.18;
``.venv-current``: PyPI dolfinx 0.11 / PETSc 3.25) runs the same child script
in a subprocess, serially, with one thread: the demo's shell (γ = 10³, P2 × HHJ1 on
the cached h = 0.15 sphere mesh, the same node/cell arrays for both), its form
compilation, one tangent assembly, one MUMPS LU factorisation + solve of that
tangent (best of 3), and the pressure-controlled Newton solve to p = p_c/2 in 4 load
steps. Writes the table into docs/stacks.md (section "Same problem on both stacks").
"""
import json
import os
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STACKS = {"Debian 12 (.venv)": ROOT / ".venv/bin/python", "current (.venv-current)": ROOT / ".venv-current/bin/python"}

CHILD = r"""
import json, time
t0 = time.perf_counter()
from fem_shells import compat
from fem_shells.mesh import sphere_mesh
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.linear import LinearSolver
from fem_shells.solvers.newton import solve_equilibrium
from petsc4py import PETSc
t_import = time.perf_counter() - t0
params = ShellParameters.from_gamma(1e3, young=1e3)
mesh = sphere_mesh(1.0, 0.15, 2)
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
print(json.dumps({"stack": compat.STACK, "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
                  "dofs": A.getSize()[0], "import": t_import, "build": t_build,
                  "assembly": min(assembly), "factor_and_solve": min(factor), "newton_wall": t_newton,
                  "newton_iterations": res.newton_iterations, "volume_ratio": res.volume_ratio,
                  "stretching": res.energy["stretching"], "bending": res.energy["bending"],
                  "dx_norm": x.norm()}))
"""


def measure(python: Path) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([str(python), "-c", CHILD], env=env, capture_output=True, text=True, cwd=ROOT)
    if out.returncode:
        raise SystemExit(f"{python}: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    missing = [str(p) for p in STACKS.values() if not p.exists()]
    if missing:
        raise SystemExit(f"missing {', '.join(missing)}: run `make setup setup-current` first")
    for python in STACKS.values():   # warm the mesh cache and the JIT caches: time warm runs only
        measure(python)
    rows = {name: measure(python) for name, python in STACKS.items()}
    a, b = rows.values()
    lines = ["## Same problem on both stacks", "",
             f"`benchmarks/stacks.py`: the demo's shell (γ = 10³, P2 × HHJ1, h = 0.15, {a['dofs']} dofs), "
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
    row("V/V0 at p = p_c/2", "volume_ratio", ".12f")
    row("stretching energy", "stretching", ".10e")
    row("bending energy", "bending", ".10e")
    row("‖K⁻¹ dV/dw‖ at the rest state", "dx_norm", ".12e")
    rel = max(abs(a[k] - b[k]) / abs(a[k]) for k in ("volume_ratio", "stretching", "bending", "dx_norm"))
    lines += ["", f"Largest relative difference of the four numbers: {rel:.1e}.", ""]
    md = ROOT / "docs" / "stacks.md"
    text = md.read_text()
    section = "\n".join(lines)
    if "## Same problem on both stacks" in text:
        text = re.sub(r"## Same problem on both stacks.*?(?=\n## |\Z)", lambda _: section, text, flags=re.S)
    else:
        text = text.rstrip() + "\n\n" + section
    md.write_text(text.rstrip() + "\n")
    print(section)


if __name__ == "__main__":
    main()
