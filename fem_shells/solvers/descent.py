"""Energy-decreasing solve at fixed pressure or fixed volume: pseudo-transient continuation
(ΨTC) with inertia control, and pushes off saddles.

For a :class:`~fem_shells.solvers.protocols.DescentProblem`, from a perturbed state,

    (J + M/τ) δ = −R,   w ← w + δ,   τ ← τ clip(‖R_old‖/‖R_new‖, 2, 4)  (switched evolution relaxation),

with M = diag(``weight``) (the arc weight: displacement dofs only, so a σ block of
a mixed method stays a constraint).  Small τ is a gradient flow in the metric M, large
τ is Newton.  Newton converges to any equilibrium, saddles included; the flow only to
minima.  So every step's A = J + M/τ is factorised by MUMPS LDLᵀ and its inertia read: a
step is taken only when A has exactly ``saddle`` negative eigenvalues (those of the σ
block; Sylvester: the condensed stiffness + M_u/τ is then positive definite and δ is a
descent direction of Π), else τ ← τ/4 (inertia correction, as in interior-point codes).
Near a saddle with condensed eigenvalue λ < 0 this bounds τ < 1/|λ| and the unstable
component of the error grows by (1/τ)/(1/τ + λ) > 1 per step.

Fixed volume (``volume`` = V*): p is an unknown too and the step solves the bordered
system [[A, g], [gᵀ, 0]] (δw, δp) = −(R, V − V*), g = dV/dw = dR/dp, by two solves with
the one factorisation: z1 = A⁻¹R, z2 = A⁻¹g, s = g·z2, δp = (V − V* − g·z1)/s,
δw = −z1 − δp z2.  In the flow regime (small τ) z2 ≈ τ M⁻¹g is small, so the part
(V − V*)/s of δp that corrects a volume drift grows like 1/τ: with ``pressure_scale``
(p_c) that part is capped at ``max_step`` · p_c per step, the volume then returning at
the rate the cap allows (the part −g·z1/s, which keeps the flow on V = const, is a
ratio of two O(τ) numbers and is left alone; near convergence s is not small and the
cap is inactive, so the final steps stay Newton's).  Without the cap a volume drift at
small τ throws p by many p_c per step, every step is refused and τ is cut until the
factorisation meets a null pivot (``tests/test_descent.py``; the cube shell's
deflation loop: docs/results.md).  By Haynsworth the condensed A restricted to g⊥ is positive definite
when neg(A) − saddle − [s < 0] = 0 (the volume-control count of the continuation).

A state of exact symmetry can still converge onto a saddle (the unstable components
are zero and stay zero).  So at convergence the inertia of J itself is read; while it
has ``n > 0`` negative (condensed, constrained) eigenvalues, the state is pushed by
``amplitude`` (arc norm) along the eigenvector of the most negative one (SLEPc,
J v = λ M v, shift-invert at 0; at fixed volume projected M-orthogonally onto g⊥;
signed so that its largest entry is positive) and the flow continues, at least three
steps, at most ``max_rounds`` pushes.

A step longer than ``max_step`` in ‖δ‖_M is shortened to it; one that raises ‖R‖
tenfold is retried with τ/4.  Used by the loading–unloading cycle to jump off an
unstable equilibrium to the stable state at the same pressure (or volume).
"""
from __future__ import annotations

import logging
import math

import numpy as np
from slepc4py import SLEPc

from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import LinearSolver


