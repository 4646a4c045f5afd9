"""The largest shell whose Newton solve and buckling solve fit in a machine's memory, from peak memory measured at growing sizes.

    .venv/bin/python benchmarks/largest_problem.py [--sizes 0.05 0.03] [--gamma 1e3] [--memory-gb 24]

Each mesh size and solve runs in a process of its own (serial, one BLAS thread; the peak
resident memory is a process's): the gmsh sphere, the stress-free P2 × HHJ1 shell, and

* ``newton``: one Newton solve from the unloaded state to 0.5 p_c with the default MUMPS LU;
  recorded: Newton iterations, wall time per iteration, MUMPS INFOG(22) (MB the
  factorisation used), its factor entries INFOG(29);
* ``buckling``: the linearised buckling solve about the unloaded state
  (``analyses.buckling.linear_buckling``, the lowest 11 levels: SLEPc shift-and-invert with
  a MUMPS LDLᵀ, the pencil's dK/dp and the classification); recorded: its wall time and
  the lowest level p/p_c;

and for both the process's peak RSS (mesh generation, form compilation and the Python stack
included).  For each solve the power law RSS = a · dofs^b through the largest two sizes gives
the dofs at which it reaches ``--memory-gb``.  Writes the section "Largest problem in
memory" of docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
from workers import run_worker  # noqa: E402


#: levels of the buckling solve (one l = 5 multiplet of the γ = 10³ sphere)
BUCKLING_LEVELS = 11


def worker(size: float, gamma: float, solve: str, out: str) -> None:
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.shell import ShellModel, ShellParameters
    from fem_shells.solvers.newton import NewtonSolver

    par = ShellParameters.from_gamma(gamma)
    t = time.perf_counter()
    model = ShellModel(sphere_mesh(1.0, size, 2), par)
    setup = time.perf_counter() - t
    dofs = model.space.dofmap.index_map.size_global * model.space.dofmap.index_map_bs
    if solve == "buckling":
        from fem_shells.analyses.buckling import linear_buckling

        t = time.perf_counter()
        result = linear_buckling(model, BUCKLING_LEVELS)
        rec = {"size": size, "dofs": dofs, "solve": solve, "wall": time.perf_counter() - t, "setup": setup,
               "levels": len(result.levels), "lowest": result.levels[0]["pressure"] / par.critical_pressure,
               "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}   # Linux: kB
        Path(out).write_text(json.dumps([rec]))
        return
    newton = NewtonSolver(model)
    t = time.perf_counter()
    iterations, _ = newton.solve(pressure=0.5 * par.critical_pressure)
    wall = time.perf_counter() - t
    F = newton.lin.ksp.getPC().getFactorMatrix()
    rec = {"size": size, "dofs": dofs, "solve": solve, "iterations": iterations, "per_iteration": wall / max(iterations, 1), "setup": setup,
           "mumps_mb": int(F.getMumpsInfog(22)), "factor_entries": int(F.getMumpsInfog(29)),
           "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}   # Linux: kB
    newton.destroy()
    Path(out).write_text(json.dumps([rec]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.05, 0.03])
    ap.add_argument("--gamma", type=float, default=1e3)
    ap.add_argument("--memory-gb", type=float, default=24.0)
    ap.add_argument("--worker", action="store_true")
    ap.add_argument("--size", type=float, help="the worker's mesh size")
    ap.add_argument("--solve", choices=["newton", "buckling"], default="newton", help="the worker's solve")
    ap.add_argument("--json")
    args = ap.parse_args()
    if args.worker:
        return worker(args.size, args.gamma, args.solve, args.json)
    if len(args.sizes) < 2:
        sys.exit("largest_problem.py: --sizes needs at least two mesh sizes to fit the growth of memory")
    t0 = time.perf_counter()
    recs = {solve: sorted((run_worker(__file__, 1, ["--size", str(h), "--gamma", str(args.gamma), "--solve", solve])[0]
                           for h in args.sizes), key=lambda r: r["dofs"]) for solve in ("newton", "buckling")}
    import numpy as np
    import dolfinx
    from petsc4py import PETSc

    def reach(rows):
        """The power law of peak RSS through the largest two sizes, and where it reaches the limit."""
        (n0, m0), (n1, m1) = [(r["dofs"], r["rss_mb"]) for r in rows[-2:]]
        b = np.log(m1 / m0) / np.log(n1 / n0)
        return n0, n1, b, n1 * (args.memory_gb * 1024.0 / m1) ** (1.0 / b)

    lines = ["## Largest problem in memory", "",
             f"`benchmarks/largest_problem.py --sizes {' '.join(f'{h:g}' for h in args.sizes)} --gamma {args.gamma:g} "
             f"--memory-gb {args.memory_gb:g}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{platform.machine()}, {os.cpu_count()} cores, serial, one BLAS thread; dolfinx {dolfinx.__version__}, "
             f"PETSc {'.'.join(map(str, PETSc.Sys.getVersion()))} + MUMPS; total {time.perf_counter() - t0:.0f} s). "
             f"Stress-free sphere γ = {args.gamma:g}, P2 × HHJ1, each size and solve a process of its own; RSS: "
             "the process's peak resident memory, mesh generation and form compilation included.", "",
             "One Newton solve from the unloaded state to 0.5 p_c (MUMPS LU):", "",
             "| h | dofs | Newton iterations | per iteration [s] | factor entries | MUMPS MB | RSS MB | RSS kB/dof |",
             "|---|---|---|---|---|---|---|---|"]
    for r in recs["newton"]:
        lines.append(f"| {r['size']:g} | {r['dofs']} | {r['iterations']} | {r['per_iteration']:.1f} | "
                     f"{r['factor_entries']} | {r['mumps_mb']} | {r['rss_mb']:.0f} | {1024 * r['rss_mb'] / r['dofs']:.1f} |")
    lines += ["", f"The linearised buckling solve about the unloaded state (`linear_buckling`, the lowest "
              f"{BUCKLING_LEVELS} levels):", "",
              "| h | dofs | wall [s] | levels | lowest p/p_c | RSS MB | RSS kB/dof |", "|---|---|---|---|---|---|---|"]
    for r in recs["buckling"]:
        lines.append(f"| {r['size']:g} | {r['dofs']} | {r['wall']:.1f} | {r['levels']} | {r['lowest']:.5f} | "
                     f"{r['rss_mb']:.0f} | {1024 * r['rss_mb'] / r['dofs']:.1f} |")
    lines.append("")
    for solve, name in (("newton", "a Newton solve"), ("buckling", "a buckling solve")):
        n0, n1, b, n_max = reach(recs[solve])
        lines.append(f"{name[0].upper()}{name[1:]}: peak RSS grows like dofs^{b:.2f} between the largest two sizes "
                     f"({n0} → {n1} dofs); along that power law {name} reaches {args.memory_gb:g} GB at "
                     f"≈ {n_max:.2g} dofs ({n_max / n1:.1f}× the largest size measured).")
    write_section(ROOT / "docs" / "benchmarks.md", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
