"""The linear-buckling eigen-solve in units of one factorisation of the tangent, today vs after.

    .venv/bin/python benchmarks/eigensolve.py [--gamma 1e3] [--size 0.15] [--repeats 5]

One tangent K and B = -dK/dp of the stress-free sphere (P2 × HHJ1), the
lowest level's multiplet (2l+1 modes), with the multiplet-completion margin
that ``linear_buckling`` asked at once before (nev = 2l+1 + 2γ^{1/4} + 3) and
without it.  In the same run:

* the unit: one MUMPS factorisation of K (LU or LDLᵀ, each with its symbolic
  analysis and first solve), timed right before each eigen-solve: a row is the
  median of ``--repeats`` such ratios;
* "before": the eigen-solve as it was (Krylov–Schur, shift-and-invert about
  Δp = 0, MUMPS LU, ncv = max(2 nev + 10, nev + 20), tol 1e-10);
* the shift 0.85 p_c of 2026-12-16 (MUMPS LDLᵀ whose inertia checks that no
  level lies below the shift, A − σB formed in place), two subspace sizes
  around its default, a looser tolerance, the multiplet with only the 3 levels
  above it;
* "lean", ``linear_buckling``'s general way: the multiplet alone (nev = 2l+1)
  about 0.95 p_1 (p_1 the theory's lowest level), its completeness counted by
  the LDLᵀ inertia refactored at 1 % above the last level;
* "now", its way for the uniform sphere: the shift 1.5 % above p_1, whose own
  inertia counts the levels below it;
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


def buckling_pencil(model):
    """(K, B) of the model's equilibrium, as ``linear_buckling`` forms them: the tangent K and
    B = -dK/dp along the path (z = dw/dp by an LDLᵀ solve, the central difference of ε·max|z| = 1e-5 R)."""
    from fem_shells.analyses import buckling as ab
    from fem_shells.solvers.eigen import ldlt_solve

    K = model.assemble_jacobian()
    rhs = model.assemble_dvolume()
    rhs.scale(-1.0)
    z = dolfinx.fem.Function(model.space)
    ldlt_solve(K, rhs, compat.petsc_vec(z))
    B, _ = ab._dK_dp_central_difference(model, z, 1e-5)
    return K, B


def main():
    from fem_shells.analyses import buckling as ab
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics import theory
    from fem_shells.physics.shell import ShellModel, ShellParameters
    from fem_shells.solvers.eigen import generalized_eigen

    ap = argparse.ArgumentParser()
    ap.add_argument("--gamma", type=float, default=1e3)
    ap.add_argument("--size", type=float, default=0.15)
    ap.add_argument("--repeats", type=int, default=5, help="factorisation + eigen-solve pairs per row")
    args = ap.parse_args()
    par = ShellParameters.from_gamma(args.gamma)
    model = ShellModel(sphere_mesh(1.0, args.size, 2), par)
    pc = par.critical_pressure
    (p_th, l, mult), = theory.buckling_levels(par.young, par.poisson, par.bending, 1.0, nlevels=1)
    nev = mult + 2 * int(round(args.gamma ** 0.25)) + 3

    K, B = buckling_pencil(model)
    t_lu, t_ldlt = factorisation_time(K, "lu"), factorisation_time(K, "cholesky")

    old_shift = 0.85 * pc    # the automatic shift of 2026-12-16/17, kept for the history rows
    shift = ab._automatic_shift(model, 0.0, 0)          # 0.95 × the theory's lowest level
    gap_shift, gap_nev = ab._gap_shift(model, 0.0, mult, 0.01)
    lean = mult + 3          # the multiplet and the gap above it, no more
    after = dict(target=old_shift, symmetric=True, same_pattern=True)

    def edge(values):           # linear_buckling's edge at p0 = 0, its default multiplet_tol 1 %
        return ab.multiplet_edge(values, 0.0, 0.01)

    def gap_edge(values):       # linear_buckling's count for the shift above the multiplet
        return ab.edge_above_shift(values, mult, gap_shift, edge)

    runs = [("before: shift 0, LU, ncv = max(2nev+10, nev+20)", nev, dict(target=0.0, tol=1e-10)),
            ("shift 0.85 p_c, LDLᵀ, same ncv", nev, dict(after, tol=1e-10)),
            ("shift 0.85 p_c, ncv = nev + 20", nev, dict(after, tol=1e-10, ncv=nev + 20)),
            ("shift 0.85 p_c, ncv = 3 nev", nev, dict(after, tol=1e-10, ncv=3 * nev)),
            ("shift 0.85 p_c, ncv = 3 nev, tol 1e-8", nev, dict(after, tol=1e-8, ncv=3 * nev)),
            (f"shift 0.85 p_c, nev = 2l+1 + 3 = {lean}, ncv = 3 nev", lean,
             dict(after, tol=1e-10, ncv=3 * lean)),
            (f"lean (the general way): shift 0.95 p_1 = {shift / pc:.4f} p_c, nev = 2l+1 = {mult}, "
             "then the edge count (LDLᵀ refactored at 1.01 × the last)", mult,
             dict(after, target=shift, tol=1e-10, count_below=edge)),
            (f"**now, the uniform sphere: shift 1.015 p_1 = {(gap_shift) / pc:.4f} p_c, above the "
             f"multiplet, nev = {gap_nev}; its own inertia is the count**", gap_nev,
             dict(after, target=gap_shift, tol=1e-10, count_below=gap_edge)),
            ("subspace iteration (block solves), ncv = 2 nev", nev,
             dict(after, tol=1e-10, ncv=2 * nev, prefix="bench_subspace_"))]
    PETSc.Options()["bench_subspace_eps_type"] = "subspace"   # read by generalized_eigen's setFromOptions
    PETSc.Log.begin()
    solve_event, block_event = PETSc.Log.Event("MatSolve"), PETSc.Log.Event("MatMatSolve")
    numeric_event = PETSc.Log.Event("MatCholFctrNum")
    rows = []
    units = {"lu": [t_lu], "cholesky": [t_ldlt]}
    for label, n, kw in runs:
        # each repeat: one factorisation timed, then the eigen-solve, and their ratio; the row
        # gives the median ratio over the repeats. The pairs cancel this VM's drift in speed
        # (up to 2× between minutes), which a unit timed once for the whole run does not.
        kind = "cholesky" if kw.get("symmetric") else "lu"
        pairs = []
        for _ in range(args.repeats):
            unit = factorisation_time(K, kind, repeats=1)
            units[kind].append(unit)
            solves0, blocks0, num0 = (e.getPerfInfo() for e in (solve_event, block_event, numeric_event))
            t = time.perf_counter()
            res = generalized_eigen(K, B, n, filter=lambda lam: lam > 0, **kw)
            dt = time.perf_counter() - t
            solves1, blocks1, num1 = (e.getPerfInfo() for e in (solve_event, block_event, numeric_event))
            count, solve_time = solves1["count"] - solves0["count"], solves1["time"] - solves0["time"]
            if blocks1["count"] > blocks0["count"]:      # block solves: count right-hand sides
                count = f"{blocks1['count'] - blocks0['count']} × {kw['ncv']}"
                solve_time = blocks1["time"] - blocks0["time"]
            numeric = num1["count"] - num0["count"] if kw.get("symmetric") else 1
            pairs.append((dt, dt / unit, solve_time / unit))
            if len(pairs) < args.repeats:
                for v in res.vectors:
                    v.destroy()
        dt, ratio, solves = (float(np.median([q[i] for q in pairs])) for i in range(3))
        below = res.shift_inertia[0] - ab._moment_dofs(model) if res.shift_inertia else "–"
        rows.append((label, n, dt, ratio, res.iterations, res.nconv, count, solves, numeric,
                     below, res.values[0] / pc, float(np.max(res.backward_errors)),
                     min(q[1] for q in pairs), max(q[1] for q in pairs)))
        if res.edge_inertia is not None:
            edge_count = res.edge_inertia[1][0] - ab._moment_dofs(model)   # levels below the edge
        print(rows[-1], flush=True)
        for v in res.vectors:
            v.destroy()
    krylov = rows[1:-3]                        # Krylov–Schur about the shift, nev through a multiplet
    lean_row, now = rows[-3], rows[-2]
    solve_share = rows[1][7] / rows[1][6]      # one solve, in factorisations
    blocks, ncv_block = (int(v) for v in rows[-1][6].split(" × "))
    block_share = rows[-1][7] / (blocks * ncv_block)
    t_ldlt = factorisation_time(K, "cholesky", repeats=1)
    t = time.perf_counter()
    full = ab.linear_buckling(model, mult)
    t_full = time.perf_counter() - t

    lines = ["## Eigen-solve in factorisations", "",
             f"`benchmarks/eigensolve.py --gamma {args.gamma:g} --size {args.size:g}` (serial, one run, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, PETSc/SLEPc {PETSc.Sys.getVersion()}, "
             f"{MPI.COMM_WORLD.size} rank, one BLAS thread; each row: {args.repeats} pairs of one "
             "factorisation timed and the eigen-solve right after it, the median of their ratios and "
             "its range: this VM's speed drifts between minutes by up to 2×, the pairs cancel it). "
             f"Stress-free sphere γ = {args.gamma:g}, h = {args.size:g}, {K.getSize()[0]} dofs; "
             f"nev = {nev} (the l = {l} multiplet, {mult} modes, and the completion margin). "
             f"Unit: one MUMPS factorisation + solve of K (symbolic analysis, numeric factorisation, "
             f"one solve), LU {np.median(units['lu']):.2f} s, LDLᵀ {np.median(units['cholesky']):.2f} s "
             f"(medians; range {min(units['cholesky']):.2f}–{max(units['cholesky']):.2f} s for LDLᵀ). p_1 = "
             f"{p_th / pc:.5f} p_c is the exact theory's lowest level (`theory.buckling_levels`).", "",
             "| eigen-solve | nev | wall [s] | factorisations (range) | restarts | converged | solves "
             "| solves in factorisations | numeric factorisations | levels below the shift (inertia) "
             "| lowest p/p_c | max backward error |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, n, dt, ratio, its, nconv, count, solves, numeric, below, p0, bwd, lo, hi in rows:
        lines.append(f"| {label} | {n} | {dt:.2f} | {ratio:.1f} ({lo:.1f}–{hi:.1f}) | {its} | {nconv} | {count} | {solves:.1f} "
                     f"| {numeric} | {below} | {p0:.5f} | {bwd:.1e} |")
    tm = full.timings
    modes = " → ".join(f"{a['mode']} (nev {a['nev']})" for a in full.solve["eigensolves"])
    lines += ["", f"Whole `linear_buckling(model, {mult})` now: {t_full:.2f} s = {t_full / t_ldlt:.1f} "
              f"LDLᵀ factorisations (z solve with inertia + dK/dp: {tm['assemble']:.2f} s, eigen-solve "
              f"{tm['eigensolve']:.2f} s, classification {tm['classify']:.2f} s; its solves: {modes}); "
              f"lowest level {full.levels[0]['pressure'] / pc:.5f} p_c (theory {p_th / pc:.5f}). "
              "Why a shift near the levels: shift-and-invert maps a level Δp to θ = 1/(Δp − σ); about "
              "σ = 0 the wanted levels (0.89–0.95 p_c at γ = 10³) and the next ones (l = 7 at "
              "1.08 p_c) have θ within 20% of each other, about σ = 0.85 p_c they are a factor 2.5–6 "
              "apart, so Krylov–Schur needs fewer restarts. A smaller subspace (ncv = nev + 20) "
              "restarts more; a larger one (3 nev) restarts less and costs more orthogonalisation "
              "per restart.", "",
              f"**The 2l+1 levels in {now[3]:.1f} factorisations** (target ≤ 4; the bold row). "
              f"What made the solve cost {rows[1][3]:.1f} was the margin: the {nev} levels asked cut "
              f"into the next multiplet, and Krylov–Schur converges a part of a near-degenerate cluster "
              f"slowly ({min(r[6] for r in krylov)}–{max(r[6] for r in krylov)} triangular solves "
              "whatever the subspace, the tolerance or a margin of 3). Asked for the multiplet alone "
              f"it takes {lean_row[6]} solves, and its completeness is checked, not bought: the "
              "shift-and-invert matrix is refactored in place at s = 1.01 × the last level (numeric "
              "LDLᵀ only) and by Sylvester its negative pivots beyond the σ block's count the levels "
              f"below s: {edge_count} here, the {mult} found ({lean_row[3]:.1f} factorisations, the "
              "general way, which `linear_buckling` takes when no level lies below its shift). For the "
              "uniform sphere the exact theory says where the multiplet is, so the shift goes just "
              "above it, 1.5 % above p_1, in the 6 % gap below the next level: the inertia of the "
              f"shift's own factorisation counts the levels below it ({now[9]} here), the solve finds "
              f"them all ({now[6]} solves) and nothing is refactored: one numeric LDLᵀ "
              f"(column \"numeric factorisations\"). Only when the mesh puts the last level's edge past the "
              "shift is it counted there (`tests/test_buckling.py::"
              "test_the_uniform_sphere_is_solved_about_a_shift_above_its_multiplet`), and a solve "
              "that fails there is done the general way. One MUMPS "
              f"solve costs {100 * solve_share:.1f} % of a factorisation (it streams the whole factor "
              "through memory twice, at memory bandwidth, where the factorisation runs at BLAS-3 "
              "speed). A block method amortises the factor over many right-hand sides: SLEPc's "
              "subspace iteration (last row) solves a block of ncv at once with MUMPS's multi-RHS "
              f"solve, {solve_share / block_share:.1f}× cheaper per right-hand side, but needs "
              f"{rows[-1][6]} of them: {rows[-1][3]:.1f} factorisations in all.", ""]
    write_section(ROOT / "docs" / "benchmarks.md", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
