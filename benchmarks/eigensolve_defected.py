"""The eigen-solve of a defected shell, in units of one factorisation of its tangent.

    .venv/bin/python benchmarks/eigensolve_defected.py [--gamma 1e3] [--size 0.15] [--core 0.1] [--repeats 5]

The icosahedral shell (12 disclinations of charge +1, core radius ``--core``, flat rest
curvature) at rest, whose lowest buckling levels lie near 0.5 p_c: far below the uniform
sphere's (0.89 p_c at γ = 10³), so below the automatic shift (0.95 of the sphere's lowest
level) that ``linear_buckling`` takes when nothing else is known.  The wanted levels: the
lowest split multiplets (a triplet and a quadruplet at γ = 10³, a = 0.1), ``nmodes`` of them.
In the same run, each row the median of ``--repeats`` pairs of one LDLᵀ factorisation timed
and the eigen-solve right after it (this VM's speed drifts by up to 2× between minutes):

* "before" (the general way until 2026-12-17): the nearest-shift ranking at the automatic
  shift asks ``nmodes``, the inertia shows levels below the shift that it missed, and the
  solve is repeated about Δp = 0 with the margin (nev = nmodes + 2γ^{1/4} + 3);
* the automatic shift (2026-12-17 until the probe; now when it is passed as ``target``): the
  shift's inertia counts the n levels below it and the solve asks all n, ranked below the
  shift first (``generalized_eigen(below_first=...)``): one factorisation, and the n found
  are proven complete by Sylvester;
* "now": the probe, ``block_krylov_levels`` on K⁻¹B with the z solve's LDLᵀ of K (multi-RHS
  solves), estimates the nmodes lowest; the shift goes 1.5 % above the last estimate and
  the same solve follows there, with the n its inertia counts below it;
* a shift from a neighbouring solve (1.5 % above the last wanted level, as a sweep or a
  path would pass it as ``target``): the same, with n = the levels wanted;
* about Δp = 0 with the margin (``linear_buckling(target=0)``, the path onset's shift): K
  factorised again by the shift-and-invert (before 2026-12-18), and the z solve's LDLᵀ of K
  solving with it (now; ``generalized_eigen(factorised=...)``), its factorisation not timed;
* two ways tried with that factorisation and not built: the nmodes about 0 and then the edge
  count; a loose probe about 0 (tol 10⁻³) whose nmodes-th level × 1.015 is the shift;
* the whole ``linear_buckling`` call (z solve, dK/dp, eigen-solve, classification).

Writes the table into docs/benchmarks.md (section "Eigen-solve of a defected shell").
"""
import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
from eigensolve import buckling_pencil  # noqa: E402
from factorisation import factorisation_time  # noqa: E402


def paired(K, solve, repeats, factorised=False):
    """``repeats`` pairs of one LDLᵀ factorisation of K timed and ``solve()`` right after it:
    (median ratio, lowest, highest, median wall time [s], numeric LDLᵀ factorisations of the
    last solve (PETSc's MatCholFctrNum count), the last solve's result). ``factorised``: K's
    LDLᵀ is done before the clock starts, as the z solve has done it in ``linear_buckling``,
    and passed as ``solve(ksp)``."""
    from fem_shells.solvers.eigen import ldlt_factorisation

    numeric = PETSc.Log.Event("MatCholFctrNum")
    pairs = []
    for _ in range(repeats):
        unit = factorisation_time(K, "cholesky", repeats=1)
        with ldlt_factorisation(K) as ldlt:
            if factorised:
                ldlt.inertia()             # the z solve's factorisation, not timed
            before = numeric.getPerfInfo()["count"]
            t = time.perf_counter()
            result = solve(ldlt.ksp) if factorised else solve()
            dt = time.perf_counter() - t
        pairs.append((dt / unit, dt, numeric.getPerfInfo()["count"] - before))
    ratios = [r for r, _, _ in pairs]
    return (float(np.median(ratios)), min(ratios), max(ratios), float(np.median([d for _, d, _ in pairs])),
            pairs[-1][2], result)


