"""SLEPc eigenvalue solvers that know nothing of shells.

generalized_eigen(A, B, nev, target)
    A x = λ B x by shift-and-invert about ``target`` with a MUMPS LU of
    A - target·B.  Neither A nor B need be definite (the HHJ tangent is a
    saddle point, B = -dK/dp is indefinite and singular on the moment
    dofs), so the problem is posed as GNHEP (non-Hermitian generalised): a
    Hermitian type (GHEP) needs B positive semidefinite, and GHIEP (indefinite
    B) is less robust in SLEPc 3.18 than Krylov–Schur on the non-Hermitian
    form.  The eigenvalues of the symmetric pencil are real; any imaginary
    parts are returned so that a caller can check them.  Rows of constrained
    dofs must carry 1 on A's diagonal and 0 in B (dolfinx
    ``compat.assemble_matrix(..., bcs, diagonal=0.0)`` for B): they become infinite
    eigenvalues, i.e. θ = 1/(λ - target) = 0 after the shift-and-invert,
    and are never returned.  So do the dofs on which B vanishes (moments).

With ``symmetric=True`` (A and B symmetric) the shift-and-invert factorises
A - target·B by MUMPS LDLᵀ instead of LU and returns its inertia
(``shift_inertia`` = (negative, zero, positive) pivots, MUMPS INFOG(12), null
pivots by ICNTL(24)): by Sylvester's law it counts the eigenvalues on either
side of the shift when the caller knows the inertia at another shift.

Checks: fewer than ``nev`` converged pairs, or a pair whose backward error
‖Ax - λBx‖/((‖A‖ + |λ|‖B‖)‖x‖) exceeds ``max_backward_error``, raise
:class:`SolverError` (what converged, the tolerance, and what to change).

lowest_tangent_eigenvalues(K, nev, M=None)
    The eigenvalues of K nearest ``target`` (default 0): K x = μ M x, M a
    mass matrix (possibly singular, e.g. only on displacement dofs: then the
    eigenvalues are those of the Schur complement of K on them), or the
    standard problem if M is None.
"""
from __future__ import annotations

import itertools
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc
from slepc4py import SLEPc

from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import DEFAULT_LU, INDEFINITE_WORKSPACE_PERCENT, LinearSolver

_COUNTER = itertools.count()


@dataclass
class EigenResult:
    """Converged eigenpairs: ``values`` (real parts, sorted as asked), ``imag``,
    ``vectors`` (PETSc Vecs, real parts), ``residuals`` (relative, ||Ax-λBx||/(|λ|·||x||)),
    ``iterations``, ``nconv``, ``backward_errors``, ``shift_inertia`` ((neg, zero, pos) of
    A - target·B, only with ``symmetric=True``), ``edge_inertia`` ((s, (neg, zero, pos)) of
    A - s·B at the ``count_below`` shift s, else None)."""

    values: np.ndarray
    imag: np.ndarray
    vectors: list
    residuals: np.ndarray
    iterations: int
    nconv: int
    backward_errors: np.ndarray = None
    shift_inertia: tuple | None = None
    edge_inertia: tuple | None = None


def _lu_options(prefix, symmetric=False):
    """MUMPS LU (or LDLᵀ, ``symmetric``) for the shift-and-invert solves (options under
    ``prefix``st_).  Sets only the options not already in the database; returns their
    names (to delete them after)."""
    db = PETSc.Options()
    written = []
    options = {"st_ksp_type": "preonly", "st_pc_type": "cholesky" if symmetric else "lu",
               "st_pc_factor_mat_solver_type": "mumps",
               "st_mat_mumps_icntl_14": INDEFINITE_WORKSPACE_PERCENT,  # headroom for indefinite pivoting
               "st_mat_mumps_icntl_24": 1,   # null pivot detection
               }
    if symmetric:
        options["st_mat_mumps_icntl_13"] = 1  # the global inertia also under MPI (no ScaLAPACK root)
    for k, v in options.items():
        if not db.hasName(prefix + k):
            db[prefix + k] = v
            written.append(prefix + k)
    return written


#: option-name prefixes that belong to SLEPc (the rest are KSP/PC/Mat options)
SLEPC_OPTION_PREFIXES = ("eps_", "st_", "bv_", "ds_", "rg_")