def descend(problem, weight, saddle=0, tau=1e-2, max_step=0.05, atol=1e-12, max_it=400,
            amplitude=0.02, max_rounds=6, log=None, volume=None, volume_tol=1e-10,
            pressure_scale=None) -> dict:
    """Pseudo-transient descent of ``problem`` to a stable equilibrium at its current pressure,
    or at the volume ``volume`` (then the pressure is an unknown and changes).

    ``weight``: PETSc Vec (M's diagonal); ``saddle``: negative eigenvalues of J that are not
    instabilities (the σ block of a mixed method).  Converged when ‖R‖ <= ``atol`` (and
    |V − V*| <= ``volume_tol``·V*) and the condensed tangent (on g⊥ at fixed volume) has no
    negative eigenvalue.  Returns {"iterations", "factorisations", "rounds" (pushes off
    saddles), "negative" (0)}; raises SolverError (state left where it stopped) when
    ``max_it`` steps or ``max_rounds`` pushes do not reach one.  ``pressure_scale`` (force/length²,
    at fixed volume): caps the volume-correcting part of each pressure step (module docstring)."""
    x = problem.state_vector
    J = problem.assemble_jacobian()
    R = problem.assemble_residual()
    d, w_old, Md = R.duplicate(), x.copy(), R.duplicate()
    g = z2 = None
    if volume is not None:
        g, z2 = problem.assemble_dvolume(), R.duplicate()
    ldlt = LinearSolver(problem.comm, J, {"pc_type": "cholesky"})

    def volume_error():
        return 0.0 if volume is None else problem.volume() - volume

    r, c = R.norm(), volume_error()
    pushed = -3
    stats = {"iterations": 0, "factorisations": 0, "rounds": 0, "negative": None}
    try:
        while stats["iterations"] < max_it:
            converged = r <= atol and (volume is None or abs(c) <= volume_tol * abs(volume))
            if converged and stats["iterations"] - pushed >= 3:   # 3 steps at least after a push
                problem.assemble_jacobian(J)
                neg = _factor(ldlt, J, stats) - saddle
                if volume is not None:
                    problem.assemble_dvolume(g)
                    ldlt.solve(g, z2)
                    neg -= 1 if g.dot(z2) < 0 else 0
                stats["negative"] = neg
                if neg <= 0:
                    return stats
                if stats["rounds"] >= max_rounds:
                    raise SolverError(f"descent: still on a saddle ({neg} negative directions) after "
                                      f"{max_rounds} pushes along its most unstable mode")
                stats["rounds"] += 1
                lam, v = _most_unstable(problem.comm, J, weight, neg, g)
                Md.pointwiseMult(weight, v)
                x.axpy(amplitude / math.sqrt(max(Md.dot(v), 1e-300)), v)
                v.destroy()
                problem.update_ghosts()
                problem.assemble_residual(R)
                r, c = R.norm(), volume_error()
                if log:
                    log.info("descent: saddle with %d negative directions (λ_min = %.3g); pushed along "
                             "its mode (|R| %.3g)", neg, lam, r)
                tau, pushed = min(tau, 1e-2), stats["iterations"]
                continue
            stats["iterations"] += 1
            problem.assemble_jacobian(J)
            J.setOption(J.Option.NEW_NONZERO_ALLOCATION_ERR, False)
            J.setDiagonal(_scaled(weight, 1.0 / tau, Md), addv=True)
            neg = _factor(ldlt, J, stats)
            ldlt.solve(R, d)
            dp = 0.0
            if volume is not None:
                problem.assemble_dvolume(g)
                ldlt.solve(g, z2)
                s = g.dot(z2)
                neg -= 1 if s < 0 else 0
                correction = c
                if pressure_scale and abs(c) > max_step * pressure_scale * abs(s):
                    correction = math.copysign(max_step * pressure_scale * abs(s), c)
                dp = (correction - g.dot(d)) / s   # d = z1; the step is −(z1 + δp z2)
                d.axpy(dp, z2)
            if neg != saddle:
                if log and log.isEnabledFor(logging.DEBUG):
                    log.debug("descent %d: tau %.3g refused: %d negative pivots beyond the saddle's %d",
                              stats["iterations"], tau, neg - saddle, saddle)
                tau /= 4.0           # A not positive on the displacements (on g⊥): not a descent step
                continue
            Md.pointwiseMult(weight, d)
            step = math.sqrt(max(Md.dot(d), 0.0))
            scale = min(1.0, max_step / step) if step > 0 else 1.0
            p_old = float(problem.pressure.value)
            x.copy(w_old)
            x.axpy(-scale, d)
            problem.pressure.value = p_old + scale * dp
            problem.update_ghosts()
            problem.assemble_residual(R)
            r_new = R.norm()
            if not math.isfinite(r_new) or r_new > 10 * r:
                if log and log.isEnabledFor(logging.DEBUG):
                    log.debug("descent %d: tau %.3g refused: |R| %.3g -> %.3g (step %.3g, dp %.3g)",
                              stats["iterations"], tau, r, r_new, step, scale * dp)
                w_old.copy(x)
                problem.pressure.value = p_old
                problem.update_ghosts()
                problem.assemble_residual(R)
                tau /= 4.0
                continue
            c = volume_error()
            if log and log.isEnabledFor(logging.DEBUG):     # the volume is an assembly: only when shown
                log.debug("descent %d: tau %.3g, |R| %.3g -> %.3g, step %.3g%s, p %.6g, V %.6g", stats["iterations"],
                          tau, r, r_new, step, " (shortened)" if scale < 1 else "", problem.pressure.value,
                          problem.volume())
            # SER, at least ×2 (the flow off a saddle raises ‖R‖ at first), at most ×4 a step; frozen
            # while steps are shortened (the inertia control bounds it where J is not positive)
            if scale == 1.0:
                tau = min(tau * min(max(r / max(r_new, 1e-300), 2.0), 4.0), 1e12)
            r = r_new
        raise SolverError(f"descent did not converge in {max_it} iterations (residual {r:.3g}, "
                          f"p = {float(problem.pressure.value):.6g})")
    finally:
        ldlt.destroy()
        for o in (J, R, d, w_old, Md, g, z2):
            if o is not None:
                o.destroy()


