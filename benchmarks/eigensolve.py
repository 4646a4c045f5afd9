"""The linear-buckling eigen-solve in units of one factorisation of the tangent, today vs after.

    .venv/bin/python benchmarks/eigensolve.py [--gamma 1e3] [--size 0.15]

One tangent K and B = -dK/dp of the stress-free sphere (P2 × HHJ1), the
lowest level's multiplet (2l+1 modes), with the multiplet-completion margin
that ``linear_buckling`` asked at once before (nev = 2l+1 + 2γ^{1/4} + 3) and
without it.  In the same run:

* the unit: one MUMPS factorisation of K (LU or LDLᵀ, best of 3, each with
  its first solve), timed again just before each measurement;
* "before": the eigen-solve as it was (Krylov–Schur, shift-and-invert about
  Δp = 0, MUMPS LU, ncv = max(2 nev + 10, nev + 20), tol 1e-10);
* "after": the shifted configuration (shift 0.85 (p_c − p0),
  MUMPS LDLᵀ whose inertia checks that no level lies below the shift, A − σB
  formed in place), and two subspace sizes around its default; a looser
  tolerance; the multiplet with only the 3 levels above it (``lean``);
* "now": ``linear_buckling``'s default, the multiplet alone (nev = 2l+1), its
  completeness counted by the LDLᵀ inertia at 1 % above the last level;
* per run the triangular solves (PETSc's MatSolve count and time, in units);
* the whole ``linear_buckling`` call (z solve, dK/dp, eigen-solve, classification).

Writes the table into docs/benchmarks.md (section "Eigen-solve in factorisations").
"""
import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
from fem_shells import compat

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
from factorisation import factorisation_time  # noqa: E402


