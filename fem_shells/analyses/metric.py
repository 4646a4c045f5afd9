"""The conformal factor ω of the defected rest metric on a sphere mesh, and its measured deficits.

Physics and formulas: :mod:`fem_shells.physics.metric`. Two routes give ω as
a P2 Function on the mesh:

* ``"fem"``: the P2 Poisson problem Δ_S ω = 1/R² − Σ s_k ρ_a. Its constant
  null space is handled exactly: the load vector is made orthogonal to the
  constants (b ← b − (Σb/Σm) m, m_i = ∫ v_i dA, i.e. the discrete mean of the
  source is removed), one dof is fixed (the system is then regular and, the
  load being compatible, the fixed equation holds too), and the mean ∫ω dA is
  set afterwards by the constant c. Solved with LU (MUMPS).
* ``"closed_form"``: −Σ s_k G_a(1 − x̂·x̂_k) interpolated at the P2 nodes.

Then c: ∫ e^{2ω} dA = rest_area_ratio · 4πR² on the mesh.
"""
from __future__ import annotations

import math

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import ufl

from fem_shells import compat
from fem_shells.physics import metric
from fem_shells.solvers.linear import LinearSolver

METHODS = ("fem", "closed_form")


def _deficits(disclinations):
    return [float(d.angle_deficit) for d in disclinations]


def _positions(disclinations):
    return [np.asarray(d.position, float) for d in disclinations]


def scalar_space(mesh, degree: int | None = None):
    """Lagrange space of ω (degree: the mesh's geometry degree, at least 2 where possible)."""
    return compat.lagrange_space(mesh, degree or compat.geometry_degree(mesh))


def fem_omega(V, disclinations, core: float, radius: float, petsc_options=None,
              quadrature_degree: int = 6) -> dolfinx.fem.Function:
    """P2 Poisson solution of Δ_S ω = 1/R² − Σ s_k ρ_a with ∫ ω dA = 0.

    Each core's density is divided by its discrete mass ∫ρ_a dA on the mesh, so
    that the discrete source carries exactly s_k (the quadrature error of a core
    resolved by a fixed number of elements would otherwise not shrink with h).
    """
    comm = V.mesh.comm
    dx = ufl.Measure("dx", domain=V.mesh, metadata={"quadrature_degree": quadrature_degree})
    sites = _positions(disclinations)
    masses = [_integral(metric.ufl_core_density(V.mesh, x, core, radius) * dx, comm) for x in sites]
    deficits = [s / m for s, m in zip(_deficits(disclinations), masses)]
    a, L, m = metric.poisson_forms(V, sites, deficits, core, radius, quadrature_degree)
    b = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(L))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    mv = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(m))
    mv.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    b.axpy(-b.sum() / mv.sum(), mv)                      # compatible: Σ b_i = 0
    bc = dolfinx.fem.dirichletbc(PETSc.ScalarType(0.0), _global_dof_zero(V), V)
    A = dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(a), [bc])
    A.assemble()
    dolfinx.fem.petsc.set_bc(b, [bc])
    omega = dolfinx.fem.Function(V, name="omega")
    solver = LinearSolver(comm, A, petsc_options)
    try:
        solver.solve(b, compat.petsc_vec(omega))
    finally:
        solver.destroy()
        for obj in (A, b, mv):
            obj.destroy()
    omega.x.scatter_forward()
    area = _integral(1.0 * dx, comm)
    omega.x.array[:] -= _integral(omega * dx, comm) / area
    return omega


def _global_dof_zero(V) -> np.ndarray:
    """Local index of the dof with global index 0 on every rank that holds it, owned or ghost.

    A Dirichlet dof must be known to each rank whose cells touch it: a rank that
    holds it as a ghost but is not told adds its element entries to the row and
    column that the owner zeroed, and the fixed equation is then wrong."""
    imap = V.dofmap.index_map
    if imap.size_local and imap.local_range[0] == 0:
        return np.array([0], dtype=np.int32)
    ghost = np.flatnonzero(np.asarray(imap.ghosts) == 0)
    return (imap.size_local + ghost).astype(np.int32)


def closed_form_omega(V, disclinations, core: float, radius: float) -> dolfinx.fem.Function:
    """−Σ s_k G_a(1 − x̂·x̂_k) at the nodes of V (``core`` = 0: point sources)."""
    omega = dolfinx.fem.Function(V, name="omega")
    omega.interpolate(lambda x: metric.closed_form_omega(x.T, _positions(disclinations),
                                                         _deficits(disclinations), core, radius))
    return omega


def _integral(form, comm) -> float:
    return comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(form)), op=MPI.SUM)


def normalise_area(omega, radius: float, area_ratio: float = 1.0, quadrature_degree: int = 6) -> float:
    """Shift ω by c so that ∫ e^{2ω} dA = area_ratio · 4πR² on the mesh; return c."""
    dx = ufl.Measure("dx", domain=omega.function_space.mesh, metadata={"quadrature_degree": quadrature_degree})
    rest_area = _integral(ufl.exp(2 * omega) * dx, omega.function_space.mesh.comm)
    c = 0.5 * math.log(area_ratio * 4 * math.pi * radius**2 / rest_area)
    omega.x.array[:] += c
    return c


def rest_conformal_factor(mesh, disclinations, core: float, radius: float, method: str = "fem",
                          area_ratio: float = 1.0, petsc_options=None) -> dolfinx.fem.Function:
    """ω of the defected rest metric on ``mesh`` by ``method`` ("fem" or "closed_form"), with c set
    by the rest area ∫e^{2ω} dA = area_ratio · 4πR²."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    V = scalar_space(mesh)
    if method == "fem":
        omega = fem_omega(V, disclinations, core, radius, petsc_options)
    else:
        omega = closed_form_omega(V, disclinations, core, radius)
    normalise_area(omega, radius, area_ratio)
    return omega


def measured_deficits(omega, disclinations, core: float, radius: float, quadrature_degree: int = 8) -> list:
    """Angle deficit of each core read from ω by Gauss–Bonnet (``metric.deficit_form``),
    averaged over the discs of radius a … min(3a, gap − a) around it; None for a core whose
    nearest neighbour is closer than 2.1 a (no annulus between the cores)."""
    mesh = omega.function_space.mesh
    x = np.array(_positions(disclinations))
    x /= np.linalg.norm(x, axis=1)[:, None]
    form = metric.DeficitForm(omega, radius, quadrature_degree)
    out = []
    for k, site in enumerate(x):
        cos = np.delete(x @ site, k)
        gap = radius * float(np.arccos(np.clip(cos.max(), -1, 1))) if len(cos) else math.pi * radius
        radii = metric.gauss_bonnet_radii(core, gap)
        out.append(None if radii is None else mesh.comm.allreduce(form.value(site, *radii), op=MPI.SUM))
    return out
