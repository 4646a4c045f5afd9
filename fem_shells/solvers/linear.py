"""Linear solves on PETSc: KSP preonly + LU (MUMPS) by default, options from the command line."""
from __future__ import annotations

import itertools

from petsc4py import PETSc

from fem_shells.solvers.errors import SolverError

_COUNTER = itertools.count()


DEFAULT_LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}

#: MUMPS ICNTL(14), the workspace headroom in % over the analysis' estimate, for an indefinite
#: LDLᵀ: its 2×2 pivots can be delayed past the estimate (INFOG(1) = -9 at the default 20 %,
#: in 3 of 24 runs of a defected shell's tangent on 2 ranks)
INDEFINITE_WORKSPACE_PERCENT = 80


class LinearSolver:
    """KSP wrapper: defaults preonly + LU (MUMPS); ``petsc_options`` (dict) override
    them, and any option already in the PETSc database under ``prefix`` applies.

    Without ``prefix`` the options go under a fresh prefix and :meth:`destroy` deletes
    them from the database again; under a caller's ``prefix`` they are left there (the
    caller owns that prefix and may inspect them)."""

    def __init__(self, comm, A, petsc_options=None, prefix=None):
        self.prefix = prefix or f"fem_shells_newton{next(_COUNTER)}_"
        opts = dict(DEFAULT_LU)
        opts.update(petsc_options or {})
        db = PETSc.Options()
        self._set_options = []   # keys under a fresh prefix written here, deleted in destroy()
        for k, v in opts.items():
            name = f"{self.prefix}{k}"
            if not db.hasName(name):
                db[name] = v
                if prefix is None:
                    self._set_options.append(name)
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix(self.prefix)
        self.ksp.setOperators(A)
        self.ksp.setFromOptions()
        pc = self.ksp.getPC()
        if pc.getType() in ("lu", "cholesky") and pc.getFactorSolverType() == "mumps":
            # saddle-point (HHJ) systems are indefinite: allow delayed pivoting / null pivots
            pc.setFactorSetUpSolverType()
            F = pc.getFactorMatrix()
            F.setMumpsIcntl(24, 1)   # null pivot detection
            F.setMumpsCntl(3, 0.0)
            if pc.getType() == "cholesky":
                F.setMumpsIcntl(13, 1)   # the LDLᵀ's inertia in parallel needs the root node sequential
                if not db.hasName(f"{self.prefix}mat_mumps_icntl_14"):
                    F.setMumpsIcntl(14, INDEFINITE_WORKSPACE_PERCENT)

    def set_operator(self, A):
        self.ksp.setOperators(A)

    def solve(self, b, x):
        """x = A⁻¹ b; SolverError when the KSP fails or MUMPS met null pivots (singular A)."""
        self.ksp.solve(b, x)
        reason = self.ksp.getConvergedReason()
        if reason < 0:
            raise SolverError(f"linear solve failed (KSP reason {reason}{self._mumps_error()})")
        null_pivots = self.null_pivots()
        if null_pivots:
            raise SolverError(f"singular matrix: MUMPS found {null_pivots} null pivot(s) (INFOG(28), "
                              "null pivot detection ICNTL(24) = 1); the tangent has a zero mode "
                              "(a critical point, or an unpinned rigid mode)")
        return x

    def inertia(self):
        """(negative, zero, positive) of A from the last factorisation if it is a MUMPS LDLᵀ
        (``pc_type cholesky``; refactored here first if A changed), else None.

        Kept across refactorisations of one sparsity pattern, the LDLᵀ's symbolic analysis
        is done once: ``LinearSolver(comm, A, {"pc_type": "cholesky"})``, then after every
        reassembly ``set_operator(A); inertia()``; also in parallel (ICNTL(13) = 1)."""
        pc = self.ksp.getPC()
        if pc.getType() != "cholesky" or pc.getFactorSolverType() != "mumps":
            return None
        self.ksp.setUp()
        neg, zero, pos = pc.getFactorMatrix().getInertia()
        return int(neg), int(zero), int(pos)

    def _mumps_factor(self):
        """The MUMPS factor matrix of the last factorisation, or None for other solvers."""
        pc = self.ksp.getPC()
        if pc.getType() not in ("lu", "cholesky") or pc.getFactorSolverType() != "mumps":
            return None
        return pc.getFactorMatrix()

    def _mumps_error(self) -> str:
        """', MUMPS INFOG(1) = …, INFOG(2) = …' when the factorisation is MUMPS's, else ''
        (INFOG(1) < 0 names the failure: -9/-8 workspace, raise ICNTL(14); -10 singular)."""
        F = self._mumps_factor()
        return "" if F is None else f", MUMPS INFOG(1) = {F.getMumpsInfog(1)}, INFOG(2) = {F.getMumpsInfog(2)}"

    def null_pivots(self) -> int:
        """MUMPS INFOG(28) of the last factorisation: null pivots found (0 for other solvers)."""
        F = self._mumps_factor()
        return 0 if F is None else int(F.getMumpsInfog(28))

    def destroy(self):
        self.ksp.destroy()
        db = PETSc.Options()
        for name in self._set_options:
            db.delValue(name)
        self._set_options = []