def _factor(ldlt, A, stats) -> int:
    """Factorise A (LDLᵀ); its number of negative eigenvalues."""
    ldlt.set_operator(A)
    stats["factorisations"] += 1
    return ldlt.inertia()[0]


def _most_unstable(comm, J, weight, count, g=None):
    """(λ, v): the most negative eigenpair of J v = λ M v among the ``count`` + 2 nearest 0
    (M = diag(weight) is zero on the σ block: the finite eigenvalues are those of the condensed
    stiffness in the arc metric).  With ``g`` (fixed volume) each candidate is projected
    M-orthogonally onto g⊥, v − (g·v / g·M⁺g) M⁺g, and the most negative one that keeps at
    least half its M-norm is taken (the breathing mode, removed by the constraint, is not)."""
    M = J.duplicate()
    M.zeroEntries()
    M.setDiagonal(weight)
    M.assemble()
    eps = SLEPc.EPS().create(comm)
    eps.setOperators(J, M)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setDimensions(nev=count + 2 + (1 if g is not None else 0))
    eps.setTarget(0.0)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    eps.setTolerances(tol=1e-8, max_it=500)
    st = eps.getST()
    st.setType("sinvert")
    st.setShift(0.0)
    ksp = st.getKSP()
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    eps.solve()
    mg = None
    if g is not None:
        w = weight.getArray(readonly=True)
        mg = g.duplicate()
        mg.setArray(np.where(w > 0, g.getArray(readonly=True) / np.where(w > 0, w, 1.0), 0.0))
    best, vec = math.inf, None
    tmp = J.createVecRight()
    for i in range(eps.getConverged()):
        v = J.createVecRight()
        lam = eps.getEigenpair(i, v).real
        if mg is not None:
            tmp.pointwiseMult(weight, v)
            before = tmp.dot(v)
            v.axpy(-g.dot(v) / g.dot(mg), mg)
            tmp.pointwiseMult(weight, v)
            if tmp.dot(v) < 0.5 * before:
                lam = math.inf
        if lam < best:
            if vec is not None:
                vec.destroy()
            best, vec = lam, v
        else:
            v.destroy()
    for o in (eps, M, tmp, mg):
        if o is not None:
            o.destroy()
    if vec is not None and abs(vec.min()[1]) > abs(vec.max()[1]):
        vec.scale(-1.0)              # a sign fixed by the vector, not by the eigensolver
    if vec is None or best >= 0:
        raise SolverError(f"descent: the inertia counts {count} negative directions, the eigensolver "
                          f"found none among the eigenvalues nearest 0")
    return best, vec


def _scaled(weight, factor, out):
    weight.copy(out)
    out.scale(factor)
    return out
