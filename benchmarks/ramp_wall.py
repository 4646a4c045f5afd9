"""Why a rest-metric ramp stops: a limit point in t, or Newton's basin?

    .venv/bin/python benchmarks/ramp_wall.py [--set key=value ...]

The default is the tetrahedral shell of docs/imperfections.md ("Defects as imperfections"):
γ = 10², four +2 disclinations, R/a = 10, mesh "auto", a 24-step ramp without seed. The ramp
runs until it stops (defects.ramp_rest_metric), then at the last converged t:

1. the condensed tangent's eigenvalues nearest 0, J v = λ M v with M the arc weight on the
   displacement dofs (zero on σ and on the pinned rows), by scipy's shift-invert about 0, at
   that t and a little below: at a limit point in t the lowest vanishes as √(t_f − t);
2. the residual at t + Δt from the last state (smooth in t: linear in Δt) and a
   finite-difference check of the Jacobian along the Newton step;
3. Newton from the last state at t + Δt for growing Δt, and along each Newton direction of
   the largest Δt the residual for step lengths 1 … 1/64 (a basin that has shrunk shows as a
   residual that rises along the Newton direction), with the nodes that carry the residual
   left at the end.

At the last converged state it also prints the most compressed cells: the principal
stretches λ of the current metric against the rest metric at the quadrature points, and the
St Venant–Kirchhoff energy's convexity along a principal direction, 3λ₁² − 1 + ν(λ₂² − 1)
(∂²W/∂λ₁² up to a positive factor: W_s in the Green strain loses it below 0, in 1-D at
λ = 1/√3).  ``--via-fvk G0`` reaches the wall another way: the ramp at γ = G0 (thinner, where
it reaches t = 1), then the log-κ continuation at t = 1 towards the scene's γ, stopped where
Newton fails, and the same numbers there.

Prints what it measures (serial; one thread).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import basix
import dolfinx
import numpy as np
import scipy.sparse as sp
import ufl
import scipy.sparse.linalg as sla

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fem_shells.analyses.defects import ramp_rest_metric  # noqa: E402
from fem_shells.analyses.path import ShellPathProblem  # noqa: E402
from fem_shells.run import build_model  # noqa: E402
from fem_shells.scene import load_scene  # noqa: E402
from fem_shells.solvers.errors import SolverError  # noqa: E402
from fem_shells.solvers.newton import NewtonSolver, solve_parameter_path  # noqa: E402

SCENE = """
[shell]
fvk = 100
young = 1e4
[defects]
layout = "tetrahedral"
core = 0.1
ramp_steps = 24
branch = "none"
[mesh]
size = "auto"
"""


def tangent(model):
    """J as a scipy CSR matrix and the residual as an array, at the model's state."""
    J, b = model.assemble_jacobian(), model.assemble_residual()
    ai, aj, av = J.getValuesCSR()
    A = sp.csr_matrix((av, aj, ai), shape=J.getSize())
    r = b.getArray().copy()
    J.destroy()
    b.destroy()
    return A, r


def compression(model, poisson: float, sites) -> None:
    """Print, for each defect site, its most compressed cell: principal stretches λ₁ ≤ λ₂ of
    e^{−2ω}C (the current metric against the rest one) at degree-4 quadrature points, and the
    SVK convexity 3λ₁² − 1 + ν(λ₂² − 1) (lost below 0); each cell belongs to its nearest site."""
    Ct = ufl.exp(-2 * model.omega) * model.kin.C()
    T = ufl.tr(Ct)
    disc = ufl.sqrt(ufl.max_value(T**2 / 4 - (T**2 - ufl.tr(Ct * Ct)) / 2, 0.0))
    l1, l2 = T / 2 - disc, T / 2 + disc
    points, _ = basix.make_quadrature(basix.CellType.triangle, 4)
    cells = np.arange(model.mesh.topology.index_map(2).size_local, dtype=np.int32)
    convexity, s1, s2 = (dolfinx.fem.Expression(e, points).eval(cells).reshape(len(cells), -1)
                         for e in (3 * l1 - 1 + poisson * (l2 - 1), l1, l2))
    worst = convexity.min(axis=1)
    mid = dolfinx.mesh.compute_midpoints(model.mesh, 2, cells)
    x = np.array([d.position for d in sites], float)
    owner = np.argmax(mid @ x.T, axis=1)
    print(f"   the most compressed cell at each defect (the shell's median SVK convexity {np.median(worst):.3f}):")
    for k, site in enumerate(x):
        mine = np.flatnonzero(owner == k)
        c = mine[np.argmin(worst[mine])]
        print(f"     at {tuple(np.round(site / np.linalg.norm(site), 2))}: convexity {worst[c]:.4f}, "
              f"λ₁ {np.sqrt(s1[c].min()):.4f}, λ₂ {np.sqrt(s2[c].max()):.4f}")