def main():
    from fem_shells.analyses import buckling as ab
    from fem_shells.analyses import metric as am
    from fem_shells.analyses.defects import ramp_rest_metric
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.defects import layout_disclinations
    from fem_shells.physics.shell import ShellModel, ShellParameters
    from fem_shells.solvers.eigen import block_krylov_levels, generalized_eigen

    ap = argparse.ArgumentParser()
    ap.add_argument("--gamma", type=float, default=1e3)
    ap.add_argument("--size", type=float, default=0.15)
    ap.add_argument("--core", type=float, default=0.1, help="disclination core radius a / R")
    ap.add_argument("--nmodes", type=int, default=7, help="levels wanted (default: the triplet and quadruplet)")
    ap.add_argument("--repeats", type=int, default=5, help="factorisation + eigen-solve pairs per row")
    args = ap.parse_args()
    PETSc.Log.begin()                      # for the MatCholFctrNum count

    d = layout_disclinations("icosahedral")
    mesh = sphere_mesh(1.0, args.size, 2, refine_points=[x.position for x in d], core_size=args.core / 2,
                       node_points=True)
    par = ShellParameters.from_gamma(args.gamma, rest_curvature="flat")
    model = ShellModel(mesh, par, omega=am.rest_conformal_factor(mesh, d, args.core, 1.0, "fem"))
    ramp_rest_metric(model, d, steps=4, branch="outward")
    pc = par.critical_pressure

    K, B = buckling_pencil(model)
    n_sigma = ab._moment_dofs(model)
    nmodes = args.nmodes
    extra = 2 * int(round(args.gamma ** 0.25)) + 3
    shift = ab._automatic_shift(model, 0.0, 0)
    common = dict(filter=lambda lam: lam > 0, symmetric=True, same_pattern=True, tol=1e-10)

    def edge(values):
        return ab.multiplet_edge(values, 0.0, 0.01)

    def below_first(inertia):
        return inertia[0] - n_sigma

    def before():
        first = generalized_eigen(K, B, nmodes, target=shift, count_below=edge, **common)
        missed = first.shift_inertia[0] - n_sigma - int(np.sum(first.values < shift))
        second = generalized_eigen(K, B, nmodes + extra, target=0.0, **common)
        return first, missed, second

    def counted(target):       # linear_buckling's solve about a shift: below_first and its edge count
        return generalized_eigen(K, B, nmodes, target=target, below_first=below_first,
                                 count_below=lambda values: ab.recount_edge(values, nmodes, target, edge), **common)

    def found(res, target):
        return f"{res.shift_inertia[0] - n_sigma} levels below it, {int(np.sum(res.values < target))} found"

    rows = []
    ratio, lo, hi, dt, numeric, (first, missed, second) = paired(K, before, args.repeats)
    rows.append((f"before: nearest ranking about the automatic shift {shift / pc:.4f} p_c (nev {nmodes}, "
                 f"missed {missed} of the {first.shift_inertia[0] - n_sigma} below it), then about 0 with "
                 f"the margin (nev {nmodes + extra})", dt, ratio, lo, hi, numeric,
                 second.values[:nmodes] / pc))
    ratio, lo, hi, dt, numeric, res = paired(K, lambda: counted(shift), args.repeats)
    rows.append((f"the automatic shift {shift / pc:.4f} p_c (2026-12-17 until the probe; now with a `target` "
                 f"there): its inertia counts {found(res, shift)}, all asked at once", dt, ratio, lo, hi, numeric,
                 res.values[:nmodes] / pc))
    probed = {}

    def probe_and_solve(ksp):  # linear_buckling now: the block Krylov probe with the z solve's LDLᵀ
        estimates, probed["rhs"] = block_krylov_levels(ksp.getPC().getFactorMatrix(), B, nmodes)
        probed["shift"] = 1.015 * float(estimates[nmodes - 1])
        return counted(probed["shift"])

    ratio, lo, hi, dt, numeric, res_p = paired(K, probe_and_solve, args.repeats, factorised=True)
    rows.append((f"**now: the probe (block Krylov on K⁻¹B with the z solve's LDLᵀ, {probed['rhs']} right-hand "
                 f"sides in blocks of {nmodes + 1}), then 1.015 × its {nmodes}th estimate = {probed['shift'] / pc:.4f} "
                 f"p_c as the shift: {found(res_p, probed['shift'])}**", dt, ratio, lo, hi, numeric,
                 res_p.values[:nmodes] / pc))
    hint = 1.015 * float(np.sort(res.values)[nmodes - 1])
    ratio, lo, hi, dt, numeric, near = paired(K, lambda: counted(hint), args.repeats)
    rows.append((f"a neighbour's shift, 1.015 × the {nmodes}th level = {hint / pc:.4f} p_c: "
                 f"{found(near, hint)}", dt, ratio, lo, hi, numeric, near.values[:nmodes] / pc))
    # about Δp = 0 with the margin, as linear_buckling(target=0) and the path onset solve: K
    # factorised by the ST itself (before 2026-12-18) and the z solve's LDLᵀ of K reused (now)
    def margin(ksp=None):
        return generalized_eigen(K, B, nmodes + extra, target=0.0, factorised=ksp, **common)

    ratio, lo, hi, dt, numeric, res0 = paired(K, margin, args.repeats)
    rows.append((f"about Δp = 0 with the margin (nev {nmodes + extra}), K factorised again: `target=0` "
                 "before 2026-12-18", dt, ratio, lo, hi, numeric, res0.values[:nmodes] / pc))
    ratio, lo, hi, dt, numeric, res0 = paired(K, margin, args.repeats, factorised=True)
    rows.append(("**now, `target=0`: the same with the z solve's LDLᵀ of K**", dt, ratio, lo, hi, numeric,
                 res0.values[:nmodes] / pc))

    # tried, not built: the z solve's LDLᵀ as the solver of a first solve about 0
    def lean_about_zero(ksp):   # the nmodes, then the edge count
        return generalized_eigen(K, B, nmodes, target=0.0, factorised=ksp, count_below=edge, **common)

    ratio, lo, hi, dt, numeric, res0 = paired(K, lean_about_zero, args.repeats, factorised=True)
    s_edge, inertia_edge = res0.edge_inertia
    rows.append((f"tried: about Δp = 0 with the z solve's LDLᵀ (nev {nmodes}), then the edge count "
                 f"({inertia_edge[0] - n_sigma} levels below the edge, {int(np.sum(res0.values < s_edge))} found)",
                 dt, ratio, lo, hi, numeric, res0.values[:nmodes] / pc))

    def probe_then_shift(ksp):  # a loose solve about 0 places the shift 1.5 % above its nmodes-th level
        probe = generalized_eigen(K, B, nmodes, target=0.0, factorised=ksp, max_backward_error=1.0,
                                  **(common | {"tol": 1e-3}))
        probed["loose"] = 1.015 * float(probe.values[nmodes - 1])
        return counted(probed["loose"])

    ratio, lo, hi, dt, numeric, res0 = paired(K, probe_then_shift, args.repeats, factorised=True)
    rows.append((f"tried: a Krylov–Schur probe about Δp = 0 with the z solve's LDLᵀ (tol 10⁻³), then its "
                 f"{nmodes}th level × 1.015 = {probed['loose'] / pc:.4f} p_c as the shift: "
                 f"{found(res0, probed['loose'])}", dt, ratio, lo, hi, numeric, res0.values[:nmodes] / pc))
    for row in rows:
        print(row[:6], flush=True)

    unit = factorisation_time(K, "cholesky", repeats=1)
    t = time.perf_counter()
    full = ab.linear_buckling(model, nmodes)
    t_full = time.perf_counter() - t
    t_safe0 = time.perf_counter()
    safe = ab.linear_buckling(model, nmodes, target=0.0, extra=20)
    t_safe = time.perf_counter() - t_safe0
    agree = max(abs(a["pressure"] - b["pressure"]) / b["pressure"] for a, b in zip(full.levels, safe.levels))
    solves = " → ".join(f"{a['mode']} (nev {a['nev']})" for a in full.solve["eigensolves"])
    tm = full.timings

    lines = ["## Eigen-solve of a defected shell", "",
             f"`benchmarks/eigensolve_defected.py --gamma {args.gamma:g} --size {args.size:g} --core "
             f"{args.core:g} --nmodes {nmodes}` (serial, one run, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"PETSc/SLEPc {PETSc.Sys.getVersion()}, {MPI.COMM_WORLD.size} rank, one BLAS thread; each row: "
             f"{args.repeats} pairs of one LDLᵀ factorisation timed and the eigen-solve right after it, the "
             "median of their ratios and its range). The icosahedral shell at rest: 12 disclinations "
             f"of charge +1, core a = {args.core:g} R, flat rest curvature, γ = {args.gamma:g}, "
             f"h = {args.size:g}, {K.getSize()[0]} dofs. The {nmodes} levels wanted are its lowest split "
             "multiplets; they lie near 0.5 p_c, far below the uniform sphere's lowest level "
             "(0.89 p_c at γ = 10³), and so below the automatic shift (0.95 of it).", "",
             "| eigen-solve | wall [s] | factorisations (range) | numeric factorisations (measured) "
             "| lowest levels p/p_c |",
             "|---|---|---|---|---|"]
    for label, dt, ratio, lo, hi, numeric, levels in rows:
        lines.append(f"| {label} | {dt:.2f} | {ratio:.1f} ({lo:.1f}–{hi:.1f}) | {numeric} | "
                     f"{', '.join(f'{v:.5f}' for v in levels)} |")
    lines += ["", f"Whole `linear_buckling(model, {nmodes})`: {t_full:.2f} s = {t_full / unit:.1f} LDLᵀ "
              f"factorisations of {unit:.2f} s timed right before it (z solve with inertia + dK/dp "
              f"{tm['assemble']:.2f} s, eigen-solve {tm['eigensolve']:.2f} s, classification "
              f"{tm['classify']:.2f} s; its probe: {full.solve['shift_probe']['right_hand_sides']} right-hand sides, "
              f"shift {full.solve['shift_probe']['shift'] / pc:.4f} p_c; its solves: {solves}). Its {len(full.levels)} levels (the last "
              f"multiplet completed) agree with the slow, safe solve about Δp = 0 with a margin of 20 "
              f"({t_safe:.2f} s) to {agree:.1e} relative.", "",
              "Why the nearest-shift ranking failed here: shift-and-invert maps a level Δp to "
              "θ = 1/(Δp − σ), and about a shift above the levels the ones just above it have the "
              "largest |θ|, so the solve asked for the nev nearest levels takes those and leaves "
              "the lowest, farthest below, out; the inertia then shows the levels missed and the "
              "old code solved again about Δp = 0, the slow shift. Ranked below the shift first, "
              "with as many pairs as the inertia counts below it, the solve keeps the levels below "
              "it and converges them (they are the extremes of θ < 0): one factorisation, and "
              "Sylvester's count proves them complete. It asks every level below the shift, more "
              "than the nmodes wanted when the shift lies far above them; a shift nearer the "
              "levels (the fourth row: passed as `target`, e.g. from a neighbouring point of a sweep) "
              "asks only those.", ""]
    write_section(ROOT / "docs" / "benchmarks.md", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
