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

Prints what it measures (serial; one thread).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fem_shells.analyses.defects import ramp_rest_metric  # noqa: E402
from fem_shells.analyses.path import ShellPathProblem  # noqa: E402
from fem_shells.run import build_model  # noqa: E402
from fem_shells.scene import load_scene  # noqa: E402
from fem_shells.solvers.errors import SolverError  # noqa: E402
from fem_shells.solvers.newton import NewtonSolver  # noqa: E402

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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], help="scene override key=value")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "scene.toml").write_text(SCENE)
        scene = load_scene(Path(tmp) / "scene.toml", args.set)
    model = build_model(scene)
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
