"""Linear buckling and tangent eigenvalues of a :class:`fem_shells.physics.shell.ShellModel`.

Linear buckling at an equilibrium (state w0, pressure p0) of the pressure-
controlled model R(w; p) = 0 (design.md §2.7):

    K = ∂R/∂w (w0, p0),   z = dw0/dp:  K z = -∂R/∂p = -V'(w0),
    dK/dp = K'(w0)[z] + ∂K/∂p = (d/dw K)[z] + V''(w0)         (UFL derivatives)
    (K + Δp dK/dp) x = 0  ⇔  K x = Δp B x,  B = -dK/dp,

the critical pressures p0 + Δp (Δp > 0).  K and dK/dp are the full mixed
(u, σ) HHJ matrices: K is a saddle point, B is indefinite with, in
general, u–σ blocks (the change of the curvature operator along z).  The
pins are identity rows of K and zero rows of B (infinite eigenvalues).
This is exactly the linearisation of :mod:`fem_shells.physics.theory`
(``buckling_pressure_l``) for the sphere.

Under volume control the perturbations keep the volume, gᵀx = 0 (g = dV/dw):
the pencil is bordered by g (``control="volume"``). Modes with l ≥ 2 have
∫w dA = 0 to first order, so their pressures are those of pressure control.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import ufl
from petsc4py import PETSc

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc

from fem_shells import compat
from fem_shells.analyses.modes import HarmonicProjector, group_multiplets
from fem_shells.solvers.buckling import generalized_eigen, lowest_tangent_eigenvalues

__all__ = ["BucklingResult", "linear_buckling", "tangent_eigenvalues"]


@dataclass
class BucklingResult:
    """levels: JSON-ready list sorted by pressure of {"pressure", "l", "l_fraction",
    "multiplicity"} (one entry per mode); mode_functions: the displacement of each
    mode (vector Function of the mesh's geometry degree, for XDMF); pressure0: p0;
    residuals, timings (s), dofs."""

    levels: list
    mode_functions: list
    pressure0: float
    residuals: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    dofs: int = 0
    raw_modes: list = field(default_factory=list)  # collapsed P2 displacements

    def multiplets(self):
        """[(mean pressure, l, multiplicity, mean l_fraction)], one per multiplet."""
        out, seen = [], set()
        for m in self.levels:
            key = m["group"]
            if key in seen:
                continue
            seen.add(key)
            g = [x for x in self.levels if x["group"] == key]
            out.append((float(np.mean([x["pressure"] for x in g])), g[0]["l"], len(g),
                        float(np.mean([x["l_fraction"] for x in g]))))
        return sorted(out)


def _dK_dp_central_difference(model, z, fd_strain):
    """-dK/dp by a central difference along the pre-buckling path (w0 + εz, p0 + ε)."""
    from mpi4py import MPI

    x0 = compat.petsc_vec(model.state).copy()
    p0 = float(model.pressure.value)
    zmax = model.comm.allreduce(float(np.max(np.abs(z.x.array))) if z.x.array.size else 0.0, op=MPI.MAX)
    eps = fd_strain * model.params.radius / max(zmax, 1e-300)
    mats = []
    for s in (+1.0, -1.0):
        x0.copy(compat.petsc_vec(model.state))
        compat.petsc_vec(model.state).axpy(s * eps, compat.petsc_vec(z))
        model.state.x.scatter_forward()
        model.pressure.value = p0 + s * eps
        mats.append(model.assemble_jacobian())
    x0.copy(compat.petsc_vec(model.state))
    model.state.x.scatter_forward()
    model.pressure.value = p0
    x0.destroy()
    Bm = mats[1]
    Bm.axpy(-1.0, mats[0], structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
    Bm.scale(1.0 / (2 * eps))   # = -(K+ - K-)/(2ε); pin rows: 1 - 1 = 0
    mats[0].destroy()
    return Bm


class _RigidRemover:
    """u <- u - (t + ω × x), its L2 projection on the rigid motions removed.

    The pins make each eigenvector the continuum mode plus the rigid motion
    that zeroes the pinned dofs (rigid motions are in the kernel of K and B),
    and a translation would show up as l = 1 normal content."""

    def __init__(self, mesh, V, dx):
        from mpi4py import MPI

        self.comm, self.MPI = mesh.comm, MPI
        x = ufl.SpatialCoordinate(mesh)
        self.u = dolfinx.fem.Function(V)
        f = dolfinx.fem.form
        red = self._red
        self.area = red(f(1.0 * dx))
        self.J = np.array([[red(f(((ufl.dot(x, x) if i == j else 0) - x[i] * x[j]) * dx)) for j in range(3)]
                           for i in range(3)])
        xc = ufl.cross(x, self.u)
        self.ft = [f(self.u[i] * dx) for i in range(3)]
        self.fm = [f(xc[i] * dx) for i in range(3)]
        self.X = V.tabulate_dof_coordinates()

    def _red(self, form):
        return self.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=self.MPI.SUM)

    def __call__(self, u):
        self.u.x.array[:] = u.x.array
        t = np.array([self._red(g) for g in self.ft]) / self.area
        om = np.linalg.solve(self.J, np.array([self._red(g) for g in self.fm]))
        a = u.x.array.reshape(-1, 3)
        a -= t[None, :] + np.cross(om[None, :], self.X[: len(a)])
        return t, om


def _require_equilibrium(model):
    """Linear buckling linearises about an equilibrium: refuse a state that is not one."""
    R = model.assemble_residual()
    g = model.assemble_dvolume()
    p0 = float(model.pressure.value)
    p_scale = max(abs(p0), model.params.critical_pressure or model.params.young / model.params.radius)
    residual, scale = R.norm(), g.norm() * p_scale
    R.destroy(); g.destroy()
    if residual > 1e-6 * scale:
        raise ValueError(f"linear_buckling: the state is not an equilibrium (|R| = {residual:.3g}, "
                         f"{residual / scale:.2g} of the pressure load at p = {p0:.6g}); solve the equilibrium "
                         "first (for rest_curvature 'flat' or H0 ≠ 1/R the rest state is not one)")


def _bordered_by_volume(K, B, g):
    """The pencil on volume-preserving perturbations: [[K, g], [gᵀ, 0]], [[B, 0], [0, 0]].

    g = dV/dw (pinned rows 0). The extra unknown (the multiplier, global index n,
    owned by the last rank) has a zero row in the second matrix, so it never
    yields a finite eigenvalue. Returns the two AIJ matrices of size n + 1.
    """
    comm = K.getComm()
    size, rank = comm.getSize(), comm.getRank()
    start = K.getOwnershipRange()[0]
    gloc = g.getArray(readonly=True)
    nz = np.flatnonzero(gloc)
    pieces = comm.tompi4py().gather((start + nz, gloc[nz]), root=size - 1)
    last_row = None
    if rank == size - 1:
        cols = np.concatenate([p[0] for p in pieces]).astype(PETSc.IntType)
        last_row = (cols, np.concatenate([p[1] for p in pieces]))
    return _augment(K, gloc, last_row), _augment(B, None, None)


def _augment(M, column, last_row):
    """M (n × n, AIJ) bordered by one row and column: ``column`` (local values of
    the new column, or None for zero) and ``last_row`` (global columns, values)."""
    comm = M.getComm()
    n = M.getSize()[0]
    owner = comm.getRank() == comm.getSize() - 1
    ai, aj, aa = M.getValuesCSR()
    rows = []
    for i in range(len(ai) - 1):
        cols, vals = aj[ai[i]:ai[i + 1]], aa[ai[i]:ai[i + 1]]
        if column is not None and column[i] != 0.0:
            cols, vals = np.append(cols, n), np.append(vals, column[i])
        rows.append((cols, vals))
    if owner:
        cols, vals = last_row if last_row is not None else (np.zeros(0, PETSc.IntType), np.zeros(0))
        if column is None:  # keep the diagonal entry in the pattern (value 0)
            cols, vals = np.append(cols, n), np.append(vals, 0.0)
        rows.append((cols, vals))
    indptr = np.concatenate([[0], np.cumsum([len(c) for c, _ in rows])]).astype(PETSc.IntType)
    indices = np.concatenate([c for c, _ in rows]).astype(PETSc.IntType)
    values = np.concatenate([v for _, v in rows]).astype(PETSc.ScalarType)
    nloc = len(rows)
    return PETSc.Mat().createAIJ([(nloc, n + 1), (nloc, n + 1)], csr=(indptr, indices, values), comm=comm)


def _restrict(v, K):
    """The first n entries of a bordered vector ``v``, in K's layout (``v`` is destroyed)."""
    x = K.createVecRight()
    x.array[:] = v.getArray(readonly=True)[: x.getLocalSize()]
    v.destroy()
    return x


def _displacement(model, vec, rigid):
    """The displacement part of a state vector, its rigid motion removed."""
    w = dolfinx.fem.Function(model.space)
    vec.copy(compat.petsc_vec(w))
    w.x.scatter_forward()
    u = w.sub(0).collapse() if model.has_bending else w
    rigid(u)
    return u


def _degenerate_clusters(values, rel_tol):
    """Index lists of values chained within rel_tol of each other (sorted order)."""
    order = np.argsort(values)
    clusters, current = [], [int(order[0])] if len(order) else []
    for a, b in zip(order[:-1], order[1:]):
        if abs(values[b] - values[a]) <= rel_tol * abs(values[a]):
            current.append(int(b))
        else:
            clusters.append(current)
            current = [int(b)]
    if current:
        clusters.append(current)
    return [c for c in clusters if len(c) > 1]


def _rotate_to_pure_l(cluster, vectors, dps, displacements, powers, K, B, proj, model, rigid):
    """Rotate the vectors of one degenerate cluster to definite l, in place (with their
    pressures, displacements and harmonic powers).

    With C the rows of harmonic coefficients of the cluster's modes, the
    generalised eigenvectors y of (C Λ Cᵀ) y = μ (C Cᵀ) y, Λ = diag l(l+1),
    combine the modes into ones of pure l (μ = l(l+1)) when the cluster spans
    whole multiplets; their pressures are the Rayleigh quotients yᵀKy / yᵀBy.
    """
    import scipy.linalg

    C = np.array([powers[i][1] for i in cluster])
    lam = np.concatenate([[l * (l + 1)] * (2 * l + 1) for l in range(proj.lmax + 1)])
    _, Y = scipy.linalg.eigh((C * lam) @ C.T, C @ C.T)
    X = [vectors[i] for i in cluster]
    KX, BX = [K.createVecLeft() for _ in X], [B.createVecLeft() for _ in X]
    for x, kx, bx in zip(X, KX, BX):
        K.mult(x, kx)
        B.mult(x, bx)
    Kr = np.array([[xi.dot(kx) for kx in KX] for xi in X])
    Br = np.array([[xi.dot(bx) for bx in BX] for xi in X])
    new = []
    for k in range(len(cluster)):
        y = Y[:, k]
        v = X[0].duplicate()
        v.set(0.0)
        v.maxpy(list(y), X)
        new.append((v, float(y @ Kr @ y) / float(y @ Br @ y)))
    for v in KX + BX:
        v.destroy()
    for i, (v, dp) in zip(cluster, new):
        vectors[i].destroy()
        vectors[i] = v
        dps[i] = dp
        displacements[i] = _displacement(model, v, rigid)
        powers[i] = proj.power(displacements[i])


def _output_function(mesh, u):
    """u (P2 vector) in a vector space of the geometry degree (XDMF writes those)."""
    deg = compat.geometry_degree(mesh)
    if compat.element_degree(u.function_space) == deg:
        return u
    V = compat.lagrange_space(mesh, deg, 3)
    out = dolfinx.fem.Function(V, name=u.name)
    out.interpolate(u)
    return out


def linear_buckling(model, nmodes: int = 10, target: float = 0.0, lmax: int | None = None,
                    multiplet_tol: float = 0.01, tol: float = 1e-10, petsc_options=None,
                    extra: int | None = None, fd_strain: float = 1e-5,
                    degeneracy_tol: float = 1e-3, control: str = "pressure") -> BucklingResult:
    """The lowest ``nmodes`` critical pressures (above p0) of ``model`` at its current state.

    The model's state must be an equilibrium at pressure p0 = model.pressure.value
    (for a stress-free rest sphere: the rest state, p0 = 0).  ``target`` is the
    shift of the shift-and-invert, as Δp (0: the smallest |Δp|).  Each mode
    is classified by its normal displacement (:class:`HarmonicProjector`,
    l ≤ lmax; default from γ).  Modes with dominant l ≤ 1 are not buckling
    (translation / membrane modes at p ~ Y/R) and are dropped.

    ``control = "volume"`` restricts the modes to volume-preserving perturbations
    (gᵀx = 0, g = dV/dw; bordered pencil), as at a volume-controlled state.

    Accidentally degenerate levels (pressures within ``degeneracy_tol``, e.g.
    l = 8 and 11 at γ = 10⁴, 1.4e-4 apart) come out of the eigensolver as
    arbitrary mixtures; such a cluster is rotated to the basis of pure l
    (eigenvectors of l(l+1) in the harmonic coefficients) and each rotated
    mode gets its Rayleigh quotient Δp = yᵀKy / yᵀBy.

    dK/dp = [K(w0 + εz, p0 + ε) - K(w0 - εz, p0 - ε)]/(2ε), a central difference
    of the compiled tangent along the path (error O(ε²); ε·max|z| = fd_strain·R;
    the exact UFL third derivative takes ffcx 0.5 minutes to compile).

    The last level is completed to its whole multiplet when the eigensolver
    found it: ``extra`` more eigenpairs are asked for (default 2·γ^{1/4} + 3,
    the size of a multiplet near l_c); a level still cut short reports the
    multiplicity it has, below 2l + 1.

    Raises ValueError when the state is not an equilibrium (|R| > 1e-6 |V'| p_scale).
    """
    from fem_shells.solvers.linear import LinearSolver

    t0 = time.perf_counter()
    timings = {}
    p0 = float(model.pressure.value)
    nmodes = int(nmodes)
    if nmodes <= 0:
        return BucklingResult([], [], p0)
    _require_equilibrium(model)
    z = dolfinx.fem.Function(model.space, name="dstate_dp")
    g = model.params.gamma
    if extra is None:
        extra = 2 * int(round(g ** 0.25)) + 3 if math.isfinite(g) else 4

    t = time.perf_counter()
    K = model.assemble_jacobian()
    rhs = model.assemble_dvolume()
    rhs.scale(-1.0)
    lin = LinearSolver(model.comm, K, petsc_options=petsc_options, prefix="fem_shells_buckling_path_")
    lin.solve(rhs, compat.petsc_vec(z))
    z.x.scatter_forward()
    lin.destroy()
    B = _dK_dp_central_difference(model, z, fd_strain)
    timings["assemble"] = time.perf_counter() - t

    t = time.perf_counter()
    if control == "volume":
        Ka, Ba = _bordered_by_volume(K, B, model.assemble_dvolume())
        res = generalized_eigen(Ka, Ba, nmodes + extra, target=target, tol=tol, filter=lambda lam: lam > 0,
                                prefix="fem_shells_buckling_")
        res.vectors = [_restrict(v, K) for v in res.vectors]
        Ka.destroy(); Ba.destroy()
    elif control == "pressure":
        res = generalized_eigen(K, B, nmodes + extra, target=target, tol=tol, filter=lambda lam: lam > 0,
                                prefix="fem_shells_buckling_")
    else:
        raise ValueError(f"control must be 'pressure' or 'volume', got {control!r}")
    timings["eigensolve"] = time.perf_counter() - t

    t = time.perf_counter()
    if lmax is None:
        g = model.params.gamma
        lmax = int(min(40, 3 * g**0.25 + 8)) if math.isfinite(g) else 20
    proj = HarmonicProjector(model.mesh, lmax)
    rigid = _RigidRemover(model.mesh, model.u_space[1], model.dx)
    vectors = list(res.vectors)
    dps = [float(lam) for lam in res.values]
    rs = [float(r) for r in res.residuals]
    displacements = [_displacement(model, v, rigid) for v in vectors]
    powers = [proj.power(u) for u in displacements]  # (fraction per l, coefficients, norm²)
    for cluster in _degenerate_clusters(dps, degeneracy_tol):
        if len({int(np.argmax(powers[i][0])) for i in cluster}) > 1:
            _rotate_to_pure_l(cluster, vectors, dps, displacements, powers, K, B, proj, model, rigid)
    modes, ls, fr, ps, kept_rs = [], [], [], [], []
    for u, (fractions, _, _), dp, r in zip(displacements, powers, dps, rs):
        l = int(np.argmax(fractions))
        f = float(fractions[l])
        if l <= 1:
            continue
        nrm = math.sqrt(model.comm.allreduce(float(np.sum(u.x.array[:u.function_space.dofmap.index_map.size_local * 3] ** 2))))
        u.x.array[:] /= nrm if nrm > 0 else 1.0
        modes.append(u); ls.append(l); fr.append(f); ps.append(p0 + dp); kept_rs.append(r)
    for v in vectors:
        v.destroy()
    K.destroy(); B.destroy(); rhs.destroy()
    order = np.argsort(ps, kind="stable")
    keep = min(nmodes, len(order))
    while keep < len(order) and ls[order[keep]] == ls[order[keep - 1]] and \
            abs(ps[order[keep]] - ps[order[keep - 1]]) <= multiplet_tol * abs(ps[order[keep - 1]]):
        keep += 1  # complete the last multiplet
    order = order[:keep]
    ps = [ps[i] for i in order]; ls = [ls[i] for i in order]; fr = [fr[i] for i in order]
    modes = [modes[i] for i in order]; rs = [kept_rs[i] for i in order]
    groups = group_multiplets(ps, ls, multiplet_tol)
    levels = [None] * len(ps)
    for gi, g in enumerate(groups):
        for i in g:
            levels[i] = {"pressure": ps[i], "l": ls[i], "l_fraction": fr[i], "multiplicity": len(g),
                         "group": gi}
    outs = []
    for i, u in enumerate(modes):
        u.name = f"mode_{i}"
        outs.append(_output_function(model.mesh, u))
    timings["classify"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    dofs = model.space.dofmap.index_map.size_global * model.space.dofmap.index_map_bs
    return BucklingResult(levels, outs, p0, rs, timings, dofs, modes)


def displacement_mass_matrix(model):
    """Mass matrix of the displacement dofs only (zero on σ and on the pins)."""
    if model.has_bending:
        u, _ = ufl.split(ufl.TrialFunction(model.space))
        v, _ = ufl.split(ufl.TestFunction(model.space))
    else:
        u, v = ufl.TrialFunction(model.space), ufl.TestFunction(model.space)
    M = dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(ufl.inner(u, v) * model.dx), model.bcs,
                                          diagonal=0.0)
    M.assemble()
    return M


def tangent_eigenvalues(model, nev: int = 6, target: float = 0.0, tol: float = 1e-10):
    """The ``nev`` eigenvalues μ nearest ``target`` of K x = μ M_u x at the current state
    (K the mixed tangent, M_u the displacement mass matrix: the eigenvalues of the
    condensed displacement Hessian; the σ dofs and pins are infinite).  Negative μ mean
    instability.  Returns (values ascending, EigenResult)."""
    K = model.assemble_jacobian()
    M = displacement_mass_matrix(model)
    res = lowest_tangent_eigenvalues(K, nev, M, target=target, tol=tol)
    K.destroy(); M.destroy()
    return res.values, res
