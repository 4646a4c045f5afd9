"""Factorisations per continuation point: LU bordering + a separate LDLᵀ, or one LDLᵀ for both.

    .venv/bin/python benchmarks/path_factorisations.py [--sizes 0.3 0.15] [--steps 4]

Every accepted point of ``ArcLengthContinuation`` needs the tangent (a bordered solve with
the tangent stiffness J at the converged state) and the stability count (the inertia of the
same J). With the bordering factored by LU, the inertia needs an LDLᵀ of its own; with the
bordering factored by MUMPS LDLᵀ (the default now) that factor gives both. For each mesh size
(stress-free sphere, γ = 10³, P2 geometry, P2 × HHJ1), from the equilibrium at 0.5 p_c, the
same ``--steps`` pressure-controlled steps are taken with each variant, serially, one thread,
in one run: wall and CPU per step, factorisations per step (bordering factorisations; separate
LDLᵀ factorisations for the inertia), and the points reached, which must agree. Writes the
section "Continuation: factorisations per point" of docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)

from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

from fem_shells import compat  # noqa: E402
from fem_shells.analyses.path import ShellPathProblem  # noqa: E402
from fem_shells.mesh import sphere_mesh  # noqa: E402
from fem_shells.physics.shell import ShellModel, ShellParameters  # noqa: E402
from fem_shells.solvers.continuation import ArcLengthContinuation  # noqa: E402
from fem_shells.solvers.newton import solve_equilibrium  # noqa: E402

VARIANTS = {"LU bordering + separate LDLᵀ": {"pc_type": "lu"}, "one LDLᵀ (default)": {}}


def trace(model, x_start, pc, options, steps):
    """``steps`` continuation steps from x_start at 0.5 p_c; counts every factorisation."""
    x_start.copy(compat.petsc_vec(model.state))
    model.state.x.scatter_forward()
    model.pressure.value = 0.5 * pc
    cont = ArcLengthContinuation(ShellPathProblem(model), pressure_scale=pc, ds=0.05, ds_max=0.05,
                                 ds_min=1e-4, petsc_options=options)
    count = {"bordering": 0, "separate": 0}
    factor, separate = cont._factor, cont._ldlt_inertia

    def counted_factor():
        count["bordering"] += cont._J_fresh
        factor()

    def counted_inertia():
        count["separate"] += cont.lin.inertia() is None
        return separate()

    cont._factor, cont._ldlt_inertia = counted_factor, counted_inertia
    cont.start(direction=+1.0)
    for k in count:
        count[k] = 0
    wall, cpu = time.perf_counter(), time.process_time()
    points = [cont.step() for _ in range(steps)]
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    cont.destroy()
    return {"wall": wall / steps, "cpu": cpu / steps, "its": [p.newton_iterations for p in points],
            "bordering": count["bordering"] / steps, "separate": count["separate"] / steps,
            "points": [(p.pressure / pc, p.volume_ratio, p.negative_pressure) for p in points]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.3, 0.15])
    ap.add_argument("--steps", type=int, default=4)
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = []
    for size in args.sizes:
        mesh = sphere_mesh(1.0, size, 2, comm=MPI.COMM_WORLD)
        params = ShellParameters.from_gamma(1e3)
        model = ShellModel(mesh, params)
        pc = params.critical_pressure
        solve_equilibrium(model, pressure=0.5 * pc, steps=3)
        x_start = compat.petsc_vec(model.state).copy()
        dofs = x_start.getSize()
        runs = {name: trace(model, x_start, pc, opts, args.steps) for name, opts in VARIANTS.items()}
        a, b = runs.values()
        gap = max(abs(u - v) for pa, pb in zip(a["points"], b["points"]) for u, v in zip(pa, pb))
        rows.append((size, dofs, runs, gap))
        print(size, dofs, {k: (v["wall"], v["bordering"], v["separate"]) for k, v in runs.items()}, gap, flush=True)
    lines = ["## Continuation: factorisations per point", "",
             f"`benchmarks/path_factorisations.py --sizes {' '.join(f'{s:g}' for s in args.sizes)} --steps {args.steps}` "
             f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.node()}, 2 cores shared with other jobs: "
             f"compare within a row; {compat.STACK}, PETSc {'.'.join(map(str, PETSc.Sys.getVersion()))}; "
             f"total {time.perf_counter() - t0:.0f} s). Stress-free sphere γ = 10³, P2 × HHJ1, pressure control "
             f"from 0.5 p_c, Δs = 0.05, {args.steps} steps per variant, serial, one thread.", "",
             "| h | dofs | bordering | wall per step [s] | CPU per step [s] | corrector iterations | "
             "bordering factorisations per step | separate LDLᵀ per step | p/p_c after the steps |",
             "|---|---|---|---|---|---|---|---|---|"]
    for size, dofs, runs, gap in rows:
        for name, r in runs.items():
            lines.append(f"| {size:g} | {dofs} | {name} | {r['wall']:.2f} | {r['cpu']:.2f} | "
                         f"{', '.join(map(str, r['its']))} | {r['bordering']:.2f} | {r['separate']:.2f} | "
                         f"{r['points'][-1][0]:.8f} |")
    ratios = "; ".join(f"h = {size:g}: CPU {runs['one LDLᵀ (default)']['cpu'] / runs['LU bordering + separate LDLᵀ']['cpu']:.2f}, "
                       f"wall {runs['one LDLᵀ (default)']['wall'] / runs['LU bordering + separate LDLᵀ']['wall']:.2f}, "
                       f"largest difference of p/p_c, V/V0, negative count over the points {gap:.1e}"
                       for size, dofs, runs, gap in rows)
    lines += ["", f"One LDLᵀ / LU + LDLᵀ per step: {ratios}. A point costs the corrector's factorisations plus "
              "one: the tangent's, whose LDLᵀ also gives the stability count (before, plus two).", ""]
    write_section(ROOT / "docs" / "benchmarks.md", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
