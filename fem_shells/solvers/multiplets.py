"""Leaving a multiple bifurcation along a chosen ray of its critical eigenspace.

At a bifurcation where the tangent J has a k-fold (near-)null space E = span Φ,
Φ = (φ_1 … φ_k) orthonormal (a symmetric multiplet: the sphere's 2l + 1 modes of level
l), branches leave only along the solution rays a of the reduced (bifurcation) equations
on E — for the sphere the directions fixed by an isotropy subgroup, the axisymmetric
Y_l0 first (the equivariant branching lemma).  A corrector given one direction d = Φa
and an arc equation along it leaves the other k − 1 directions near-null: its Jacobian
is near-singular and it slides back to the fundamental branch.  Here the whole
E-component of the state is prescribed instead, at a distance ε along a:

    R(w, p) + Φ μ = 0,      Φᵀ(w − w*) = ε a,      aᵀ μ = 0,

unknowns w, the load p and k multipliers μ.  It is the Lyapunov–Schmidt splitting
solved at finite ε: the residual vanishes off E ((I − ΦΦᵀ)R = 0) and along a
(aᵀΦᵀR = 0), which fixes p(ε); μ = −ΦᵀR is what is left of the reduced equations across
a, zero exactly when a is a ray (on a mesh that breaks the symmetry slightly, small).
Newton on it borders a factorisation of J (regular at ε ≠ 0 off p*) with the k + 1
columns J⁻¹[∂R/∂p, Φ] and a (k + 1)-square dense system for (δp, δμ).
"""
from __future__ import annotations

import numpy as np

from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import LinearSolver


#: ray_point gives up when the residual grows past this multiple of its first value
DIVERGED = 1e4


def ray_point(problem, base, modes, ray, eps, atol, max_it=25, petsc_options=None) -> dict:
    """Solve the constrained system of the module docstring at distance ``eps`` along
    ``ray`` (coefficients a, unit length) from the critical state ``base`` (a Vec); Newton
    starts from the problem's current state and load.  ``modes`` are the constraint vectors
    (Φ; with a metric M on the state, MΦ for modes orthonormal in it, so that ε is measured
    in that metric).

    Converged when ‖R + Φμ‖ ≤ ``atol``; given up after ``max_it`` iterations, or as soon as
    ‖R + Φμ‖ exceeds :data:`DIVERGED` times its first value.  The problem is left at the solution.  Returns
    {"pressure", "iterations", "residual", "multiplier", "multipliers"}: the load p(ε), Newton
    iterations, ‖R + Φμ‖, ‖μ‖ and μ (the reduced equations' residual across the ray, in the
    units of R).
    Raises SolverError (the problem left where Newton stopped) without convergence."""
    a = np.asarray(ray, dtype=float)
    a = a / np.linalg.norm(a)
    k = len(modes)
    w = problem.state_vector
    J = problem.assemble_jacobian()
    dR = problem.assemble_dvolume()          # ∂R/∂p, the load column of the continuation
    F = problem.assemble_residual()
    lin = LinearSolver(problem.comm, J, {"pc_type": "lu"} | dict(petsc_options or {}))
    Z = [w.duplicate() for _ in range(k + 1)]
    z0, dw, shift = w.duplicate(), w.duplicate(), w.duplicate()
    mu = np.zeros(k)
    p = float(problem.pressure.value)
    try:
        for it in range(max_it + 1):
            problem.assemble_residual(F)
            for m, phi in zip(mu, modes):
                F.axpy(m, phi)
            res = F.norm()
            if res <= atol and it > 0:
                return {"pressure": p, "iterations": it, "residual": res, "multiplier": float(np.linalg.norm(mu)),
                        "multipliers": mu.tolist()}
            res0 = res if it == 0 else res0
            if it == max_it or not res <= DIVERGED * res0:
                break
            problem.assemble_jacobian(J)
            problem.assemble_dvolume(dR)
            lin.set_operator(J)
            lin.solve(F, z0)
            for col, rhs in zip(Z, [dR, *modes]):
                lin.solve(rhs, col)
            shift.waxpy(-1.0, base, w)
            f2 = np.array([phi.dot(shift) for phi in modes]) - eps * a
            # Φᵀδw = −f2 with δw = −z0 − Z [δp; δμ], and aᵀδμ = −aᵀμ
            A = np.zeros((k + 1, k + 1))
            rhs = np.zeros(k + 1)
            for i, phi in enumerate(modes):
                A[i] = [phi.dot(col) for col in Z]
                rhs[i] = f2[i] - phi.dot(z0)
            A[k, 1:] = a
            rhs[k] = -a @ mu
            step = np.linalg.solve(A, rhs)
            dw.set(0.0)
            dw.axpy(-1.0, z0)
            for s, col in zip(step, Z):
                dw.axpy(-s, col)
            w.axpy(1.0, dw)
            problem.update_ghosts()
            p += step[0]
            problem.pressure.value = p
            mu += step[1:]
    finally:
        lin.destroy()
        for v in (J, dR, F, z0, dw, shift, *Z):
            v.destroy()
    raise SolverError(f"the constrained step off the multiplet did not converge: {it} Newton iterations "
                      f"(‖R + Φμ‖ = {res:.3g} > {atol:.3g}, ε = {eps:.3g}"
                      + (f"; diverged past {DIVERGED:g} times the first residual)" if it < max_it else ")"), load=p)