def main():
    from fem_shells.analyses import buckling as ab
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics import theory
    from fem_shells.physics.shell import ShellModel, ShellParameters
    from fem_shells.solvers.buckling import generalized_eigen, ldlt_solve

    ap = argparse.ArgumentParser()
    ap.add_argument("--gamma", type=float, default=1e3)
    ap.add_argument("--size", type=float, default=0.15)
    args = ap.parse_args()
    par = ShellParameters.from_gamma(args.gamma)
    model = ShellModel(sphere_mesh(1.0, args.size, 2), par)
    pc = par.critical_pressure
    (p_th, l, mult), = theory.buckling_levels(par.young, par.poisson, par.bending, 1.0, nlevels=1)
    nev = mult + 2 * int(round(args.gamma ** 0.25)) + 3

    K = model.assemble_jacobian()
    rhs = model.assemble_dvolume()
    rhs.scale(-1.0)
    z = dolfinx.fem.Function(model.space)
    ldlt_solve(K, rhs, compat.petsc_vec(z))
    B, dg = ab._dK_dp_central_difference(model, z, 1e-5)
    t_lu, t_ldlt = factorisation_time(K, "lu"), factorisation_time(K, "cholesky")

    shift = ab._automatic_shift(model, 0.0, 0)
    lean = mult + 3          # the multiplet and the gap above it, no more
    after = dict(target=shift, symmetric=True, same_pattern=True)

    def edge(values):           # linear_buckling's edge at p0 = 0, its default multiplet_tol 1 %
        return ab.multiplet_edge(values, 0.0, 0.01)

    runs = [("before: shift 0, LU, ncv = max(2nev+10, nev+20)", nev, dict(target=0.0, tol=1e-10)),
            ("shift 0.85 p_c, LDLᵀ, same ncv", nev, dict(after, tol=1e-10)),
            ("shift 0.85 p_c, ncv = nev + 20", nev, dict(after, tol=1e-10, ncv=nev + 20)),
            ("shift 0.85 p_c, ncv = 3 nev", nev, dict(after, tol=1e-10, ncv=3 * nev)),
            ("shift 0.85 p_c, ncv = 3 nev, tol 1e-8", nev, dict(after, tol=1e-8, ncv=3 * nev)),
            (f"shift 0.85 p_c, nev = 2l+1 + 3 = {lean}, ncv = 3 nev", lean,
             dict(after, tol=1e-10, ncv=3 * lean)),
            (f"**now: nev = 2l+1 = {mult}, then the edge count** (LDLᵀ refactored at 1.01 × the last)", mult,
             dict(after, tol=1e-10, count_below=edge)),
            ("subspace iteration (block solves), ncv = 2 nev", nev,
             dict(after, tol=1e-10, ncv=2 * nev, prefix="bench_subspace_"))]
    PETSc.Options()["bench_subspace_eps_type"] = "subspace"   # read by generalized_eigen's setFromOptions
    PETSc.Log.begin()
    solve_event, block_event = PETSc.Log.Event("MatSolve"), PETSc.Log.Event("MatMatSolve")
    rows = []
    for label, n, kw in runs:
        # the unit measured right before each solve: the shared machine's load drifts
        unit = factorisation_time(K, "cholesky" if kw.get("symmetric") else "lu")
        solves0, blocks0 = solve_event.getPerfInfo(), block_event.getPerfInfo()
        t = time.perf_counter()
        res = generalized_eigen(K, B, n, filter=lambda lam: lam > 0, **kw)
        dt = time.perf_counter() - t
        solves1, blocks1 = solve_event.getPerfInfo(), block_event.getPerfInfo()
        count, solve_time = solves1["count"] - solves0["count"], solves1["time"] - solves0["time"]
        if blocks1["count"] > blocks0["count"]:      # block solves: count right-hand sides
            count = f"{blocks1['count'] - blocks0['count']} × {kw['ncv']}"
            solve_time = blocks1["time"] - blocks0["time"]
        rows.append((label, n, dt, dt / unit, res.iterations, res.nconv, count, solve_time / unit,
                     res.values[0] / pc, float(np.max(res.backward_errors))))
        if res.edge_inertia is not None:
            edge_count = res.edge_inertia[1][0] - ab._moment_dofs(model)   # levels below the edge
        print(rows[-1], flush=True)
        for v in res.vectors:
            v.destroy()
    krylov = rows[1:-2]                        # Krylov–Schur about the shift, nev through a multiplet
    now = rows[-2]
    solve_share = rows[1][7] / rows[1][6]      # one solve, in factorisations
    blocks, ncv_block = (int(v) for v in rows[-1][6].split(" × "))
    block_share = rows[-1][7] / (blocks * ncv_block)
    t_ldlt = factorisation_time(K, "cholesky")
    t = time.perf_counter()
    full = ab.linear_buckling(model, mult)
    t_full = time.perf_counter() - t

    lines = ["## Eigen-solve in factorisations", "",
             f"`benchmarks/eigensolve.py --gamma {args.gamma:g} --size {args.size:g}` (serial, one run, "
             f"{time.strftime('%Y-%m-%d')}, PETSc/SLEPc {PETSc.Sys.getVersion()}, {MPI.COMM_WORLD.size} rank; "
             "compare the ratios, not the seconds: the same factorisation varies run to run on this VM by up to 2×). "
             f"Stress-free sphere γ = {args.gamma:g}, h = {args.size:g}, {K.getSize()[0]} dofs; "
             f"nev = {nev} (the l = {l} multiplet, {mult} modes, and the completion margin). "
             f"Unit: one MUMPS factorisation + solve of K, LU {t_lu:.2f} s, LDLᵀ {t_ldlt:.2f} s "
             "(measured at the start; each run below is divided by the factorisation it uses, "
             "timed again just before it).", "",
             "| eigen-solve | nev | wall [s] | factorisations | restarts | converged | solves "
             "| solves in factorisations | lowest p/p_c | max backward error |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, n, dt, ratio, its, nconv, count, solves, p0, bwd in rows:
        lines.append(f"| {label} | {n} | {dt:.2f} | {ratio:.1f} | {its} | {nconv} | {count} | {solves:.1f} "
                     f"| {p0:.5f} | {bwd:.1e} |")
    tm = full.timings
    lines += ["", f"Whole `linear_buckling(model, {mult})` now: {t_full:.2f} s = {t_full / t_ldlt:.1f} "
              f"LDLᵀ factorisations (z solve with inertia + dK/dp: {tm['assemble']:.2f} s, eigen-solve "
              f"{tm['eigensolve']:.2f} s, classification {tm['classify']:.2f} s); lowest level "
              f"{full.levels[0]['pressure'] / pc:.5f} p_c (theory {p_th / pc:.5f}). Why the shift: "
              "shift-and-invert maps a level Δp to θ = 1/(Δp − σ); about σ = 0 the wanted levels "
              "(0.89–0.95 p_c at γ = 10³) and the next ones (l = 7 at 1.08 p_c) have θ within 20% "
              "of each other, about σ = 0.85 p_c they are a factor 2.5–6 apart, so Krylov–Schur "
              "needs fewer restarts. The LDLᵀ factorisation costs what LU does here, and its inertia "
              "counts the levels below the shift (Sylvester, the base state being stable): a shift "
              "above a level is detected and the solve repeated about 0. A smaller subspace "
              "(ncv = nev + 20) restarts more; a larger one (3 nev) restarts less and costs more "
              "orthogonalisation per restart.", "",
              f"**The 2l+1 levels in {now[3]:.1f} factorisations** (target ≤ 4; the edge-count row). "
              f"What made the solve cost {rows[1][3]:.1f} was the margin, not the shift or the subspace: "
              f"the {nev} levels asked cut into the next multiplet, and Krylov–Schur converges a part of "
              f"a near-degenerate cluster slowly ({min(r[6] for r in krylov)}–{max(r[6] for r in krylov)} "
              f"triangular solves whatever the subspace, the tolerance or a margin of 3). Asked for the "
              f"multiplet alone it takes {now[6]} solves; its completeness is then checked, not bought: "
              "the shift-and-invert matrix is refactored in place at s = 1.01 × the last level "
              "(numeric LDLᵀ only, the symbolic analysis kept) and by Sylvester its negative pivots "
              f"beyond the σ block's count the levels below s: {edge_count} here, the {mult} found. "
              "`linear_buckling` does this by default (a stable base, the automatic shift), and "
              "asks the margin only when the count says the last multiplet goes on "
              "(`tests/test_buckling.py::test_last_multiplet_is_completed`). One MUMPS solve costs "
              f"{100 * solve_share:.1f} % of a factorisation (it streams the whole factor through memory "
              "twice, at memory bandwidth, where the factorisation runs at BLAS-3 speed). A block "
              "method amortises the factor over many right-hand sides: SLEPc's subspace iteration "
              "(last row) solves a block of ncv at once with MUMPS's multi-RHS solve, "
              f"{solve_share / block_share:.1f}× cheaper per right-hand side, but needs "
              f"{rows[-1][6]} of them: {rows[-1][3]:.1f} factorisations in all.", ""]
    write_section(ROOT / "docs" / "benchmarks.md", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