def via_fvk(model, scene, g0: float, gamma: float) -> None:
    """The ramp at γ = ``g0`` (the model is built at it), then log-κ continuation at t = 1
    to ``gamma``: where it stops, and :func:`compression` there."""
    t0 = time.perf_counter()
    ramp_rest_metric(model, scene.disclinations(), scene["defects"]["ramp_steps"], "none", 0.0)
    print(f"the ramp at γ = {g0:g} reached t = 1 in {time.perf_counter() - t0:.0f} s")
    compression(model, scene["shell"]["poisson"], scene.disclinations())
    kappa = model.constants["bending"]
    k0 = float(kappa.value)
    k1 = k0 * g0 / gamma
    try:
        solve_parameter_path(model, lambda s: setattr(kappa, "value", k0 ** (1 - s) * k1 ** s), steps=16,
                             max_cutbacks=8)
        print(f"the κ continuation reached γ = {gamma:g} at t = 1: no wall this way")
    except SolverError as err:
        print(f"the κ continuation stopped at γ = {g0 * k0 / float(kappa.value):.2f} (t = 1): {str(err)[:160]}")
    compression(model, scene["shell"]["poisson"], scene.disclinations())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], help="scene override key=value")
    ap.add_argument("--via-fvk", type=float, help="ramp at this γ first, then κ continuation to the scene's")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "scene.toml").write_text(SCENE)
        scene = load_scene(Path(tmp) / "scene.toml", args.set)
        if args.via_fvk:
            gamma = scene["shell"]["fvk"]
            scene = load_scene(Path(tmp) / "scene.toml", args.set + [f"shell.fvk={args.via_fvk}"])
    model = build_model(scene)
    if args.via_fvk:
        via_fvk(model, scene, args.via_fvk, gamma)
        return
    full = model.omega.x.array.copy()
    t0 = time.perf_counter()
    try:
        ramp_rest_metric(model, scene.disclinations(), scene["defects"]["ramp_steps"], "none", 0.0)
        print("the ramp reached t = 1: no wall")
        return
    except SolverError as err:
        print(f"ramp stopped after {time.perf_counter() - t0:.0f} s: {str(err)[:160]}")
    kept = float(model.omega.x.array @ full / (full @ full))
    x0 = model.state.x.array.copy()
    print(f"0. the last converged state, t = {kept:.6f}:")
    compression(model, scene["shell"]["poisson"], scene.disclinations())

    def set_state(x, t):
        model.state.x.array[:] = x
        model.state.x.scatter_forward()
        model.omega.x.array[:] = t * full

    A, r = tangent(model)
    weight = ShellPathProblem(model).arc_weight().getArray().copy()
    weight[np.add.reduceat(np.abs(A.data) > 0, A.indptr[:-1]) == 1] = 0.0     # pinned rows
    M = sp.diags(weight)
    newton = NewtonSolver(model)
    print(f"1. eigenvalues nearest 0 of J v = λ M v (last converged t = {kept:.6f}):")
    for dt in (0.0, -1e-3, -1e-2):
        set_state(x0, kept + dt)
        if dt:
            newton.solve(pressure=0.0)
        lam = sla.eigsh(tangent(model)[0], k=4, M=M, sigma=0.0, which="LM", return_eigenvectors=False)
        print(f"   t {dt:+.0e}: " + ", ".join(f"{v:.4e}" for v in sorted(lam, key=abs)))
    print("2. the residual at t + Δt from the last state, and J against finite differences:")
    for dt in (1e-7, 1e-6, 1e-5, 1e-4):
        set_state(x0, kept + dt)
        print(f"   Δt = {dt:.0e}: |R| = {np.linalg.norm(tangent(model)[1]):.4e}")
    print("3. Newton from the last state:")
    for dt in (1e-4, 3e-4, 1e-3):
        set_state(x0, kept + dt)
        hist = []
        try:
            its, _ = newton.solve(pressure=0.0, log=lambda rec: hist.append(rec["residual"]))
            print(f"   Δt = {dt:.0e}: converged in {its}: " + " → ".join(f"{h:.2e}" for h in hist))
            continue
        except SolverError:
            print(f"   Δt = {dt:.0e}: failed: " + " → ".join(f"{h:.2e}" for h in hist))
        x = x0.copy()
        for it in range(3):
            set_state(x, kept + dt)
            A, r = tangent(model)
            d = sla.spsolve(A.tocsc(), -r)
            set_state(x + 1e-7 * d, kept + dt)
            fd = (tangent(model)[1] - r) / 1e-7
            line = {}
            for a in (1.0, 0.5, 0.25, 0.125, 1 / 64):
                set_state(x + a * d, kept + dt)
                line[a] = np.linalg.norm(tangent(model)[1])
            print(f"     iteration {it}: |R| = {np.linalg.norm(r):.4e}; |FD − J d|/|J d| = "
                  f"{np.linalg.norm(fd - A @ d) / np.linalg.norm(A @ d):.1e}; |R| along d: "
                  + ", ".join(f"{a:g}: {v:.3e}" for a, v in line.items()))
            x = x + min(line, key=line.get) * d
        set_state(x, kept + dt)
        r = tangent(model)[1]
        Wu, Vu, umap = model.u_space
        where = {int(p): i for i, p in enumerate(umap)}
        coords = Vu.tabulate_dof_coordinates()
        big = [k for k in np.argsort(-np.abs(r))[:5] if int(k) in where]
        nodes = {tuple(np.round(coords[where[int(k)] // Vu.dofmap.index_map_bs]
                                / np.linalg.norm(coords[where[int(k)] // Vu.dofmap.index_map_bs]), 2))
                 for k in big}
        print(f"     the largest residual entries sit at the unit vectors {sorted(nodes)}; "
              f"the defects at {[tuple(np.round(d.position, 2)) for d in scene.disclinations()]}")
        break
    newton.destroy()


if __name__ == "__main__":
    main()
