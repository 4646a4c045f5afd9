"""PETSc's own arc-length SNES (SNESNEWTONAL, PETSc >= 3.22) on an exact fold: the von Mises truss.

    .venv-current/bin/python benchmarks/snes_newtonal.py      # PETSc 3.25 stack only

Two bars (axial stiffness EA, Green strain, half-span L, rise H, l0 = sqrt(L² + H²))
meet at an apex loaded downwards by λ f; unknowns: the apex's horizontal u and
downward w. With u = 0 the equilibrium path is exact:

    λ f = (EA / l0³) w (w - H) (w - 2H),

with a load maximum (snap-through fold) at w = H (1 - 1/√3), λ f = 2 EA H³ / (3√3 l0³),
and a minimum at w = H (1 + 1/√3), λ f = -2 EA H³ / (3√3 l0³). Load control fails at
the fold; arc length goes round it. The script traces the path with SNESNEWTONAL
(λ from 0 to 1, f = 1.5 × the fold load, so the path must pass both critical points),
records every converged continuation point, and checks it against the closed form:
each point's residual on the exact curve, the largest λ passed (fold bracketed), the
critical points located by the sign changes of dλ/ds, then interpolated. Writes a
table to docs/stacks.md (section "SNESNEWTONAL on an exact fold").
"""
import math
import sys
import time
from pathlib import Path

import numpy as np

from fem_shells import compat  # noqa: F401  (loads the stack, MPI first)
from petsc4py import PETSc

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
EA, L, H = 1.0, 1.0, 0.5
L0 = math.hypot(L, H)
K = EA / L0**3
FOLD_W = (H * (1 - 1 / math.sqrt(3)), H * (1 + 1 / math.sqrt(3)))
FOLD_P = 2 * EA * H**3 / (3 * math.sqrt(3) * L0**3)
F_EXT = 1.5 * FOLD_P
BASES = np.array([[-L, 0.0], [L, 0.0]])


def bars(x):
    """(d_i, eps_i) for both bars at apex displacement x = (u, w)."""
    apex = np.array([x[0], H - x[1]])
    d = apex - BASES
    eps = (np.einsum("ij,ij->i", d, d) - L0**2) / (2 * L0**2)
    return d, eps


def internal_force(x):
    """dU/d(u, w), U = sum_i EA l0 eps_i² / 2 (w points down: d apex/dw = (0, -1))."""
    d, eps = bars(x)
    g = EA / L0 * np.einsum("i,ij->j", eps, d)
    return np.array([g[0], -g[1]])


def stiffness(x):
    d, eps = bars(x)
    S = np.diag([1.0, -1.0])
    Kxy = EA / L0**3 * (np.einsum("ij,ik->jk", d, d) + L0**2 * eps.sum() * np.eye(2))
    return S @ Kxy @ S


