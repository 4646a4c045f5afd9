"""The bordered algebra of the arc-length continuation: solves with the extended Jacobian
of X = (w, p, μ) and the inertia of the tangent J.

The extended Jacobian is

    [[J,    dV,  G],
     [c_wᵀ, c_p, 0],
     [Gᵀ,   0,   0]]

with G = (g_1 … g_k) the phase conditions' vectors (k = 0 unless an orbit is held,
:meth:`~fem_shells.solvers.continuation.ArcLengthContinuation.hold_orbit`; μ their
multipliers).  The extended vector X (:class:`Layout`) holds each rank's owned w dofs,
then the 1 + k scalars (p, μ) on the last rank.  The SNES of
:mod:`fem_shells.solvers.continuation` sees the extended Jacobian as a MatPython
(:class:`BorderedJacobian`) and its preconditioner as a PCPython (:class:`BorderingPC`,
KSP preonly, so Newton's step is exact), which eliminates the border with one
factorisation of J (MUMPS LDLᵀ of the symmetric tangent by default, LU with
``petsc_options={"pc_type": "lu"}``): the solves J z = r_w and J Z = B with
B = (dV, G), then the (1 + k)-square Schur system S y = r_e − Cᵀz, S = D − CᵀZ
(C = (c_w, G), D = diag(c_p, 0 …)), and dw = z − Z y.  Where J is singular (MUMPS reports
a null pivot, or S is degenerate relative to its terms) it factors the assembled
augmented matrix by LU instead.

Stability at a converged point: the inertia of J from a MUMPS LDLᵀ (INFOG(12) negative
pivots): the very factor that solved for the tangent at that point, so a point costs one
factorisation more than its corrector (with LU, a separate LDLᵀ of the same J: two more).
Pressure control: n_p = neg(J) − saddle_negatives.  Volume control (Π restricted to
dV·δw = 0): by Haynsworth, inertia([[J, g], [gᵀ, 0]]) = inertia(J) + inertia(−gᵀJ⁻¹g), and
the bordered matrix has inertia(J|g⊥) + (1, 1), so n_V = n_p − [gᵀ J⁻¹ g < 0].  The same
with the k phase conditions: J restricted to G⊥ has neg(J) − neg(GᵀJ⁻¹G) negative
directions, and J restricted to (G, dV)⊥ neg(J) − neg([G, dV]ᵀJ⁻¹[G, dV]).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import LinearSolver


class Layout:
    """The extended vector X = (w, e): each rank's owned w dofs, then the ``extras`` scalars
    e = (p, μ_1 … μ_k) on the last rank."""

    def __init__(self, w_template: PETSc.Vec, comm, extras: int = 1):
        self.comm = comm
        self.n = w_template.getLocalSize()
        self.extras = int(extras)
        self.last = comm.rank == comm.size - 1
        self.X = PETSc.Vec().createMPI((self.n + (self.extras if self.last else 0), PETSc.DECIDE), comm=comm)

    def split(self, X, w: PETSc.Vec) -> np.ndarray:
        """Copy the w part of X into ``w``; return the extras e (on every rank)."""
        a = X.getArray(readonly=True)
        w.getArray()[:] = a[:self.n]
        e = a[self.n:].copy() if self.last else None
        return self.comm.bcast(e, root=self.comm.size - 1)

    def join(self, w: PETSc.Vec, extras, X) -> None:
        a = X.getArray()
        a[:self.n] = w.getArray(readonly=True)
        if self.last:
            a[self.n:] = extras


class BorderedJacobian:
    """MatPython context: y = [J xw + dV xp + G xμ; c_w·xw + c_p xp; Gᵀxw]."""

    def __init__(self, cont):
        self.c = cont

    def mult(self, mat, x, y):
        c = self.c
        xe = c.layout.split(x, c._u1)
        c.J.mult(c._u1, c._u2)
        for coefficient, col in zip(xe, c._border_columns()):
            c._u2.axpy(coefficient, col)
        rows = [c.cw.dot(c._u1) + c.cp * xe[0], *(g.dot(c._u1) for g in c.orbit)]
        c.layout.join(c._u2, rows, y)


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

    def _border_columns(self):
        """B = (dV, g_1 … g_k): the columns of the extended Jacobian beside J."""
        return [self.dV, *self.orbit]

    def _schur(self, Z):
        """S = D − CᵀZ, (1 + k)-square, and the size of its terms |D| + |CᵀZ|: S is degenerate
        when its smallest singular value, scaled by the diagonal of the sizes, is below 1e-10
        (for k = 0: |c_p − c_w·z| ≤ 1e-10 (|c_p| + |c_w·z|))."""
        rows = [self.cw, *self.orbit]
        CZ = np.array([[row.dot(z) for z in Z] for row in rows])
        D = np.zeros_like(CZ)
        D[0, 0] = self.cp
        return D - CZ, np.abs(D) + np.abs(CZ)

    def _solve_bordered(self, x, y):
        """y = (extended Jacobian)⁻¹ x, by bordering a factorisation of J."""
        re = self.layout.split(x, self._u1)
        if self.augmented != "always":
            try:
                self._factor()
                self.lin.solve(self._u1, self._z1)
                nulls = self._null_pivots()
                Z = self._border_solves()
                S, size = self._schur(Z)
                d = np.sqrt(np.maximum(np.diag(size), 1e-300))
                degenerate = np.linalg.svd(S / np.outer(d, d), compute_uv=False)[-1] <= 1e-10
                if self.augmented == "never" or not (nulls or degenerate):
                    rows = [self.cw, *self.orbit]
                    e = np.linalg.solve(S, re - np.array([row.dot(self._z1) for row in rows]))
                    for coefficient, z in zip(e, Z):
                        self._z1.axpy(-coefficient, z)
                    self.layout.join(self._z1, e, y)
                    return
            except SolverError:
                if self.augmented == "never":
                    raise
        self._solve_augmented(x, y)

    def _border_solves(self):
        """Z = J⁻¹B with J's current factorisation (Vecs kept from call to call)."""
        cols = self._border_columns()
        while len(self._Z) < len(cols):
            self._Z.append(self.dV.duplicate())
        for col, z in zip(cols, self._Z):
            self.lin.solve(col, z)
        return self._Z[:len(cols)]

    def _assemble_augmented(self):
        """The (N + 1 + k)² AIJ matrix of the extended Jacobian in the layout of X (J's rows copied)."""
        comm = self.comm
        N = self.J.getSize()[0]
        ne = self.layout.extras
        r0, r1 = self.J.getOwnershipRange()
        last = self.layout.last
        nloc = r1 - r0 + (ne if last else 0)
        c0, c1 = r0, r1 + (ne if last else 0)       # owned columns of X
        rows = [self.J.getRow(i) for i in range(r0, r1)]
        d_nnz, o_nnz = [], []
        for cols, _ in rows:
            inside = int(np.count_nonzero((cols >= c0) & (cols < c1)))
            d_nnz.append(inside + (ne if last else 0))
            o_nnz.append(len(cols) - inside + (0 if last else ne))
        if last:
            d_nnz += [nloc] * ne
            o_nnz += [N + ne - nloc] * ne
        A = PETSc.Mat().createAIJ(((nloc, N + ne), (nloc, N + ne)), nnz=(d_nnz, o_nnz), comm=comm)
        border = np.column_stack([col.getArray(readonly=True) for col in self._border_columns()])
        extra_cols = np.arange(N, N + ne, dtype=PETSc.IntType)
        for k, (cols, vals) in enumerate(rows):
            i = r0 + k
            A.setValues([i], cols, vals)
            A.setValues([i], extra_cols, border[k])
        gathered = [np.concatenate(comm.allgather(v.getArray(readonly=True).copy())) for v in (self.cw, *self.orbit)]
        if last:
            everything = np.arange(N, dtype=PETSc.IntType)
            for j, row in enumerate(gathered):
                A.setValues([N + j], everything, row)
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
