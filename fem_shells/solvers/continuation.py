"""Pseudo-arclength continuation of R(w, p) = 0 whose corrector is a PETSc SNES.

The solver knows nothing of shells.  It needs a
:class:`~fem_shells.solvers.protocols.ContinuationProblem` (Newton's problem: the state
as a PETSc Vec, the pressure, residual/tangent/dV assembly, volume, energies), and
optionally ``arc_weight()`` (PETSc Vec of per-dof weights of the arc norm, default all
ones) and ``saddle_negatives`` (the number of negative eigenvalues the tangent
has by construction at every stable state, e.g. the size of the negative
definite σ block of a mixed method; default 0).

Arc length.  A point is X = (w, p); the metric is

    ⟨X, Y⟩ = Σ_i a_i w_i y_i + p q / p_s²,     ds² = ⟨ΔX, ΔX⟩,

with a_i = ``arc_weight`` (for the shell 1/(N_u R²) on displacement dofs and
0 on σ dofs: the mean squared nodal displacement over R²) and p_s =
``pressure_scale`` (p_c for the shell).  The corrector solves the extended
system F(w, p) = [R(w, p); ⟨t_k, X − X_k⟩ − Δs] = 0 (t_k the unit tangent at the
last point X_k) with a SNES (options prefix ``prefix``, so ``-<prefix>snes_*``
options work).  Its Jacobian is a bordered shell matrix [[J, dV], [c_wᵀ, c_p]]
and its preconditioner (KSP preonly, so Newton's step is exact) eliminates the
border with one factorisation of J (MUMPS LDLᵀ of the symmetric tangent by
default, LU with ``petsc_options={"pc_type": "lu"}``; two solves J z1 = r_w,
J z2 = dV); where J is singular (MUMPS reports a null pivot, or the Schur
scalar c_p − c_w·z2 vanishes relative to its terms) it factors the assembled
augmented matrix instead.

Stability at a converged point: the inertia of J from a MUMPS LDLᵀ
(INFOG(12) negative pivots): the very factor that solved for the tangent at
that point, so a point costs one factorisation more than its corrector (with
LU, a separate LDLᵀ of the same J: two more).
Pressure control: n_p = neg(J) − saddle_negatives.  Volume control (Π restricted
to dV·δw = 0): by Haynsworth, inertia([[J, g], [gᵀ, 0]]) = inertia(J) +
inertia(−gᵀJ⁻¹g), and the bordered matrix has inertia(J|g⊥) + (1, 1), so
n_V = n_p − [gᵀ J⁻¹ g < 0].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from petsc4py import PETSc
from slepc4py import SLEPc

from fem_shells import compat
from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import LinearSolver


@dataclass
class PathPoint:
    """One converged point of the path (scalars only; the state lives in the problem)."""

    step: int
    arclength: float
    pressure: float
    volume: float
    volume_ratio: float
    energies: dict
    newton_iterations: int
    negative_pressure: int      # negative eigenvalues of the tangent under pressure control
    negative_volume: int        # ... of the tangent restricted to dV·δw = 0 (volume control)
    dp_ds: float
    dv_ds: float                # dV/ds / V0
    ds: float
    extra: dict = field(default_factory=dict)

    def negative(self, control: str) -> int:
        return self.negative_pressure if control == "pressure" else self.negative_volume

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("step", "arclength", "pressure", "volume", "volume_ratio",
                                           "newton_iterations", "negative_pressure", "negative_volume",
                                           "dp_ds", "dv_ds", "ds")}
        d["energies"] = dict(self.energies)
        d.update(self.extra)
        return d


class _Layout:
    """The extended vector X = (w, p): each rank's owned w dofs, then p on the last rank."""

    def __init__(self, w_template: PETSc.Vec, comm):
        self.comm = comm
        self.n = w_template.getLocalSize()
        self.last = comm.rank == comm.size - 1
        self.X = PETSc.Vec().createMPI((self.n + (1 if self.last else 0), PETSc.DECIDE), comm=comm)

    def split(self, X, w: PETSc.Vec) -> float:
        """Copy the w part of X into ``w``; return p (on every rank)."""
        a = X.getArray(readonly=True)
        w.getArray()[:] = a[:self.n]
        p = float(a[self.n]) if self.last else 0.0
        return self.comm.bcast(p, root=self.comm.size - 1)

    def join(self, w: PETSc.Vec, p: float, X) -> None:
        a = X.getArray()
        a[:self.n] = w.getArray(readonly=True)
        if self.last:
            a[self.n] = p


class _BorderedJacobian:
    """MatPython context: y = [J xw + dV xp; c_w·xw + c_p xp]."""

    def __init__(self, cont):
        self.c = cont

    def mult(self, mat, x, y):
        c = self.c
        xp = c.layout.split(x, c._u1)
        c.J.mult(c._u1, c._u2)
        c._u2.axpy(xp, c.dV)
        row = c.cw.dot(c._u1) + c.cp * xp
        c.layout.join(c._u2, row, y)