@contextmanager
def eigen_options(prefix: str, options: dict | None):
    """Put command-line PETSc ``options`` into the database for the eigensolvers under
    ``prefix`` while the block runs (deleted after): SLEPc options (``eps_*``, ``st_*``,
    ...) as given, KSP/PC/Mat options as ``st_<name>`` (the shift-and-invert solves)."""
    db = PETSc.Options()
    written = []
    for key, value in (options or {}).items():
        name = prefix + (key if key.startswith(SLEPC_OPTION_PREFIXES) else "st_" + key)
        if not db.hasName(name):
            db[name] = value
            written.append(name)
    try:
        yield
    finally:
        for name in written:
            db.delValue(name)


def _below_first_rank(target: float, filter):
    """The ranking key of :func:`generalized_eigen`'s ``below_first``, for the λ that pass
    ``filter``: (0, target - λ) below the target, (1, λ - target) above it; (2, |λ - target|)
    for the rest."""
    def rank(lam):
        if filter is not None and not filter(lam):
            return (2, abs(lam - target))
        return (0, target - lam) if lam < target else (1, lam - target)
    return rank


def generalized_eigen(A, B, nev: int, target: float = 0.0, tol: float = 1e-10, ncv: int | None = None,
                      max_it: int = 500, problem_type: str = "gnhep", sort: str = "real",
                      filter=None, prefix: str | None = None, symmetric: bool = False,
                      max_backward_error: float = 1e-8, same_pattern: bool = False,
                      count_below=None, below_first=None, max_it_below: int | None = None,
                      factorised=None) -> EigenResult:
    """``nev`` eigenpairs of A x = λ B x nearest ``target`` (shift-and-invert, MUMPS).

    sort: "real" (ascending λ) or "distance" (ascending |λ - target|).
    filter: optional callable λ -> bool applied before sorting (e.g. λ > 0).
    ``prefix``: PETSc options prefix (``-<prefix>eps_...`` overrides apply).
    ``symmetric``: LDLᵀ shift-and-invert, returns the inertia of A - target·B.
    ``same_pattern``: B's nonzero pattern is A's (A - target·B is formed in place).
    ``count_below``: with ``symmetric``, a callable (the kept λ, ascending) -> s or None; for
    an s the shift-and-invert matrix is then refactored in place as A - s·B (numeric LDLᵀ
    only, the symbolic analysis kept) and its inertia returned as ``edge_inertia`` =
    (s, inertia): by Sylvester it counts the λ below s, i.e. whether any was missed.
    ``below_first``: with ``symmetric``, a callable (the inertia of A - target·B) -> n or
    None, n the eigenvalues it counts below the target. For n > 0 the solve then asks
    max(nev, n) pairs and ranks first the λ below the target that pass ``filter`` (nearest
    first), then those above it (nearest first): all n are asked, where the nearest-target
    ranking would take the levels just above the target instead of the farthest below it
    (whether all converged is the caller's count to compare); ``max_it_below`` then bounds
    the restarts instead of ``max_it``, unless ``-<prefix>eps_max_it`` is given (many levels
    below a shift far above them can converge slowly, and a caller may have a safer shift).
    ``factorised``: a KSP that holds a factorisation of A already (its operator A, MUMPS LDLᵀ
    with ``symmetric``), e.g. the one that solved for the base state; with target 0 the
    shift-and-invert solves with it instead of factorising A again (it takes the options prefix
    ``<prefix>st_``; MUMPS options for the eigen-solve no longer apply). SLEPc resets it when
    the solve ends, so it serves one solve.
    Raises SolverError when fewer than ``nev`` pairs converge (before ``filter``) or a
    backward error exceeds ``max_backward_error``.
    """
    comm = A.getComm()
    target = float(target)   # a NumPy scalar would make the ranking's comparisons NumPy booleans
    if factorised is not None:
        if target != 0.0:
            raise ValueError(f"generalized_eigen: a factorisation of A serves the shift 0 only, not {target:g}")
        kind = "cholesky" if symmetric else "lu"
        if factorised.getOperators()[0].handle != A.handle or factorised.getPC().getType() != kind:
            raise ValueError(f"generalized_eigen: 'factorised' must be a KSP whose operator is A, "
                             f"factorised by {kind} (symmetric={symmetric})")
    eps = SLEPc.EPS().create(comm)
    eps.setOperators(A, B)
    types = {"gnhep": SLEPc.EPS.ProblemType.GNHEP, "ghep": SLEPc.EPS.ProblemType.GHEP,
             "ghiep": SLEPc.EPS.ProblemType.GHIEP, "nhep": SLEPc.EPS.ProblemType.NHEP,
             "hep": SLEPc.EPS.ProblemType.HEP}
    ptype = problem_type if B is not None else {"gnhep": "nhep", "ghep": "hep"}.get(problem_type, problem_type)
    eps.setProblemType(types[ptype])
    eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
    eps.setTarget(target)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    eps.setDimensions(nev=nev, ncv=ncv if ncv else max(2 * nev + 10, nev + 20))
    eps.setTolerances(tol=tol, max_it=max_it)
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    st.setShift(target)
    if factorised is not None:
        st.setKSP(factorised)   # its operator is A = A - 0·B: STSetUp finds it factorised
    if same_pattern and B is not None:
        st.setMatStructure(PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
    prefix = prefix or f"fem_shells_eig{next(_COUNTER)}_"
    written = _lu_options(prefix, symmetric)
    inertia = None
    try:
        eps.setOptionsPrefix(prefix)
        eps.setFromOptions()
        eps.setUp()
        ksp = st.getKSP()
        if symmetric:
            inertia = tuple(int(v) for v in ksp.getPC().getFactorMatrix().getInertia())
        n_below = below_first(inertia) if below_first is not None and symmetric else None
        rank = None
        if n_below:
            nev = max(nev, n_below)
            rank = _below_first_rank(target, filter)
            # new dimensions and ranking keep the ST and its factorisation (no refactorisation);
            # a subspace the options made larger stays
            # (mpd given too: SLEPc 3.25 keeps the old one, which may no longer cover ncv)
            ncv_new = max(eps.getDimensions()[1], 2 * nev + 10, nev + 20)
            eps.setDimensions(nev=nev, ncv=ncv_new, mpd=ncv_new)
            eps.setWhichEigenpairs(SLEPc.EPS.Which.USER)
            eps.setEigenvalueComparison(lambda a, b, *_: (rank(a.real) > rank(b.real)) - (rank(a.real) < rank(b.real)))
            if max_it_below is not None and not PETSc.Options().hasName(prefix + "eps_max_it"):
                eps.setTolerances(tol=eps.getTolerances()[0], max_it=max_it_below)
        eps.solve()
        nconv = eps.getConverged()
        its = eps.getIterationNumber()
        if nconv < nev:
            raise SolverError(f"eigensolver: {nconv} of {nev} eigenpairs converged after {its} "
                              f"iterations (tol {tol:g}, ncv {eps.getDimensions()[1]}, shift {target:.6g}); "
                              f"raise -{prefix}eps_max_it or -{prefix}eps_ncv, or move the shift")
        vals, imag, vecs, index = [], [], [], []
        vr = A.createVecRight()
        vi = A.createVecRight()
        for i in range(nconv):
            lam = eps.getEigenpair(i, vr, vi)
            if filter is not None and not filter(lam.real):
                continue
            vals.append(lam.real)
            imag.append(lam.imag)
            vecs.append(vr.copy())
            index.append(i)
        vr.destroy(); vi.destroy()
        # keep the nev nearest the target (SLEPc may return more, e.g. the "infinite"
        # eigenvalues of constrained rows when the space is exhausted); errors only for those
        vals = np.asarray(vals)
        near = np.argsort(np.abs(vals - target), kind="stable")[:nev] if rank is None else \
            np.array(sorted(range(len(vals)), key=lambda i: rank(vals[i]))[:nev], dtype=int)
        for i in sorted(set(range(len(vecs))) - set(near.tolist())):
            vecs[i].destroy()
        vals, imag, vecs = vals[near], np.asarray(imag)[near], [vecs[i] for i in near]
        res = np.array([eps.computeError(index[i], SLEPc.EPS.ErrorType.RELATIVE) for i in near])
        bwd = np.array([eps.computeError(index[i], SLEPc.EPS.ErrorType.BACKWARD) for i in near])
        edge = None
        edge_shift = count_below(np.sort(vals)) if count_below is not None and symmetric and len(vals) \
            else None
        if edge_shift is not None:
            edge_shift = float(edge_shift)
            T = ksp.getOperators()[0]      # the ST's A - target·B, factorised
            copied = T.handle == A.handle  # shift 0: the ST factorised A itself, leave it be
            T = A.copy() if copied else T
            T.axpy(target - edge_shift, B, PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            ksp.setOperators(T)
            ksp.setUp()                    # numeric refactorisation (same pattern: no analysis)
            edge = (edge_shift, tuple(int(v) for v in ksp.getPC().getFactorMatrix().getInertia()))
            if copied:
                T.destroy()
    finally:
        eps.destroy()
        db = PETSc.Options()
        for name in written:   # only the defaults set above, not the caller's options
            db.delValue(name)
    bad = np.flatnonzero(bwd > max_backward_error)
    if bad.size:
        for v in vecs:
            v.destroy()
        raise SolverError(f"eigensolver: {bad.size} of {len(vals)} eigenpairs have a backward error above "
                          f"{max_backward_error:g} (worst {bwd.max():.2g} at λ = {vals[bad[0]]:.6g}); "
                          f"tighten -{prefix}eps_tol (now {tol:g})")
    key = vals if sort == "real" else np.abs(vals - target)
    order = np.argsort(key, kind="stable")
    return EigenResult(vals[order], imag[order], [vecs[i] for i in order],
                       res[order], its, nconv, bwd[order], inertia, edge)


def _dense(comm, rows: int, columns: int, array=None):
    """A PETSc dense matrix of ``rows`` local rows and ``columns`` columns (``array``: its
    local rows, copied)."""
    M = PETSc.Mat().createDense(((rows, PETSc.DECIDE), (PETSc.DECIDE, columns)), comm=comm,
                                array=None if array is None else np.asfortranarray(array))
    M.setUp()
    return M


def _orthonormal(W, comm):
    """W's columns orthonormalised (Cholesky QR, twice): (Q, R) with W = Q R; None when W is
    numerically rank-deficient (the space is exhausted)."""
    R = np.eye(W.shape[1])
    for _ in range(2):
        try:
            C = np.linalg.cholesky(comm.allreduce(W.T @ W)).T
        except np.linalg.LinAlgError:
            return None
        W = np.linalg.solve(C.T, W.T).T
        R = C @ R
    return W, R


def block_krylov_levels(factor, B, nev: int, block: int | None = None, max_steps: int = 12,
                        rtol: float = 2e-3, seed: int = 0):
    """Estimates of the ``nev`` eigenvalues λ > 0 of A x = λ B x nearest 0, cheaply, from a
    factorisation of A that exists already (``factor``: its MUMPS factor matrix, e.g. the LDLᵀ
    that solved for the base state): block Arnoldi on A⁻¹B with MUMPS multi-right-hand-side
    solves (a block of b columns costs far less than b single solves), blocks of ``block``
    columns (default nev + 1, at most 16: the basis holds up to ``max_steps`` blocks). The
    estimates are λ = 1/Re θ for the Ritz values θ of the block Hessenberg projection
    H = Vᵀ A⁻¹B V with Re θ > 0 and |Im θ| ≤ 0.05 Re θ (the λ are real; an unconverged
    near-degenerate pair comes out as θ ± iε). It stops when the lowest nev change by less
    than ``rtol`` (relative) from one block to the next, or after ``max_steps`` blocks.

    Returns (the estimates ascending, fewer than nev if the space holds fewer; right-hand sides
    solved). They are neither bounds nor proven: a caller who places a shift by them counts the
    levels below it by Sylvester's law."""
    comm = B.getComm()
    mpi = comm.tompi4py()
    rows = B.getLocalSize()[0]
    b = int(block or min(nev + 1, 16))
    rng = np.random.default_rng(seed + 7919 * mpi.rank)
    start = _orthonormal(rng.standard_normal((rows, b)), mpi)
    if start is None:
        return np.array([]), 0
    V = [start[0]]
    H = np.zeros(((max_steps + 1) * b, max_steps * b))
    previous, estimates, solved = None, np.array([]), 0
    for j in range(max_steps):
        X = _dense(comm, rows, b, V[j])
        BX = B.matMult(X)
        Y = _dense(comm, rows, b)
        factor.matSolve(BX, Y)
        W = Y.getDenseArray().copy()
        for M in (X, BX, Y):
            M.destroy()
        solved += b
        basis = np.hstack(V)
        for _ in range(2):            # block Gram-Schmidt, twice: the coefficients are H's column
            c = mpi.allreduce(basis.T @ W)
            W -= basis @ c
            H[:(j + 1) * b, j * b:(j + 1) * b] += c
        theta = np.linalg.eigvals(H[:(j + 1) * b, :(j + 1) * b])
        # the levels are real; an unconverged near-degenerate pair can come out as θ ± iε
        real = theta[(theta.real > 0) & (np.abs(theta.imag) <= 0.05 * theta.real)].real
        estimates = np.sort(1.0 / real)
        if previous is not None and len(estimates) >= nev and len(previous) >= nev and \
                np.max(np.abs(estimates[:nev] - previous[:nev]) / estimates[:nev]) < rtol:
            break
        previous = estimates
        nxt = _orthonormal(W, mpi)
        if nxt is None:
            break
        V.append(nxt[0])
        H[(j + 1) * b:(j + 2) * b, j * b:(j + 1) * b] = nxt[1]
    return estimates, solved


def lowest_tangent_eigenvalues(K, nev: int, M=None, target: float = 0.0, tol: float = 1e-10,
                               prefix: str | None = None) -> EigenResult:
    """The ``nev`` eigenvalues μ of K x = μ M x (or K x = μ x) nearest ``target``, by
    real part ascending.  With the constrained rows of K = identity rows and of M = 0
    the constraints are infinite and not returned."""
    return generalized_eigen(K, M, nev, target=target, tol=tol, sort="real", prefix=prefix,
                             problem_type="gnhep")


@contextmanager
def ldlt_factorisation(A, petsc_options=None, prefix: str | None = None):
    """A :class:`LinearSolver` of the symmetric (possibly indefinite) A by MUMPS LDLᵀ while the
    block runs, whatever ``petsc_options`` (dict, e.g. the run's MUMPS settings, put under
    ``prefix``) say about the KSP and PC types; destroyed after, and the options it wrote
    removed from the database."""
    prefix = prefix or f"fem_shells_ldlt{next(_COUNTER)}_"
    opts = {k: v for k, v in (petsc_options or {}).items() if not k.startswith(("ksp_type", "pc_type"))}
    opts = dict(DEFAULT_LU) | opts | {"pc_type": "cholesky"}
    db = PETSc.Options()
    written = [prefix + k for k in opts if not db.hasName(prefix + k)]   # removed again below
    ldlt = None
    try:
        ldlt = LinearSolver(A.getComm(), A, opts, prefix=prefix)
        yield ldlt
    finally:
        if ldlt is not None:
            ldlt.destroy()
        for name in written:
            db.delValue(name)


def inertia_and_solve(ldlt: LinearSolver, b, x) -> tuple:
    """Factorise (LDLᵀ, :func:`ldlt_factorisation`) and solve A x = b; return A's inertia
    (negative, zero, positive pivots: INFOG(12), INFOG(28) null pivots by ICNTL(24)).
    A failed solve, or a singular A (null pivots: a critical point), raises SolverError."""
    inertia = ldlt.inertia()
    if inertia[1] > 0:
        raise SolverError(f"LDLᵀ: the matrix is singular ({inertia[1]} null pivots); the state is a "
                          "critical point (fold or bifurcation), not a base state for linear buckling")
    ldlt.solve(b, x)
    return inertia


def ldlt_solve(A, b, x, petsc_options=None, prefix: str | None = None) -> tuple:
    """Solve A x = b (A symmetric, possibly indefinite) by MUMPS LDLᵀ and return A's inertia
    (:func:`inertia_and_solve`), the factorisation destroyed after."""
    with ldlt_factorisation(A, petsc_options, prefix) as ldlt:
        return inertia_and_solve(ldlt, b, x)
