"""Pseudo-arclength continuation of R(w, p) = 0 whose corrector is a PETSc SNES: the
predictor–corrector steps, their step control and the count guard.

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
options work).  Its Jacobian is the bordered matrix [[J, dV], [c_wᵀ, c_p]], solved
exactly by bordering a factorisation of J, whose LDLᵀ also gives the stability count
(:mod:`fem_shells.solvers.bordered`).  Folds and bifurcations between two points, their
modes and branch switching: :mod:`fem_shells.solvers.critical_points`.

Phase conditions (:meth:`ArcLengthContinuation.hold_orbit`).  Where the problem's
equilibria come in continuous families — a buckling pattern of a perfect sphere turned by
any rotation is an equal equilibrium — J has near-null directions along the family (the
orbit) wherever the discretisation breaks the symmetry only slightly, and a corrector
drifts along them or fails.  Held off the orbit, each step solves

    R(w, p) + G μ = 0,     ⟨t_k, X − X_k⟩ = Δs,     Gᵀ(w − w_k) = 0,

with g_j = M T_j w_k / ‖M T_j w_k‖ the orbit's tangents at the last point, T_j w_k (a
problem's generators, e.g. the infinitesimal rotations of the pattern), in the arc metric
M, and k multipliers μ: the force that holds the state on its section of the orbit.  It
vanishes for the exactly symmetric problem (there R is orthogonal to every T_j w), so
‖Gμ‖ / ‖p dV‖ (``orbit_force`` of each point) is the discrete problem's departure from it.
The counts are then those of J restricted to G⊥: the orbit's neutral directions left out.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from petsc4py import PETSc

from fem_shells import compat
from fem_shells.solvers.bordered import BorderedAlgebra, BorderedJacobian, BorderingPC, Layout
from fem_shells.solvers.critical_points import CriticalPoints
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

    @classmethod
    def from_dict(cls, d: dict) -> "PathPoint":
        """The point :meth:`as_dict` wrote (a checkpoint's): its fields, the rest as ``extra``."""
        d = dict(d)
        energies = d.pop("energies")
        extra = {k: d.pop(k) for k in list(d) if k not in cls.__dataclass_fields__}
        return cls(energies=energies, extra=extra, **d)


class ArcLengthContinuation(BorderedAlgebra, CriticalPoints):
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
        self.orbit: list = []              # g_1 … g_k, the phase conditions (hold_orbit)
        self._orbit_of = None
        self.mu = self.mu0 = np.zeros(0)   # their multipliers: at the current iterate, at the last point
        self._Z = []                       # J⁻¹(dV, g_1 … g_k) of the bordering
        self.layout = Layout(x, self.comm)
        self.J = problem.assemble_jacobian()
        self.R = problem.assemble_residual()
        self.dV = problem.assemble_dvolume()
        self.weight = problem.arc_weight() if hasattr(problem, "arc_weight") else None
        if self.weight is None:
            self.weight = x.copy()
            self.weight.set(1.0)
        self._u1, self._u2, self._z1 = (x.duplicate() for _ in range(3))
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

    def hold_orbit(self, tangents_of) -> None:
        """Phase conditions from here on (module docstring): ``tangents_of(w)`` returns the k
        orbit tangents T_j w at a state-layout Vec w (new Vecs); ``None`` releases the orbit.
        The next steps' corrector has 1 + k scalars beside w (its SNES is rebuilt with the
        same options and tolerances)."""
        if self.corrector == "newtonal" and tangents_of is not None:
            raise ValueError("hold_orbit: the newtonal corrector has no phase conditions; use corrector 'bordered'")
        self._orbit_of = tangents_of
        self._anchor_orbit()
        k = len(self.orbit)
        rtol, atol, _, max_it = self.snes.getTolerances()
        options = self._snes_options
        for o in (self.snes, self.Jmat, self.Fvec, self.layout.X):
            o.destroy()
        self.layout = Layout(self.p.state_vector, self.comm, 1 + k)
        self._snes_setup(options, self._prefix, rtol, atol, max_it)
        self.mu = self.mu0 = np.zeros(k)

    def _anchor_orbit(self):
        """g_j = M T_j w0 / ‖M T_j w0‖ at the last point w0 (no-op without an orbit)."""
        for g in self.orbit:
            g.destroy()
        self.orbit = []
        if self._orbit_of is None:
            return
        for t in self._orbit_of(self.w0):
            t.pointwiseMult(self.weight, t)
            t.scale(1.0 / max(t.norm(), 1e-300))
            self.orbit.append(t)

    # -- the SNES on the extended system ----------------------------------
    def _snes_setup(self, options, prefix, rtol, atol, max_it):
        self._prefix, self._snes_options = prefix, options
        X = self.layout.X
        self.Fvec = X.duplicate()
        N = X.getSize()
        n = X.getLocalSize()
        self.Jmat = PETSc.Mat().createPython(((n, N), (n, N)), BorderedJacobian(self), comm=self.comm)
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
        pc.setPythonContext(BorderingPC(self))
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
        pc.setPythonContext(BorderingPC(self))
        self.snes = snes

    def _set_point(self, X):
        e = self.layout.split(X, self.p.state_vector)
        self.p.update_ghosts()
        p, self.mu = float(e[0]), e[1:]
        self.p.pressure.value = p
        return p

    def _snes_function(self, snes, X, F):
        p = self._set_point(X)
        self.p.assemble_residual(self.R)
        for m, g in zip(self.mu, self.orbit):
            self.R.axpy(m, g)
        self._u1.waxpy(-1.0, self.w0, self.p.state_vector)
        arc = self.cw.dot(self._u1) + self.cp * (p - self.p0) - self.ds_target
        self.layout.join(self.R, [arc, *(g.dot(self._u1) for g in self.orbit)], F)

    def _snes_jacobian(self, snes, X, J, P):
        self._set_point(X)
        self.p.assemble_jacobian(self.J)
        self.p.assemble_dvolume(self.dV)
        self._J_fresh = True
        self._aug_fresh = False

    # -- tangent, stability ----------------------------------------------
    def norm(self, w, p) -> float:
        return math.sqrt(max(self._inner(w, 0.0, w, 0.0), 0.0) + (p / self.ps) ** 2)

    def _tangent(self, border_w, border_p):
        """Unit tangent at the current state, oriented by ⟨border, t⟩ > 0: solves
        [[J, dV, G], [c_wᵀ, c_p, 0], [Gᵀ, 0, 0]] t = [0; 1; 0] with c the border direction."""
        self.p.assemble_jacobian(self.J)
        self.p.assemble_dvolume(self.dV)
        self._J_fresh = True
        self._aug_fresh = False
        self._set_border(border_w, border_p)
        rhs = self.layout.X.duplicate()
        out = self.layout.X.duplicate()
        rhs.set(0.0)
        self._u1.set(0.0)
        self.layout.join(self._u1, [1.0] + [0.0] * len(self.orbit), rhs)
        self._solve_bordered(rhs, out)
        tp = float(self.layout.split(out, self.tw)[0])
        nrm = self.norm(self.tw, tp)
        self.tw.scale(1.0 / nrm)
        self.tp = tp / nrm
        for o in (rhs, out):
            o.destroy()

    def _stability(self):
        """Negative counts (pressure control, volume control) at the current state."""
        neg, zero, _ = self._inertia(assemble=False)    # J: assembled by _tangent at this state
        n_p = neg - self.saddle
        if self.orbit:
            # J restricted to G⊥ and to (G, dV)⊥: neg(J) − neg of BᵀJ⁻¹B (module bordered)
            Z = self._border_solves()                    # J⁻¹(dV, G), J as factored by _tangent
            B = self._border_columns()
            S = np.array([[b.dot(z) for z in Z] for b in B])
            S = 0.5 * (S + S.T)
            n_v = n_p - int(np.sum(np.linalg.eigvalsh(S) < 0))
            n_p -= int(np.sum(np.linalg.eigvalsh(S[1:, 1:]) < 0))
            return n_p, n_v, zero
        # s = dVᵀ J⁻¹ dV from the tangent: J t_w + t_p dV = 0 ⇒ J⁻¹dV = -t_w / t_p
        s = -self.dV.dot(self.tw) / self.tp if self.tp != 0 else math.inf
        n_v = n_p - (1 if s < 0 else 0)
        return n_p, n_v, zero

    def _point(self, its) -> PathPoint:
        n_p, n_v, _ = self._stability()
        vol = self.p.volume()
        # dV/ds = dV·t_w
        dv_ds = self.dV.dot(self.tw) / self.v0
        p = float(self.p.pressure.value)
        pt = PathPoint(self.step_index, self.arclength, p, vol, vol / self.v0,
                       self.p.energies(), its, n_p, n_v, self.tp, dv_ds, self.ds)
        if self.orbit:
            self._u2.set(0.0)
            for m, g in zip(self.mu, self.orbit):
                self._u2.axpy(m, g)
            pt.extra["orbit_force"] = self._u2.norm() / max(abs(p) * self.dV.norm(), 1e-300)
        return pt

    # -- corrector -----------------------------------------------------------
    def _correct(self, ds):
        """SNES solve from the predictor X_k + ds t_k with ⟨t_k, X − X_k⟩ = ds.

        Returns Newton iterations; raises SolverError (state restored to X_k)."""
        self._set_border(self.tw, self.tp)
        self.ds_target = ds
        X = self.layout.X
        self._u1.waxpy(ds, self.tw, self.w0)
        self.layout.join(self._u1, [self.p0 + ds * self.tp, *self.mu0], X)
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
        self._anchor_orbit()
        self._u1.set(0.0)
        self._tangent(self._u1, self.ps)
        sign = self.tp if by == "pressure" else self.dV.dot(self.tw)
        if sign * direction < 0:
            self.tw.scale(-1.0)
            self.tp = -self.tp
        self.last = self._point(its)
        return self.last

    def step(self, guard=True) -> PathPoint:
        """One predictor–corrector step with adaptive ds (cutback on failure).

        The step is taken back and halved, down to ``count_guard_ds``, when its negative count
        (under the control) changes by more than one: a single loss of stability changes it by
        one, so a larger change is a jump onto another branch, or a multiplet crossing that only
        an exactly symmetric problem makes simultaneous (then the step is taken once it is that
        short).  So it is when its secant leaves the tangent at either end by more than
        acos(``min_secant_cos``) = 26° (the corrector converged on a nearby branch), and when
        the control's level turns back across it (dp/ds, under volume control dV/ds, changes
        sign) while the count does not change: a fold of the control changes the count by one,
        so the step has passed a fold and the unstable stretch beyond it.  The runs that showed
        each case: docs/theory.md, "The path".  ``guard=False`` takes the first step as it comes
        (the first step along a branch left at a multiplet, whose count differs by design)."""
        snap = self._snapshot()
        index, before = self.step_index, self.last
        while True:
            pt = self._step_once()
            change = abs(pt.negative(self.control) - before.negative(self.control))
            turned = pt.extra.get("secant_cos", 1.0) < self.min_secant_cos
            turned_back = change == 0 and self.fold_indicator(before) * self.fold_indicator(pt) < 0
            if not guard or (change <= 1 and not turned and not turned_back) or pt.ds <= self.count_guard_ds:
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
        self.p0, self.mu0 = p, self.mu.copy()
        self._anchor_orbit()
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
                "arclength": self.arclength, "ds": self.ds, "mu": self.mu0}

    def _restore_snapshot(self, snap):
        snap["w"].copy(self.w0)
        snap["tw"].copy(self.tw)
        self.p0, self.tp, self.last, self.arclength, self.ds, self.mu0 = (
            snap[k] for k in ("p", "tp", "point", "arclength", "ds", "mu"))
        self._anchor_orbit()
        self._restore_last()
        self.p.assemble_dvolume(self.dV)

    def state_arrays(self) -> dict:
        """The continuation variables of the last point (this rank's owned part)."""
        return {"w": self.w0.getArray(readonly=True).copy(), "tw": self.tw.getArray(readonly=True).copy(),
                "scalars": np.array([self.p0, self.tp, self.ds, self.arclength, self.step_index]),
                "mu": np.array(self.mu0)}

    def restore(self, arrays: dict, point: PathPoint) -> None:
        self.w0.getArray()[:] = arrays["w"]
        self.tw.getArray()[:] = arrays["tw"]
        p0, tp, ds, arc, step = arrays["scalars"]
        self.p0, self.tp, self.ds, self.arclength, self.step_index = float(p0), float(tp), float(ds), float(arc), int(step)
        self.mu0 = np.array(arrays.get("mu", np.zeros(0)))
        if len(self.mu0) != len(self.orbit):
            raise ValueError(f"restore: the checkpoint holds {len(self.mu0)} phase-condition multipliers, the "
                             f"continuation {len(self.orbit)}: hold the same orbit before restoring")
        self._anchor_orbit()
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
        for o in (self.J, self.R, self.dV, self._u1, self._u2, self._z1, self.cw, self.tw, self.w0,
                  self.Fvec, *self._Z, *self.orbit):
            o.destroy()