def trace(step_size, correction):
    snes = PETSc.SNES().create(PETSc.COMM_SELF)
    snes.setType("newtonal")
    x = PETSc.Vec().createSeq(2)
    r = x.duplicate()
    A = PETSc.Mat().createDense([2, 2], comm=PETSc.COMM_SELF)
    A.setUp()
    load = np.array([0.0, F_EXT])

    def residual(snes, X, R):
        lam = snes.getNewtonALLoadParameter()
        R.setArray(internal_force(X.array_r) - lam * load)

    def tangent_load(snes, X, Q):
        Q.setArray(load)

    def jacobian(snes, X, J, P):
        P.setValues([0, 1], [0, 1], stiffness(X.array_r).ravel())
        P.assemble()

    calls = []

    def monitor(snes, its, norm):
        calls.append((its, snes.getNewtonALLoadParameter(), snes.getSolution().array_r[1]))

    snes.setFunction(residual, r)
    snes.setNewtonALFunction(tangent_load)
    snes.setJacobian(jacobian, A)
    snes.setMonitor(monitor)
    opts = PETSc.Options()
    prefix = f"al{len(opts.getAll())}_"
    for k, v in {"snes_newtonal_step_size": step_size, "snes_newtonal_lambda_min": -1.0,
                 "snes_newtonal_lambda_max": 1.0, "snes_newtonal_max_continuation_steps": 2000,
                 "snes_newtonal_correction_type": correction, "snes_max_it": 100000,
                 "snes_rtol": 1e-12, "snes_atol": 1e-13, "ksp_type": "preonly", "pc_type": "lu"}.items():
        opts[prefix + k] = v
    snes.setOptionsPrefix(prefix)
    snes.setFromOptions()
    x.set(0.0)
    t = time.perf_counter()
    snes.solve(None, x)
    wall = time.perf_counter() - t
    final = {"lambda": snes.getNewtonALLoadParameter(), "w": x.array_r[1], "u": x.array_r[0]}
    # SNESNEWTONAL calls the monitor twice with the same iteration number where one continuation
    # step ends and the next begins: the first of the two is a converged point
    points = [{"lambda": lam, "w": w} for (its, lam, w), (nxt, _, _) in zip(calls, calls[1:]) if nxt == its]
    out = {"points": points, "final": final, "reason": snes.getConvergedReason(), "wall": wall,
           "newton": snes.getIterationNumber(), "function_evals": snes.getFunctionEvaluations()}
    snes.destroy()
    return out


def critical_points(points):
    """λ at the sign changes of Δλ along the traced points (quadratic fit of the three nearest)."""
    lam = np.array([p["lambda"] for p in points])
    w = np.array([p["w"] for p in points])
    found = []
    dl = np.diff(lam)
    for i in np.nonzero(np.sign(dl[1:]) != np.sign(dl[:-1]))[0] + 1:
        c = np.polyfit(w[i - 1:i + 2], lam[i - 1:i + 2], 2)
        wc = -c[1] / (2 * c[0])
        found.append((wc, np.polyval(c, wc) * F_EXT))
    return found


def main():
    if not hasattr(PETSc.SNES, "setNewtonALFunction"):
        raise SystemExit(f"PETSc {PETSc.Sys.getVersion()} has no SNESNEWTONAL (needs >= 3.22): use .venv-current")
    rows = []
    for step, corr in ((0.05, "exact"), (0.02, "exact"), (0.05, "normal")):
        res = trace(step, corr)
        pts = res["points"] + [res["final"]]
        # distance of each converged point from the exact path, in load units
        err = max(abs(K * p["w"] * (p["w"] - H) * (p["w"] - 2 * H) - p["lambda"] * F_EXT) for p in pts)
        crit = critical_points(pts)
        rows.append((step, corr, res, len(pts), err, crit))
    lines = ["## SNESNEWTONAL on an exact fold", "",
             f"`benchmarks/snes_newtonal.py` (PETSc {'.'.join(map(str, PETSc.Sys.getVersion()))}): the von Mises "
             f"truss (EA = {EA}, L = {L}, H = {H}), λ f with f = 1.5 × the fold load, traced λ: 0 → 1 by "
             "PETSc's SNESNEWTONAL with LU. Exact: fold at w/H = 1 - 1/√3 = "
             f"{FOLD_W[0] / H:.6f}, p = {FOLD_P:.6e}; minimum at w/H = {FOLD_W[1] / H:.6f}, p = {-FOLD_P:.6e}.", "",
             "| step size | correction | converged points | Newton its | SNES reason | final λ, w/H "
             "| max path error | critical points found (w/H, p) | wall [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for step, corr, res, n, err, crit in rows:
        cs = "; ".join(f"{wc / H:.5f}, {pc:.6e}" for wc, pc in crit) or "none"
        lines.append(f"| {step} | {corr} | {n} | {res['newton']} | {res['reason']} | "
                     f"{res['final']['lambda']:.6f}, {res['final']['w'] / H:.5f} | {err:.1e} | {cs} | {res['wall']:.3f} |")
    lines.append("")
    section = "\n".join(lines)
    print(section)
    if "--write" in sys.argv:
        write_section(ROOT / "docs" / "stacks.md", lines)


if __name__ == "__main__":
    main()
