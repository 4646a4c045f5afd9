"""The bordered algebra of the arc-length continuation: solves with the extended Jacobian
[[J, dV], [c_wᵀ, c_p]] of (w, p) and the inertia of the tangent J.

The extended vector X = (w, p) (:class:`Layout`) holds each rank's owned w dofs, then p on
the last rank.  The SNES of :mod:`fem_shells.solvers.continuation` sees the extended
Jacobian as a MatPython (:class:`BorderedJacobian`) and its preconditioner as a PCPython
(:class:`BorderingPC`, KSP preonly, so Newton's step is exact), which eliminates the border
with one factorisation of J (MUMPS LDLᵀ of the symmetric tangent by default, LU with
``petsc_options={"pc_type": "lu"}``): two solves J z1 = r_w, J z2 = dV, then
dp = (r_p − c_w·z1)/(c_p − c_w·z2), dw = z1 − dp z2.  Where J is singular (MUMPS reports a
null pivot, or the Schur scalar c_p − c_w·z2 vanishes relative to its terms) it factors the
assembled augmented (N+1)² matrix by LU instead.

Stability at a converged point: the inertia of J from a MUMPS LDLᵀ (INFOG(12) negative
pivots): the very factor that solved for the tangent at that point, so a point costs one
factorisation more than its corrector (with LU, a separate LDLᵀ of the same J: two more).
Pressure control: n_p = neg(J) − saddle_negatives.  Volume control (Π restricted to
dV·δw = 0): by Haynsworth, inertia([[J, g], [gᵀ, 0]]) = inertia(J) + inertia(−gᵀJ⁻¹g), and
the bordered matrix has inertia(J|g⊥) + (1, 1), so n_V = n_p − [gᵀ J⁻¹ g < 0].
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import LinearSolver


class Layout:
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


class BorderedJacobian:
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


class BorderingPC:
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


class BorderedAlgebra:
    """The bordered solves and the inertia of :class:`~fem_shells.solvers.continuation.ArcLengthContinuation`
    (a base class: it works on the continuation's J, dV, arc row c_w, c_p, layout and solvers)."""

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

    def _inertia(self, assemble=True):
        """(neg, zero, pos) of J by MUMPS LDLᵀ at the current state.

        The LDLᵀ solver is kept from point to point: J's sparsity pattern never changes,
        so PETSc refactors numerically and MUMPS's symbolic analysis (the ordering; its cost:
        docs/benchmarks.md) is done once.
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