class _BorderingPC:
    """PCPython context: exact inverse of the bordered Jacobian.

    Bordering with the factorisation of J (two solves); the assembled augmented
    matrix factored by LU where J is singular or the Schur scalar is degenerate.
    """

    def __init__(self, cont):
        self.c = cont

    def setUp(self, pc):
        pass

    def apply(self, pc, x, y):
        self.c._solve_bordered(x, y)


class ArcLengthContinuation:
    """Pseudo-arclength continuation of ``problem`` (see the module docstring).

    ArcLengthContinuation(problem, pressure_scale, ds=0.05, ds_min=1e-6, ds_max=0.5,
                          target_iterations=4, max_cutbacks=8, control="pressure",
                          petsc_options=None, prefix="fem_shells_path_", augmented="auto")

    augmented: "auto" (bordering, full augmented LU where J is singular),
    "always" (always the augmented LU), "never".
    corrector: "bordered" (the SNES on the extended system above) or "newtonal": each
    step is one continuation step of PETSc's own SNESNEWTONAL (PETSc >= 3.22; see
    :meth:`_correct_newtonal`); the critical points are located, and a branch is left,
    with the bordered corrector either way.
    Methods: start(direction), step() -> PathPoint, locate(kind), switch_branch(mode),
    state_arrays()/restore(arrays) for checkpoints, destroy().
    """

    def __init__(self, problem, pressure_scale: float, ds=0.05, ds_min=1e-6, ds_max=0.5,
                 target_iterations=4, max_cutbacks=8, control="pressure", petsc_options=None,
                 prefix="fem_shells_path_", augmented="auto", rtol=1e-9, atol=None, max_it=20,
                 corrector="bordered"):
        if control not in ("pressure", "volume"):
            raise ValueError(f"control must be 'pressure' or 'volume', got {control!r}")
        if corrector not in ("bordered", "newtonal"):
            raise ValueError(f"corrector must be 'bordered' or 'newtonal', got {corrector!r}")
        if corrector == "newtonal" and not compat.HAS_SNES_NEWTONAL:
            raise ValueError(f"corrector 'newtonal': PETSc {compat.petsc_version()} has no SNESNEWTONAL "
                             "(PETSc >= 3.22)")
        self.corrector = corrector
        self._al = None
        self.p = problem
        self.comm = problem.comm
        self.control = control
        self.ps = float(pressure_scale)
        self.ds, self.ds_min, self.ds_max = float(ds), float(ds_min), float(ds_max)
        self.target_iterations, self.max_cutbacks = int(target_iterations), int(max_cutbacks)
        self.count_guard_ds = max(1e-2 * self.ds, self.ds_min)   # see step()
        self.min_secant_cos = 0.9
        self.steps_refused = 0                   # steps taken back by step()'s guards
        self.augmented = augmented
        self.saddle = int(getattr(problem, "saddle_negatives", 0))
        x = problem.state_vector
        self.layout = _Layout(x, self.comm)
        self.J = problem.assemble_jacobian()
        self.R = problem.assemble_residual()
        self.dV = problem.assemble_dvolume()
        self.weight = problem.arc_weight() if hasattr(problem, "arc_weight") else None
        if self.weight is None:
            self.weight = x.copy()
            self.weight.set(1.0)
        self._u1, self._u2, self._z1, self._z2 = (x.duplicate() for _ in range(4))
        self.cw = x.duplicate()            # arc row, w part: weight * t_w
        self.cp = 0.0                      # arc row, p part: t_p / p_s²
        self.tw = x.duplicate()            # unit tangent at the last point
        self.tp = 0.0
        self.w0 = x.duplicate()            # the last converged point
        self.p0 = 0.0
        self.ds_target = 0.0               # Δs of the arc equation
        lin_opts = {"pc_type": "cholesky"} | {k: v for k, v in (petsc_options or {}).items()
                                              if not k.startswith("snes_")}
        self.lin = LinearSolver(self.comm, self.J, lin_opts)
        self.used_augmented = 0            # augmented LU solves so far (a diagnostic)
        self._aug = None
        self._aug_lin = None
        self._aug_fresh = False
        self._J_fresh = False
        self._inertia_ldlt = None           # the LDLᵀ of the stability check, kept (see _inertia)
        self.step_index = 0
        self.arclength = 0.0
        self.last: PathPoint | None = None
        self._snes_setup(petsc_options or {}, prefix, rtol, atol, max_it)
        self.v0 = float(problem.reference_volume)

    # -- the SNES on the extended system ----------------------------------
    def _snes_setup(self, options, prefix, rtol, atol, max_it):
        self._prefix = prefix
        X = self.layout.X
        self.Fvec = X.duplicate()
        N = X.getSize()
        n = X.getLocalSize()
        self.Jmat = PETSc.Mat().createPython(((n, N), (n, N)), _BorderedJacobian(self), comm=self.comm)
        self.Jmat.setUp()
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(prefix)
        snes.setFunction(self._snes_function, self.Fvec)
        snes.setJacobian(self._snes_jacobian, self.Jmat, self.Jmat)
        if atol is None:
            # 1e-10 of the load vector at the pressure scale: above the round-off floor of R
            atol = 1e-10 * max(self.ps * self.dV.norm(), 1e-300)
        snes.setTolerances(rtol=rtol, atol=atol, stol=1e-14, max_it=max_it)
        ksp = snes.getKSP()
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("python")
        pc.setPythonContext(_BorderingPC(self))
        db = PETSc.Options()
        self._opt_names = []
        # the cutback is the globalisation; the predictor's residual is tiny, so PETSc's default
        # divergence test (||F|| > 1e4 ||F_0||) would stop a good Newton iteration
        defaults = {"snes_linesearch_type": "basic", "snes_divergence_tolerance": "-1"}
        for k, v in {**defaults, **options}.items():
            if k.startswith("snes_") and not (k in defaults and db.hasName(prefix + k)):
                db[prefix + k] = v
                self._opt_names.append(prefix + k)
        snes.setFromOptions()
        ksp.setType("preonly")          # the PC is the exact inverse: never iterate on it
        pc.setType("python")
        pc.setPythonContext(_BorderingPC(self))
        self.snes = snes

    def _set_point(self, X):
        p = self.layout.split(X, self.p.state_vector)
        self.p.update_ghosts()
        self.p.pressure.value = p
        return p

    def _snes_function(self, snes, X, F):
        p = self._set_point(X)
        self.p.assemble_residual(self.R)
        self._u1.waxpy(-1.0, self.w0, self.p.state_vector)
        arc = self.cw.dot(self._u1) + self.cp * (p - self.p0) - self.ds_target
        self.layout.join(self.R, arc, F)

    def _snes_jacobian(self, snes, X, J, P):
        self._set_point(X)
        self.p.assemble_jacobian(self.J)
        self.p.assemble_dvolume(self.dV)
        self._J_fresh = True
        self._aug_fresh = False

    # -- bordered solves ---------------------------------------------------
    def _factor(self):
        if self._J_fresh:
            self.lin.set_operator(self.J)
            self._J_fresh = False

    def _null_pivots(self) -> int:
        pc = self.lin.ksp.getPC()
        try:
            F = pc.getFactorMatrix()
            return int(F.getMumpsInfog(28))
        except PETSc.Error:
            return 0

    def _solve_bordered(self, x, y):
        """y = [[J, dV], [c_wᵀ, c_p]]⁻¹ x."""
        rp = self.layout.split(x, self._u1)
        if self.augmented != "always":
            try:
                self._factor()
                self.lin.solve(self._u1, self._z1)
                nulls = self._null_pivots()
                self.lin.solve(self.dV, self._z2)
                cz2 = self.cw.dot(self._z2)
                schur = self.cp - cz2
                degenerate = abs(schur) <= 1e-10 * (abs(self.cp) + abs(cz2))
                if self.augmented == "never" or not (nulls or degenerate):
                    dp = (rp - self.cw.dot(self._z1)) / schur
                    self._z1.axpy(-dp, self._z2)
                    self.layout.join(self._z1, dp, y)
                    return
            except SolverError:
                if self.augmented == "never":
                    raise
        self._solve_augmented(x, y)

    def _assemble_augmented(self):
        """The (N+1)² AIJ matrix [[J, dV], [c_wᵀ, c_p]] in the layout of X (J's rows copied)."""
        comm = self.comm
        N = self.J.getSize()[0]
        r0, r1 = self.J.getOwnershipRange()
        last = self.layout.last
        nloc = r1 - r0 + (1 if last else 0)
        c0, c1 = r0, r1 + (1 if last else 0)       # owned columns of X
        rows = [self.J.getRow(i) for i in range(r0, r1)]
        d_nnz, o_nnz = [], []
        for cols, _ in rows:
            inside = int(np.count_nonzero((cols >= c0) & (cols < c1)))
            d_nnz.append(inside + (1 if last else 0))
            o_nnz.append(len(cols) - inside + (0 if last else 1))
        if last:
            d_nnz.append(nloc)
            o_nnz.append(N + 1 - nloc)
        A = PETSc.Mat().createAIJ(((nloc, N + 1), (nloc, N + 1)), nnz=(d_nnz, o_nnz), comm=comm)
        dv = self.dV.getArray(readonly=True)
        for k, (cols, vals) in enumerate(rows):
            i = r0 + k
            A.setValues([i], cols, vals)
            A.setValue(i, N, dv[k])
        cw = np.concatenate(comm.allgather(self.cw.getArray(readonly=True).copy()))
        if last:
            A.setValues([N], np.arange(N, dtype=PETSc.IntType), cw)
            A.setValue(N, N, self.cp)
        A.assemble()
        return A

    def _solve_augmented(self, x, y):
        if not self._aug_fresh:
            if self._aug is not None:
                self._aug.destroy()
            self._aug = self._assemble_augmented()
            if self._aug_lin is None:
                self._aug_lin = LinearSolver(self.comm, self._aug, {"ksp_type": "preonly", "pc_type": "lu",
                                                                     "pc_factor_mat_solver_type": "mumps"})
            else:
                self._aug_lin.set_operator(self._aug)
            self._aug_fresh = True
        self._aug_lin.solve(x, y)
        self.used_augmented += 1

    # -- tangent, inertia --------------------------------------------------
    def _set_border(self, tw, tp):
        """Arc row from a unit direction (t_w, t_p): c_w = a t_w, c_p = t_p / p_s²."""
        self.cw.pointwiseMult(self.weight, tw)
        self.cp = tp / self.ps**2

    def norm(self, w, p) -> float:
        return math.sqrt(max(self._inner(w, 0.0, w, 0.0), 0.0) + (p / self.ps) ** 2)

    def _tangent(self, border_w, border_p):
        """Unit tangent at the current state, oriented by ⟨border, t⟩ > 0: solves
        [[J, dV], [c_wᵀ, c_p]] t = [0; 1] with c the border direction."""
        self.p.assemble_jacobian(self.J)
        self.p.assemble_dvolume(self.dV)
        self._J_fresh = True
        self._aug_fresh = False
        self._set_border(border_w, border_p)
        rhs = self.layout.X.duplicate()
        out = self.layout.X.duplicate()
        rhs.set(0.0)
        self._u1.set(0.0)
        self.layout.join(self._u1, 1.0, rhs)
        self._solve_bordered(rhs, out)
        tp = self.layout.split(out, self.tw)
        nrm = self.norm(self.tw, tp)
        self.tw.scale(1.0 / nrm)
        self.tp = tp / nrm
        # g·J⁻¹g for the volume-control count: z2 = J⁻¹ dV (bordering solve above), or exactly
        # from the tangent: J t_w = -t_p dV
        for o in (rhs, out):
            o.destroy()

    def _inertia(self, assemble=True):
        """(neg, zero, pos) of J by MUMPS LDLᵀ at the current state.

        The LDLᵀ solver is kept from point to point: J's sparsity pattern never changes,
        so PETSc refactors numerically and MUMPS's symbolic analysis (ordering; up to a
        quarter of a first LDLᵀ of the shell tangent, docs/benchmarks.md) is done once.
        ``assemble=False``: J is already the tangent at this state (just assembled and
        factored by ``_tangent``), so neither is redone."""
        if assemble:
            self.p.assemble_jacobian(self.J)
            self._J_fresh = True
        return self._ldlt_inertia()

    def _ldlt_inertia(self):
        """Inertia of J as it is: read from the bordering's LDLᵀ (refactored only if J changed
        since), or, when the bordering factors by LU, from a kept LDLᵀ of its own."""
        if self.augmented != "always":
            self._factor()
            inertia = self.lin.inertia()
            if inertia is not None:
                return inertia
        if self._inertia_ldlt is None:
            self._inertia_ldlt = LinearSolver(self.comm, self.J, {"pc_type": "cholesky"})
        self._inertia_ldlt.set_operator(self.J)
        return self._inertia_ldlt.inertia()

    def _stability(self):
        """Negative counts (pressure control, volume control) at the current state."""
        neg, zero, _ = self._inertia(assemble=False)    # J: assembled by _tangent at this state
        n_p = neg - self.saddle
        # s = dVᵀ J⁻¹ dV from the tangent: J t_w + t_p dV = 0 ⇒ J⁻¹dV = -t_w / t_p
        s = -self.dV.dot(self.tw) / self.tp if self.tp != 0 else math.inf
        n_v = n_p - (1 if s < 0 else 0)
        return n_p, n_v, zero

    def _point(self, its) -> PathPoint:
        n_p, n_v, _ = self._stability()
        vol = self.p.volume()
        # dV/ds = dV·t_w
        dv_ds = self.dV.dot(self.tw) / self.v0
        return PathPoint(self.step_index, self.arclength, float(self.p.pressure.value), vol, vol / self.v0,
                         self.p.energies(), its, n_p, n_v, self.tp, dv_ds, self.ds)

    # -- corrector -----------------------------------------------------------
    def _correct(self, ds):
        """SNES solve from the predictor X_k + ds t_k with ⟨t_k, X − X_k⟩ = ds.

        Returns Newton iterations; raises SolverError (state restored to X_k)."""
        self._set_border(self.tw, self.tp)
        self.ds_target = ds
        X = self.layout.X
        self._u1.waxpy(ds, self.tw, self.w0)
        self.layout.join(self._u1, self.p0 + ds * self.tp, X)
        self.snes.solve(None, X)
        reason = self.snes.getConvergedReason()
        its = self.snes.getIterationNumber()
        if reason <= 0:
            self._restore_last()
            raise SolverError(f"arc-length corrector failed (SNES reason {reason}) after {its} iterations",
                              step=self.step_index, load=self.p0 + ds * self.tp)
        self._set_point(X)
        return its

    def _newtonal_setup(self):
        """PETSc's SNESNEWTONAL on w for one continuation step from (w0, p0) (see _correct_newtonal)."""
        x = self.p.state_vector
        snes = PETSc.SNES().create(self.comm)
        snes.setType("newtonal")
        snes.setOptionsPrefix(self._prefix + "al_")
        self._alR, self._alX = x.duplicate(), x.duplicate()

        def set_state(X):
            X.copy(self.p.state_vector)
            self.p.update_ghosts()
            self.p.pressure.value = self.p0 + self._al_sign * self.ps * snes.getNewtonALLoadParameter()

        def residual(snes_, X, F):
            set_state(X)
            self.p.assemble_residual(F)

        def tangent_load(snes_, X, Q):    # Q = -dF/dλ = -s p_s dR/dp
            set_state(X)
            self.p.assemble_dvolume(Q)
            Q.scale(-self._al_sign * self.ps)

        def jacobian(snes_, X, J, P):
            set_state(X)
            self.p.assemble_jacobian(self.J)

        snes.setFunction(residual, self._alR)
        snes.setNewtonALFunction(tangent_load)
        snes.setJacobian(jacobian, self.J, self.J)
        snes.setTolerances(rtol=self.snes.getTolerances()[0], atol=self.snes.getTolerances()[1], stol=1e-14,
                           max_it=self.snes.getTolerances()[3])
        snes.setForceIteration(True)
        db = PETSc.Options()
        # a huge λ range: the step's direction is s, never clipped; one step per solve
        for k, v in {"snes_newtonal_lambda_min": -1e300, "snes_newtonal_lambda_max": 1e300,
                     "snes_newtonal_max_continuation_steps": 1, "ksp_type": "preonly", "pc_type": "lu",
                     "pc_factor_mat_solver_type": "mumps"}.items():
            if not db.hasName(self._prefix + "al_" + k):
                db[self._prefix + "al_" + k] = v
                self._opt_names.append(self._prefix + "al_" + k)
        snes.setFromOptions()
        self._al = snes
        self._al_sign = 1.0

    def _correct_newtonal(self, ds):
        """One SNESNEWTONAL continuation step from the last point; returns (iterations, arc length
        of the step in this solver's norm).

        SNESNEWTONAL solves F(w, λ) = R(w, p0 + s λ p_s) = 0 with its arc equation
        ‖Δw‖² + ψ² Δλ² = S² in the plain l2 norm over all dofs, starting each solve at λ = 0
        with the predictor Δλ > 0; s = sign(dp/ds) of the last tangent carries the direction
        round folds.  With a = the largest arc weight, S = ds/√a and ψ² = 1/a make its norm ours
        on the weighted dofs (the shell's displacements); unweighted dofs (σ) count in it too,
        so its steps are shorter there.  Its iteration count includes the predictor."""
        if self._al is None:
            self._newtonal_setup()
        a = self.weight.max()[1]
        self._al_sign = 1.0 if self.tp >= 0 else -1.0
        db = PETSc.Options()
        db[self._prefix + "al_snes_newtonal_step_size"] = ds / math.sqrt(a)
        db[self._prefix + "al_snes_newtonal_psisq"] = 1.0 / a
        for k in ("snes_newtonal_step_size", "snes_newtonal_psisq"):
            if self._prefix + "al_" + k not in self._opt_names:
                self._opt_names.append(self._prefix + "al_" + k)
        self._al.setFromOptions()
        self.w0.copy(self._alX)
        self._al.solve(None, self._alX)
        reason, its = self._al.getConvergedReason(), self._al.getIterationNumber()
        # SNESNEWTONAL ends a solve that used up max_continuation_steps (here 1) with
        # DIVERGED_MAX_IT even when that step converged; the step itself ran out of Newton
        # iterations only if it used all max_it of them
        converged = reason > 0 or (reason == PETSc.SNES.ConvergedReason.DIVERGED_MAX_IT
                                   and its < self._al.getTolerances()[3])
        if not converged:
            self._restore_last()
            raise SolverError(f"SNESNEWTONAL step failed (SNES reason {reason}) after {its} iterations",
                              step=self.step_index, load=self.p0)
        p = self.p0 + self._al_sign * self.ps * self._al.getNewtonALLoadParameter()
        self._alX.copy(self.p.state_vector)
        self.p.update_ghosts()
        self.p.pressure.value = p
        self._u1.waxpy(-1.0, self.w0, self._alX)
        return its, self.norm(self._u1, p - self.p0)

    def _restore_last(self):
        self.w0.copy(self.p.state_vector)
        self.p.update_ghosts()
        self.p.pressure.value = self.p0

    # -- the path ------------------------------------------------------------
    def start(self, direction=+1.0, its=0, by="pressure") -> PathPoint:
        """The current state (an equilibrium) as the first point; the initial tangent is the
        one with sign(dp/ds) = ``direction`` (``by="volume"``: sign(dV/ds) = ``direction``)."""
        self.p.state_vector.copy(self.w0)
        self.p0 = float(self.p.pressure.value)
        self._u1.set(0.0)
        self._tangent(self._u1, self.ps)
        sign = self.tp if by == "pressure" else self.dV.dot(self.tw)
        if sign * direction < 0:
            self.tw.scale(-1.0)
            self.tp = -self.tp
        self.last = self._point(its)
        return self.last

    def step(self) -> PathPoint:
        """One predictor–corrector step with adaptive ds (cutback on failure).

        A step whose negative count (under the control) changes by more than one is taken
        back and halved, down to ``count_guard_ds``: a single loss of stability changes it
        by one, so a larger change is a jump onto another branch, or a multiplet crossing
        that only an exactly symmetric problem makes simultaneous (then the step is taken
        once it is that short).  So is a step whose secant leaves the tangent at either end
        by more than acos(``min_secant_cos``) = 26° (a corrector that converged on a nearby
        branch: on the paper's icosahedral shell a step of 0.004 kept the count change to one
        but went from V/V0 = 0.83309 to 0.83354 while dV/ds < 0 at both ends).  Measured on
        the coarse icosahedral shell of
        tests/test_cycle_defected.py: a step of 0.067 passed the fold in V of the icosahedral
        branch (V/V0 = 0.8363, p = 0.782 p_c; count 0 → 1 in steps of 0.005) and converged on
        a state of count 7 at V/V0 = 0.8306, another branch.  And so is a step across which
        the control's level turns back (dp/ds, under volume control dV/ds, changes sign)
        while the count does not change: a fold of the control changes the count by one, so
        the step has passed a fold and the unstable stretch beyond it (the octahedral shell's
        reinflation passed its buckled branch's fold at V/V0 = 0.7840 in a step of 0.02 and
        went on deflating, stable, on the branch's far side)."""
        snap = self._snapshot()
        index, before = self.step_index, self.last
        while True:
            pt = self._step_once()
            change = abs(pt.negative(self.control) - before.negative(self.control))
            turned = pt.extra.get("secant_cos", 1.0) < self.min_secant_cos
            turned_back = change == 0 and self.fold_indicator(before) * self.fold_indicator(pt) < 0
            if (change <= 1 and not turned and not turned_back) or pt.ds <= self.count_guard_ds:
                for v in (snap["w"], snap["tw"]):
                    v.destroy()
                return pt
            self._restore_snapshot(snap)
            self.step_index = index
            self.ds = max(0.5 * pt.ds, self.ds_min)
            self.steps_refused += 1

    def _step_once(self) -> PathPoint:
        ds = self.ds
        newtonal = self.corrector == "newtonal" and self.tp != 0.0   # a branch switch (tp = 0) stays bordered
        for cut in range(self.max_cutbacks + 1):
            try:
                if newtonal:
                    its, done = self._correct_newtonal(ds)
                else:
                    its, done = self._correct(ds), ds
                break
            except SolverError as err:
                ds *= 0.5
                if ds < self.ds_min or cut == self.max_cutbacks:
                    raise SolverError(f"continuation failed at step {self.step_index + 1}, p = {self.p0:.6g}: "
                                      f"{err}; step cut below ds_min = {self.ds_min:g}",
                                      step=self.step_index + 1, load=self.p0) from None
        self._accept(done, its)
        # adapt: aim at target_iterations per step
        factor = min(2.0, max(0.5, self.target_iterations / max(its, 1)))
        self.ds = min(self.ds_max, max(self.ds_min, ds * factor))
        self.last.ds = done
        return self.last

    def _accept(self, ds, its):
        """Make the corrected state the new point: secant-oriented tangent, stability."""
        self._keep_previous()
        x = self.p.state_vector
        p = float(self.p.pressure.value)
        # secant direction (X - X_k)/|X - X_k| orients the new tangent
        sec_w = x.copy()
        sec_w.axpy(-1.0, self.w0)
        sec_p = p - self.p0
        nrm = self.norm(sec_w, sec_p)
        sec_w.scale(1.0 / nrm)
        turn_before = self._inner(self.tw, self.tp, sec_w, sec_p / nrm)
        x.copy(self.w0)
        self.p0 = p
        self._tangent(sec_w, sec_p / nrm)
        turn_after = self._inner(self.tw, self.tp, sec_w, sec_p / nrm)
        sec_w.destroy()
        self.step_index += 1
        self.arclength += ds
        self.last = self._point(its)
        # cos of the angles between the secant and the tangents at both ends (1 on a straight branch)
        self.last.extra["secant_cos"] = min(turn_before, turn_after)

    def _inner(self, w, p, v, q) -> float:
        """⟨(w, p), (v, q)⟩ in the arc metric."""
        self._u2.pointwiseMult(self.weight, w)
        return self._u2.dot(v) + p * q / self.ps**2

    def _keep_previous(self):
        if not hasattr(self, "_prev"):
            self._prev = {"w": self.w0.duplicate(), "tw": self.tw.duplicate()}
        self.w0.copy(self._prev["w"])
        self.tw.copy(self._prev["tw"])
        self._prev.update(p=self.p0, tp=self.tp, point=self.last, arclength=self.arclength)

    def _snapshot(self):
        return {"w": self.w0.copy(), "tw": self.tw.copy(), "p": self.p0, "tp": self.tp, "point": self.last,
                "arclength": self.arclength, "ds": self.ds}

    def _restore_snapshot(self, snap):
        snap["w"].copy(self.w0)
        snap["tw"].copy(self.tw)
        self.p0, self.tp, self.last, self.arclength, self.ds = (snap[k] for k in ("p", "tp", "point",
                                                                                 "arclength", "ds"))
        self._restore_last()
        self.p.assemble_dvolume(self.dV)

    def _at(self, sigma, base=None):
        """Corrected point at arc σ from the previous point: the state is left there; returns
        (fold indicator, PathPoint).  The predictor starts from ``base`` (a converged point
        between, a dict w, tw, p, tp, sigma: its state, unit tangent and arc from the previous
        point; default the previous point itself) along its tangent, by σ − base["sigma"], and
        the new tangent is oriented by base's."""
        prev = self._prev
        base = base or {"w": prev["w"], "tw": prev["tw"], "p": prev["p"], "tp": prev["tp"], "sigma": 0.0}
        base["w"].copy(self.w0)
        base["tw"].copy(self.tw)
        self.p0, self.tp = base["p"], base["tp"]
        its = self._correct(sigma - base["sigma"])
        self._tangent(base["tw"], base["tp"])
        self.arclength = prev["arclength"] + sigma
        pt = self._point(its)
        return self.fold_indicator(pt), pt

    def locate(self, kind: str, tol=1e-7, max_evaluations=60):
        """Locate the critical point between the previous and the last point.

        kind "fold": the zero of the fold indicator (dp/ds, or dV/ds under volume
        control) by the Illinois (regula falsi) method; "bifurcation": the change of the
        negative count by bisection (:meth:`_locate_bifurcation`).  ``tol``:
        bracket width in arc length.  Returns (PathPoint at the critical point, its state
        copy, tangent copy, t_p); the continuation is left at the last point as before.
        ``extra``: "bracket" (its final width) and "evaluations" (points corrected)."""
        if kind == "bifurcation":
            return self._locate_bifurcation(tol, max_evaluations)
        snap = self._snapshot()
        last = self.last
        a, b = 0.0, last.ds
        ga, gb = self.fold_indicator(self._prev["point"]), self.fold_indicator(last)
        best = (b, last)
        current = None
        side = 0
        evaluations = 0
        for _ in range(max_evaluations):
            if b - a <= tol:
                break
            m = (a * gb - b * ga) / (gb - ga)
            if not a < m < b:
                m = 0.5 * (a + b)
            m, pt = self._at_or_near(a, b, m)
            evaluations += 1
            current = m
            if pt is None:
                break
            best = (m, pt)
            gm = self.fold_indicator(pt)
            if abs(gm) <= 1e-12:
                break
            if (gm > 0) == (ga > 0):
                a, ga = m, gm
                if side == -1:
                    gb *= 0.5
                side = -1
            else:
                b, gb = m, gm
                if side == +1:
                    ga *= 0.5
                side = +1
        sigma, pt = best
        if sigma != current:     # leave the state at the reported point
            _, pt = self._at(sigma)
            evaluations += 1
        state, tangent, tp = self.p.state_vector.copy(), self.tw.copy(), self.tp
        pt.extra.update(bracket=b - a, evaluations=evaluations)
        self._restore_snapshot(snap)
        return pt, state, tangent, tp

    def _at_or_near(self, a, b, m, bases=None):
        """The corrected point at arc m in (a, b), or, where Newton fails there (at a
        bifurcation the extended Jacobian is singular too and Newton's basin shrinks to
        nothing close to it), at 0.35 or 0.65 of the bracket: (arc, PathPoint), or (None, None)
        if all three fail.  ``bases``: the bracket ends as :meth:`_at` bases (the nearer one
        predicts); default: predict from the previous point."""
        for m in (m, a + 0.35 * (b - a), a + 0.65 * (b - a)):
            base = bases and min(bases, key=lambda e: abs(e["sigma"] - m))
            try:
                return m, self._at(m, base)[1]
            except SolverError:
                pass
        return None, None

    def _locate_bifurcation(self, tol, max_evaluations):
        """The bifurcation between the previous point (negative count n_a) and the last, by
        bisection on the count (a point with count n_a is before it) to a bracket of ``tol``.
        Each corrector predicts from the nearer bracket end, so its predictor error shrinks
        with the bracket.  (Measured on the coarse icosahedral shell of
        tests/test_cycle_defected.py, on a bracket that a step had stretched across two
        branches before step() refused such steps: predicted from the previous point, Newton
        failed in 20 iterations at every point tried within 0.02 arc of the crossing, and the
        bisection stopped at a bracket of 0.022, a third of the step; from the nearer end all
        10 points converged, in 1–6 iterations.)
        (A secant on the lowest eigenvalues of J nearest 0 was tried: in the mixed system the
        crossing one is not reliably among them, so its sign disagreed with the count.)  The
        reported point is the bracket's far end, past the crossing; its
        ``extra["interpolated"]`` is the linear interpolation of the crossing between the
        bracket's ends by the eigenvalue of J crossing 0 (error O(bracket²))."""
        snap = self._snapshot()
        prev, last = self._prev["point"], self.last
        n_a = prev.negative(self.control)
        lo = {"w": self._prev["w"].copy(), "tw": self._prev["tw"].copy(), "p": self._prev["p"],
              "tp": self._prev["tp"], "sigma": 0.0, "point": prev}
        hi = {"w": snap["w"].copy(), "tw": snap["tw"].copy(), "p": snap["p"], "tp": snap["tp"],
              "sigma": last.ds, "point": last}
        evaluations = 0
        for _ in range(max_evaluations):
            if hi["sigma"] - lo["sigma"] <= tol:
                break
            m, pt = self._at_or_near(lo["sigma"], hi["sigma"], 0.5 * (lo["sigma"] + hi["sigma"]), bases=(lo, hi))
            evaluations += 1
            if pt is None:
                break
            new = {"w": self.p.state_vector.copy(), "tw": self.tw.copy(), "p": pt.pressure,
                   "tp": self.tp, "sigma": m, "point": pt}
            before = pt.negative(self.control) == n_a
            old = lo if before else hi
            old["w"].destroy()
            old["tw"].destroy()
            lo, hi = (new, hi) if before else (lo, new)
        pa, pt = lo["point"], hi["point"]
        # the bracket ends are regular points; the eigenvalue of J crossing 0 is linear in
        # the arc there: interpolate its zero (error O(bracket²))
        ga = min(self.critical_modes(lo["w"], 1, vectors=False)[0])
        kb = max(pt.negative(self.control) - n_a, 1)
        gb = min(self.critical_modes(hi["w"], kb + 1, vectors=False)[0])
        if ga > 0 > gb:
            t = ga / (ga - gb)
            pt.extra["interpolated"] = {"arclength": pa.arclength + t * (pt.arclength - pa.arclength),
                                        "pressure": pa.pressure + t * (pt.pressure - pa.pressure),
                                        "volume_ratio": pa.volume_ratio + t * (pt.volume_ratio - pa.volume_ratio),
                                        "eigenvalues": [ga, gb]}
        pt.extra.update(bracket=hi["sigma"] - lo["sigma"], evaluations=evaluations)
        lo["w"].destroy()
        lo["tw"].destroy()
        self._restore_snapshot(snap)
        return pt, hi["w"], hi["tw"], hi["tp"]

    def critical_modes(self, state, count, tol=1e-10, vectors=True):
        """The ``count`` eigenvectors of J nearest 0 at ``state`` (SLEPc shift-and-invert, MUMPS):
        the critical modes of a bifurcation.  Returns (eigenvalues, list of Vecs); the problem is
        left at the last point."""
        snap = self._snapshot()
        state.copy(self.p.state_vector)
        self.p.update_ghosts()
        self.p.assemble_jacobian(self.J)
        eps = SLEPc.EPS().create(self.comm)
        eps.setOperators(self.J)
        eps.setProblemType(SLEPc.EPS.ProblemType.HEP)
        eps.setDimensions(nev=count)
        eps.setTarget(0.0)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        eps.setTolerances(tol=tol, max_it=500)
        st = eps.getST()
        st.setType("sinvert")
        st.setShift(0.0)
        ksp = st.getKSP()
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        eps.solve()
        values, out = [], []
        for i in range(min(eps.getConverged(), count)):
            v = self.J.createVecRight()
            values.append(eps.getEigenpair(i, v).real)
            if vectors:
                out.append(v)
            else:
                v.destroy()
        eps.destroy()
        self._J_fresh = True
        self._restore_snapshot(snap)
        return values, out

    def switch_branch(self, state, pressure, direction) -> None:
        """Restart the path at the critical ``state`` (at ``pressure``) along ``direction``
        (a Vec in the state layout, e.g. a critical mode): the next step's predictor is
        X* + ds (d, 0)/|d| and its arc equation ⟨(d, 0), X − X*⟩ = ds."""
        state.copy(self.w0)
        self.p0 = float(pressure)
        direction.copy(self.tw)
        self.tp = 0.0
        self.tw.scale(1.0 / self.norm(self.tw, 0.0))
        self._restore_last()

    def fold_indicator(self, point: PathPoint) -> float:
        """dp/ds under pressure control, dV/ds under volume control."""
        return point.dp_ds if self.control == "pressure" else point.dv_ds

    def state_arrays(self) -> dict:
        """The continuation variables of the last point (this rank's owned part)."""
        return {"w": self.w0.getArray(readonly=True).copy(), "tw": self.tw.getArray(readonly=True).copy(),
                "scalars": np.array([self.p0, self.tp, self.ds, self.arclength, self.step_index])}

    def restore(self, arrays: dict, point: PathPoint) -> None:
        self.w0.getArray()[:] = arrays["w"]
        self.tw.getArray()[:] = arrays["tw"]
        p0, tp, ds, arc, step = arrays["scalars"]
        self.p0, self.tp, self.ds, self.arclength, self.step_index = float(p0), float(tp), float(ds), float(arc), int(step)
        self._restore_last()
        self.p.assemble_dvolume(self.dV)
        self.last = point

    def destroy(self):
        self.snes.destroy()
        if self._al is not None:
            self._al.destroy()
            self._alR.destroy()
            self._alX.destroy()
        self.Jmat.destroy()
        self.lin.destroy()
        if self._aug_lin is not None:
            self._aug_lin.destroy()
        if self._aug is not None:
            self._aug.destroy()
        if self._inertia_ldlt is not None:
            self._inertia_ldlt.destroy()
        db = PETSc.Options()
        for name in self._opt_names:
            db.delValue(name)
        for o in (self.J, self.R, self.dV, self._u1, self._u2, self._z1, self._z2, self.cw, self.tw, self.w0,
                  self.Fvec):
            o.destroy()
