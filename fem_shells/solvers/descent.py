"""Energy-decreasing solve at fixed pressure: pseudo-transient continuation (ΨTC) on PETSc.

For a problem like :mod:`fem_shells.solvers.newton`'s, from a perturbed state,

    (J + M/τ) δ = −R,   w ← w + δ,   τ ← τ ‖R_old‖/‖R_new‖  (switched evolution relaxation),

with M = diag(``weight``) (the arc weight: displacement dofs only, so a σ block of
a mixed method stays a constraint).  Small τ is a gradient flow in the metric M
(each step lowers Π when J + M/τ is positive on u); large τ is Newton.  A step
longer than ``max_step`` in the norm ‖δ‖_M, or one that raises ‖R‖ tenfold, is
retried with τ/4.  Used by the loading–unloading cycle to jump off an unstable
equilibrium to the stable state at the same pressure; the caller checks the
landing state's stability (inertia) and its Π.
"""
from __future__ import annotations

import math

from fem_shells import compat
from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import LinearSolver


def descend(problem, weight, tau=1e-2, max_step=0.05, atol=1e-12, max_it=400, petsc_options=None,
            ghosts=None) -> int:
    """Pseudo-transient descent of ``problem`` at its current pressure; returns iterations.

    ``weight``: PETSc Vec (M's diagonal); converged when ‖R‖ <= ``atol``; raises
    SolverError (state left where it stopped)."""
    x = compat.petsc_vec(problem.state)
    ghosts = ghosts or (lambda: problem.state.x.scatter_forward())
    J = problem.assemble_jacobian()
    R = problem.assemble_residual()
    d = R.duplicate()
    w_old = x.copy()
    Md = R.duplicate()
    lin = LinearSolver(problem.comm, J, petsc_options)
    r = R.norm()
    try:
        for it in range(max_it):
            if r <= atol:
                return it
            problem.assemble_jacobian(J)
            J.setOption(J.Option.NEW_NONZERO_ALLOCATION_ERR, False)
            J.setDiagonal(_scaled(weight, 1.0 / tau, Md), addv=True)
            lin.set_operator(J)
            lin.solve(R, d)
            Md.pointwiseMult(weight, d)
            step = math.sqrt(max(Md.dot(d), 0.0))
            if step > max_step:
                tau /= 4.0
                continue
            x.copy(w_old)
            x.axpy(-1.0, d)
            ghosts()
            problem.assemble_residual(R)
            r_new = R.norm()
            if not math.isfinite(r_new) or r_new > 10 * r:
                w_old.copy(x)
                ghosts()
                problem.assemble_residual(R)
                tau /= 4.0
                continue
            # SER, and at least ×1.5 per accepted step: a long gradient flow speeds up to Newton
            tau = min(tau * max(r / max(r_new, 1e-300), 1.5), 1e12)
            r = r_new
        raise SolverError(f"descent did not converge in {max_it} iterations (residual {r:.3g})")
    finally:
        lin.destroy()
        for o in (J, R, d, w_old, Md):
            o.destroy()


def _scaled(weight, factor, out):
    weight.copy(out)
    out.scale(factor)
    return out