def refine_ray(multipliers, ray, tol, max_it=12, h=1e-6) -> tuple[np.ndarray, np.ndarray, int]:
    """A solution ray near ``ray``: Newton on the unit sphere of E for μ(a) = 0, with
    ``multipliers(a)`` the μ of :func:`ray_point` at a fixed ε (k numbers, aᵀμ = 0).

    Steps t in the tangent plane a⊥ (basis B from a QR of [a, I]) solve the least-squares
    problem (∂μ/∂t) t = −μ, with ∂μ/∂t by forward differences of size ``h`` (k − 1
    evaluations); a ← (a + Bt)/|a + Bt|.  Returns (a, μ(a), iterations); SolverError when
    ‖μ‖ > ``tol`` after ``max_it``.  Near a ray of a symmetric problem the iteration is
    Newton's (quadratic); at a ray the μ of the transverse directions vanish by symmetry."""
    a = np.asarray(ray, dtype=float) / np.linalg.norm(ray)
    k = len(a)
    for it in range(max_it + 1):
        mu = np.asarray(multipliers(a), dtype=float)
        if np.linalg.norm(mu) <= tol:
            return a, mu, it
        if it == max_it:
            break
        q, _ = np.linalg.qr(np.column_stack([a, np.eye(k)]))
        B = q[:, 1:k]
        D = np.column_stack([(np.asarray(multipliers(_unit(a + h * B[:, j])), dtype=float) - mu) / h
                             for j in range(k - 1)])
        t, *_ = np.linalg.lstsq(D, -mu, rcond=None)
        a = _unit(a + B @ t)
    raise SolverError(f"no solution ray near the start: ‖μ‖ = {np.linalg.norm(mu):.3g} > {tol:.3g} "
                      f"after {max_it} Newton steps on the sphere of the critical eigenspace")


def _unit(a):
    return a / np.linalg.norm(a)


def pattern_ray(coefficients: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
    """The combination a of k modes whose level-l normal displacement is the pattern
    ``target`` (2l + 1 coefficients on Y_l,−l … Y_l,l, e.g. the zonal Y_l0 or a ray of
    :func:`fem_shells.shapes.symmetry.axial_rays`), by least squares: min ‖Cᵀa − target‖
    with C the (k, 2l + 1) coefficients of the modes.  a is scaled to unit length; returns
    (a, the share (c·t)²/(|c|²|t|²) of the target in c = Cᵀa: 1 when the modes span level l)."""
    C = np.asarray(coefficients, dtype=float)
    t = np.asarray(target, dtype=float)
    a, *_ = np.linalg.lstsq(C.T, t, rcond=None)
    c = C.T @ a
    share = float(c @ t) ** 2 / max(float(c @ c) * float(t @ t), 1e-300)
    return a / np.linalg.norm(a), share
