"""Nonlinear Kirchhoff–Love (Koiter) shell on a reference sphere: UFL form factories.

Physics and conventions: see ``docs/theory.md``.  Summary:

* reference surface S = the mesh (tdim 2, gdim 3, P1 or P2 geometry), unit
  cell normal N (outward), P = I - N⊗N;
* unknowns: displacement u in [P2]^3, and (Koiter bending) the moment tensor
  sigma in HHJ degree 1 (Hellan–Herrmann–Johnson, Neunteufel & Schöberl 2019);
* deformed position phi = x_h + u, x_h the interpolated reference coordinates,
  F = grad(phi) (= P + grad u), C = F^T F;
* stretching: eps = (e^{-2 omega} C - P)/2,
  W_s = Y/(2(1-nu^2)) [(1-nu) tr(eps^2) + nu tr(eps)^2], U_s = int W_s e^{2 omega} dA;
* bending (mixed, saddle point in sigma):
  L_b(u, sigma) = <Hess_nu(phi) - bbar, sigma> - 1/2 int sigma : A^{-1} sigma dA,
  with the distributional Hessian <Hess_nu phi, sigma> = sum_T int_T sigma:P(nu.grad grad phi)P dA
  - sum_T int_{dT} ({nu}.F mu_hat) sigma_{mu_hat mu_hat} ds; max over sigma gives
  U_b = int (kappa/2) e^{-2 omega}[(1-nu)|b-bbar|^2 + nu tr(b-bbar)^2] dA;
* load: Pi = U_s + L_b + p V, p > 0 compresses; V = 1/3 int phi . (a1 x a2) dxi.

Each energy term is a small factory taking a :class:`Kinematics`; the
:class:`ShellModel` composes the terms the parameters ask for.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc

from fem_shells import compat
from fem_shells.physics.parameters import ShellParameters  # noqa: F401 (re-export)

compat.patch_ffcx_hessian()
compat.patch_ufl_mixed_hessian()

#: Default quadrature degree (see docs/theory.md, "Quadrature").
DEFAULT_QUADRATURE_DEGREE = 4


# ---------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------
# (defined in physics/parameters.py, dolfinx-free; re-exported here)


# ---------------------------------------------------------------------------
# kinematics and form factories
# ---------------------------------------------------------------------------
def _normalize(v):
    return v / ufl.sqrt(ufl.dot(v, v))


@dataclass
class Kinematics:
    """Reference and deformed geometry of one state (UFL expressions)."""

    mesh: dolfinx.mesh.Mesh
    x_ref: dolfinx.fem.Function     # interpolated reference coordinates (vector P2)
    u: ufl.core.expr.Expr           # displacement

    @property
    def phi(self):
        return self.x_ref + self.u

    def reference_tangents(self, r=None):
        J = ufl.Jacobian(self.mesh)
        if r is not None:
            J = J(r)
        return ufl.as_vector([J[i, 0] for i in range(3)]), ufl.as_vector([J[i, 1] for i in range(3)])

    def N(self, r=None):
        """Unit reference cell normal (t1 x t2 normalised; = ufl.CellNormal in ffcx 0.5)."""
        t1, t2 = self.reference_tangents(r)
        return _normalize(ufl.cross(t1, t2))

    def P(self, r=None):
        N = self.N(r)
        return ufl.Identity(3) - ufl.outer(N, N)

    def F(self, r=None):
        """Surface deformation gradient grad(phi) = P + grad(u) (3x3, F N = 0)."""
        F = ufl.grad(self.phi)
        return F(r) if r is not None else F

    def C(self):
        F = self.F()
        return F.T * F

    def deformed_tangents(self, r=None):
        t1, t2 = self.reference_tangents(r)
        F = self.F(r)
        return F * t1, F * t2

    def area_normal(self, r=None):
        """Deformed normal times deformed/reference area ratio (cof(F + N⊗N) N)."""
        t1, t2 = self.reference_tangents(r)
        a1, a2 = self.deformed_tangents(r)
        return ufl.cross(a1, a2) / ufl.sqrt(ufl.dot(ufl.cross(t1, t2), ufl.cross(t1, t2)))

    def nu(self, r=None):
        """Unit deformed normal."""
        a1, a2 = self.deformed_tangents(r)
        return _normalize(ufl.cross(a1, a2))


def stretching_energy(kin: Kinematics, young, poisson, omega, dx):
    """U_s = int W_s(eps) e^{2 omega} dA, eps = (e^{-2 omega} C - P)/2."""
    P = kin.P()
    eps = 0.5 * (ufl.exp(-2 * omega) * kin.C() - P)
    tr = ufl.tr(eps)
    W = young / (2 * (1 - poisson**2)) * ((1 - poisson) * ufl.inner(eps, eps) + poisson * tr**2)
    return W * ufl.exp(2 * omega) * dx


def volume(kin: Kinematics, dx):
    """V = 1/3 int phi . cof(F + N⊗N) N dA (exact for a closed continuous surface)."""
    return ufl.dot(kin.phi, kin.area_normal()) / 3.0 * dx


def _cell_hessian(kin: Kinematics, phi, normal):
    P = kin.P()
    return P * ufl.dot(normal, ufl.grad(ufl.grad(phi))) * P


def hessian_pairing(kin: Kinematics, sigma, dx, dS, deformed=True, weight=None):
    """<Hess_n(phi), sigma>: distributional Hessian of phi contracted with the normal.

    Cell part: int_T sigma : P (n . grad grad phi) P dA.
    Edge part: - sum over the two sides s of int_E ({n} . F_s mu_s) sigma_s(mu_s, mu_s) ds,
    with mu_s = FacetNormal (the reference conormal of side s), F_s mu_s the
    derivative of phi along it, and {n} the normalised average of the two
    sides' unit normals.  deformed=True: phi = x_ref + u, n = nu (deformed);
    False: phi = x_ref, n = N (the reference surface's discrete curvature).
    weight: optional scalar field multiplying the integrand (its average on the edges).
    """
    if deformed:
        phi, normal = kin.phi, kin.nu
        Fs = kin.F
    else:
        phi, normal = kin.x_ref, kin.N
        Fs = lambda r: ufl.grad(kin.x_ref)(r)  # noqa: E731
    cell = ufl.inner(sigma, _cell_hessian(kin, phi, normal()))
    mu = ufl.FacetNormal(kin.mesh)
    avg = _normalize(normal("+") + normal("-"))
    edge = 0
    for r in ("+", "-"):
        edge += ufl.dot(avg, Fs(r) * mu(r)) * ufl.dot(mu(r), sigma(r) * mu(r))
    if weight is None:
        return cell * dx - edge * dS
    return weight * cell * dx - ufl.avg(weight) * edge * dS


def bending_compliance(kin: Kinematics, sigma, kappa, poisson, omega, dx):
    """1/2 int sigma : A^{-1} sigma dA, A^{-1} s = e^{2 omega}/(kappa (1-nu)) (s - nu/(1+nu) tr(s) P)."""
    P = kin.P()
    Ainv = ufl.exp(2 * omega) / (kappa * (1 - poisson)) * (sigma - poisson / (1 + poisson) * ufl.tr(sigma) * P)
    return 0.5 * ufl.inner(sigma, Ainv) * dx


def koiter_hhj_lagrangian(kin: Kinematics, sigma, kappa, poisson, omega, curvature_factor, dx, dS):
    """L_b(u, sigma) = <Hess_nu(phi) - bbar, sigma> - 1/2 int sigma : A^{-1} sigma.

    bbar = c e^{2 omega} x (discrete curvature of the reference surface, same
    operator on phi = x_ref, n = N); c = H0 R ('sphere') or 0 ('flat').
    """
    L = hessian_pairing(kin, sigma, dx, dS, deformed=True)
    if not (isinstance(curvature_factor, (int, float)) and curvature_factor == 0.0):
        L -= curvature_factor * hessian_pairing(kin, sigma, dx, dS, deformed=False,
                                                weight=ufl.exp(2 * omega))
    return L - bending_compliance(kin, sigma, kappa, poisson, omega, dx)


def _current_metric_inverse(kin: Kinematics):
    """C⁺ = (C + N⊗N)⁻¹ − N⊗N: the inverse of the current metric C = FᵀF on the reference
    tangent plane (zero along N)."""
    N = kin.N()
    return ufl.inv(kin.C() + ufl.outer(N, N)) - ufl.outer(N, N)


def _area_ratio(kin: Kinematics):
    """J = dA_φ/dA, the current over the reference area element."""
    n = kin.area_normal()
    return ufl.sqrt(ufl.dot(n, n))


def helfrich_lagrangian(kin: Kinematics, s, kappa, curvature_factor, radius, dx, dS):
    """L_H(u, s) = <2H, s> − ∫ (2H̄ s + s²/κ_E) dA_φ, κ_E = 2κ: the paper's (and Surface
    Evolver's) bending energy in mixed form, on the current surface φ.

    Maximising over the scalar s (continuous P2) gives s = κ_E (H − H̄) and
    U_H = κ_E ∫ (H − H̄)² dA_φ, H = tr_a(b)/2 the mean curvature, no Gaussian-curvature term.
    <2H, s> is
    :func:`hessian_pairing` with σ = s J C⁺ (J = dA_φ/dA, C⁺ the inverse current metric): in a
    cell σ : Hess_ν φ = s J tr(C⁺ b) = 2H s J, and on an edge each side contributes
    s sin θ_s dℓ_φ, θ_s the angle of the side to the averaged normal (docs/theory.md,
    "Helfrich bending").  With the outward normal a sphere of radius r has 2H = −2/r, so the
    rest value is H̄ = −c/R (c = H0 R, 0 for a flat rest).  With H̄ = 0 the energy is unchanged
    by a uniform scaling of φ.
    """
    J = _area_ratio(kin)
    L = hessian_pairing(kin, s * J * _current_metric_inverse(kin), dx, dS, deformed=True)
    hbar = -curvature_factor / radius
    return L - (2 * hbar * s + s * s / (2 * kappa)) * J * dx


def helfrich_energy(kin: Kinematics, s, kappa, dx):
    """∫ s²/κ_E dA_φ: the Helfrich energy at s-stationarity (s = κ_E (H − H̄))."""
    return s * s / (2 * kappa) * _area_ratio(kin) * dx


# ---------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------
PIN_CHOICES = {
    # 3-2-1 point pins: (target direction, components fixed)
    "z": (((0, 0, 1), (0, 1, 2)), ((0, 0, -1), (0, 1)), ((1, 0, 0), (1,))),
    "x": (((1, 0, 0), (0, 1, 2)), ((-1, 0, 0), (1, 2)), ((0, 1, 0), (2,))),
}


def _nearest_vertex(mesh, direction, radius):
    """Global mesh node nearest to radius * direction (identical on all ranks)."""
    target = radius * np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    x = mesh.geometry.x
    nloc = mesh.geometry.index_map().size_local if hasattr(mesh.geometry, "index_map") else len(x)
    x = x[:nloc]
    if len(x):
        d = np.linalg.norm(x - target, axis=1)
        i = int(np.argmin(d))
        best = (float(d[i]), tuple(x[i]))
    else:
        best = (math.inf, (0.0, 0.0, 0.0))
    allbest = mesh.comm.allgather(best)
    return np.array(min(allbest)[1])


#: a pin finds the dofs within PIN_TOLERANCE × (shortest mesh edge) of its node
PIN_TOLERANCE = 1e-6


def min_edge_length(mesh) -> float:
    """Shortest vertex-to-vertex edge of the mesh's cells (all ranks)."""
    cells = compat.geometry_dofmap(mesh)[:, :3]
    x = mesh.geometry.x
    local = min((float(np.linalg.norm(x[cells[:, i]] - x[cells[:, j]], axis=1).min())
                 for i, j in ((0, 1), (1, 2), (2, 0))), default=math.inf) if len(cells) else math.inf
    return mesh.comm.allreduce(local, op=MPI.MIN)


def pin_dofs(space, sub, point, tol, what):
    """The dof of ``sub`` (a scalar subspace of ``space``) at ``point``: exactly one over all
    ranks, found within ``tol``, else ValueError naming the pin (a missing pin leaves a
    rigid mode free, two would constrain a node twice)."""
    dofs = compat.locate_point_dofs(sub, sub.collapse()[0], point, tol=tol)
    owned = space.dofmap.index_map.size_local * space.dofmap.index_map_bs
    found = space.mesh.comm.allreduce(int(np.count_nonzero(dofs < owned)), op=MPI.SUM)
    if found != 1:
        raise ValueError(f"{what}: found {found} dofs within {tol:.3g} of {np.asarray(point).tolist()} "
                         "(exactly one expected); the mesh has no node there or duplicate nodes")
    return dofs


class ShellModel:
    """Nonlinear Koiter shell on a sphere mesh (pressure or volume load).

    ShellModel(mesh, params, omega=None, quadrature_degree=None, pins="z", extra_terms=None,
               element_degree=2)

    omega: conformal factor of the rest metric (dolfinx Function or Constant; None = 0);
    quadrature_degree: default DEFAULT_QUADRATURE_DEGREE; pins: "z" or "x" (two 3-2-1
    pin sets, see PIN_CHOICES); extra_terms: dict name -> callable(model) -> UFL scalar
    form added to the Lagrangian (e.g. minus the work of a dead load); element_degree k:
    u in [Pk]^3, sigma in HHJ(k-1), k = 1 or 2, at least the geometry degree (default 2).

    Attributes (all public; the buckling and continuation solvers use them):

    mesh, params (:class:`ShellParameters`), comm
    space          dolfinx FunctionSpace of the state: mixed [Pk]^3 x HHJ(k-1) for
                   bending_model "koiter", plain [Pk]^3 for "none" (k = element_degree)
    state          dolfinx Function on ``space`` (u, sigma); starts at the rest state 0
    u, sigma       UFL split of ``state`` (sigma is None for "none")
    u_space        (W.sub(0), collapsed P2 vector space, dof map collapsed -> parent)
    x_ref          interpolated reference coordinates (P2 vector Function)
    omega          conformal factor (Function or Constant 0)
    pressure       dolfinx.fem.Constant: the pressure p (p > 0 compresses)
    bcs            list of homogeneous DirichletBCs: the 3-2-1 rigid-mode pins
    dx, dS         measures with the quadrature degree set
    energy         dict of UFL scalar forms: "stretching", "bending" (1/2 sigma:A^-1 sigma,
                   equal to the bending energy at sigma-stationarity),
                   "bending_lagrangian" (L_b), "pressure_work" (p V)
    lagrangian     UFL form Pi = U_s + L_b + p V
    residual_form  UFL: dPi/dstate in the test direction (with p a Constant)
    jacobian_form  UFL: d(residual)/dstate
    volume_form    UFL scalar: V(phi)
    dvolume_form   UFL 1-form dV/dstate (= d residual / dp)
    compiled       dict of dolfinx.fem.Form: "residual", "jacobian", "volume",
                   "dvolume", "lagrangian", plus one per energy key

    Methods: state_vector (PETSc Vec of ``state``) and update_ghosts() for the solvers
    (:mod:`fem_shells.solvers.protocols`), volume(), energies() -> dict of floats (with "total" = stretching
    + bending), displacement() -> collapsed P2 vector Function (a copy),
    set_displacement(f), u_bcs() (BCs fixing every displacement dof),
    assemble_residual(b=None), assemble_jacobian(A=None), assemble_dvolume(b=None)
    -> PETSc objects with the pins applied (rows zeroed / identity on the diagonal),
    reference_volume (V0 of the undeformed mesh).
    """

    def __init__(self, mesh, params: ShellParameters, omega=None, quadrature_degree=None, pins="z",
                 extra_terms=None, element_degree=2):
        geometry_degree = compat.geometry_degree(mesh)
        if element_degree not in (1, 2) or element_degree < geometry_degree:
            # k = 3 on P2 geometry assembles, but its rest state is not stress free
            # (U_s = 48 at γ = 1e3, h = 0.4): not supported until that is understood.
            raise ValueError(f"element_degree must be 1 or 2 and at least the geometry degree "
                             f"{geometry_degree}, got {element_degree}")
        self.element_degree = int(element_degree)
        self.mesh = mesh
        self.params = params
        self.comm = mesh.comm
        q = DEFAULT_QUADRATURE_DEGREE if quadrature_degree is None else int(quadrature_degree)
        self.quadrature_degree = q
        md = {"quadrature_degree": q}
        self.dx = ufl.Measure("dx", domain=mesh, metadata=md)
        self.dS = ufl.Measure("dS", domain=mesh, metadata=md)
        Pu = compat.vector_element(mesh, self.element_degree)
        self.has_bending = params.bending_model != "none" and params.bending > 0
        if self.has_bending:
            moments = (compat.hhj_element(mesh, self.element_degree - 1) if params.bending_model == "koiter"
                       else compat.scalar_element(mesh, 2))      # helfrich: s = κ_E (H − H̄), continuous P2
            self.space = compat.function_space(mesh, compat.mixed_element([Pu, moments]))
            Wu = self.space.sub(0)
            Vu, umap = compat.collapse(Wu)
        else:
            self.space = compat.function_space(mesh, Pu)
            Wu, Vu, umap = self.space, self.space, None
        self.state = dolfinx.fem.Function(self.space, name="state")
        if umap is None:
            umap = np.arange(len(self.state.x.array), dtype=np.int32)
        self.u_space = (Wu, Vu, np.asarray(umap, dtype=np.int32))
        if self.has_bending:
            self.u, self.sigma = ufl.split(self.state)
        else:
            self.u, self.sigma = self.state, None
        self.x_ref = dolfinx.fem.Function(Vu, name="x_ref")
        self.x_ref.interpolate(lambda x: x)
        self.omega = omega if omega is not None else dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
        self.pressure = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
        self.kin = Kinematics(mesh, self.x_ref, self.u)

        # material constants as dolfinx Constants: one compiled form serves every value
        c = lambda v: dolfinx.fem.Constant(mesh, PETSc.ScalarType(v))  # noqa: E731
        self.constants = {"young": c(params.young), "poisson": c(params.poisson),
                          "bending": c(max(params.bending, 1e-300)),
                          "curvature_factor": c(params.curvature_factor)}
        Y, nu, kappa, cf = (self.constants[k] for k in ("young", "poisson", "bending", "curvature_factor"))

        # energy terms, built only if asked
        self.energy = {}
        self.energy["stretching"] = stretching_energy(self.kin, Y, nu, self.omega, self.dx)
        self.volume_form = volume(self.kin, self.dx)
        L = self.energy["stretching"]
        if self.has_bending:
            if params.bending_model == "koiter":
                self.energy["bending_lagrangian"] = koiter_hhj_lagrangian(
                    self.kin, self.sigma, kappa, nu, self.omega,
                    cf, self.dx, self.dS)
                self.energy["bending"] = bending_compliance(self.kin, self.sigma, kappa, nu, self.omega, self.dx)
            else:
                self.energy["bending_lagrangian"] = helfrich_lagrangian(self.kin, self.sigma, kappa, cf,
                                                                        params.radius, self.dx, self.dS)
                self.energy["bending"] = helfrich_energy(self.kin, self.sigma, kappa, self.dx)
            L = L + self.energy["bending_lagrangian"]
        self.energy["pressure_work"] = self.pressure * self.volume_form
        # extra terms (e.g. the potential of a dead load, used in tests): name -> callable(model) -> UFL
        for name, factory in (extra_terms or {}).items():
            self.energy[name] = factory(self)
            L = L + self.energy[name]
        self.lagrangian = L + self.energy["pressure_work"]
        v = ufl.TestFunction(self.space)
        dw = ufl.TrialFunction(self.space)
        self.residual_form = ufl.derivative(self.lagrangian, self.state, v)
        self.jacobian_form = ufl.derivative(self.residual_form, self.state, dw)
        self.dvolume_form = ufl.derivative(self.volume_form, self.state, v)

        f = dolfinx.fem.form
        self.compiled = {"residual": f(self.residual_form), "jacobian": f(self.jacobian_form),
                         "volume": f(self.volume_form), "dvolume": f(self.dvolume_form),
                         "lagrangian": f(self.lagrangian)}
        for k, e in self.energy.items():
            self.compiled[k] = f(e)

        self._jacobian_assembler = None
        self.pins = pins
        self.bcs = self._make_pins(pins)
        self.reference_volume = self.volume()
        if not self.reference_volume > 0:
            raise ValueError(f"the mesh encloses a negative volume ({self.reference_volume:.6g}): its cells are "
                             "oriented inwards (N = t1 x t2 must point outwards); flip the cell orientation")

    # -- rigid modes ------------------------------------------------------
    def _make_pins(self, choice):
        Wu, Vu, _ = self.u_space
        bcs = []
        self.pin_points = []
        tol = PIN_TOLERANCE * min_edge_length(self.mesh)
        for direction, comps in PIN_CHOICES[choice]:
            point = _nearest_vertex(self.mesh, direction, self.params.radius)
            self.pin_points.append(point)
            for c in comps:
                dofs = pin_dofs(self.space, Wu.sub(c), point, tol, f"pin {choice!r} at {direction}, component {c}")
                bcs.append(dolfinx.fem.dirichletbc(PETSc.ScalarType(0.0), dofs, Wu.sub(c)))
        return bcs

    # -- scalars ----------------------------------------------------------
    def _scalar(self, key):
        return self.comm.allreduce(dolfinx.fem.assemble_scalar(self.compiled[key]), op=MPI.SUM)

    def lagrangian_value(self) -> float:
        """Pi = U_s + L_b + p V at the current state and pressure."""
        return self._scalar("lagrangian")

    def volume(self) -> float:
        return self._scalar("volume")

    def energies(self) -> dict:
        out = {"stretching": self._scalar("stretching")}
        out["bending"] = self._scalar("bending") if self.has_bending else 0.0
        if self.has_bending:
            out["bending_lagrangian"] = self._scalar("bending_lagrangian")
        out["total"] = out["stretching"] + out["bending"]
        out["pressure_work"] = float(self.pressure.value) * self.volume()
        return out

    # -- state access -----------------------------------------------------
    @property
    def state_vector(self):
        """The PETSc Vec of ``state`` (owned and ghost entries), for the solvers
        (:mod:`fem_shells.solvers.protocols`); call :meth:`update_ghosts` after writing it."""
        return compat.petsc_vec(self.state)

    def update_ghosts(self) -> None:
        """Push the owned values of ``state`` to the other ranks' ghosts."""
        self.state.x.scatter_forward()

    def displacement(self) -> dolfinx.fem.Function:
        if self.has_bending:
            return self.state.sub(0).collapse()
        out = dolfinx.fem.Function(self.space)
        out.x.array[:] = self.state.x.array
        return out

    def set_displacement(self, f) -> None:
        """Copy a displacement (Function on the collapsed P2 space, or callable x -> (3, n))."""
        Wu, Vu, umap = self.u_space
        g = dolfinx.fem.Function(Vu)
        if callable(f) and not isinstance(f, dolfinx.fem.Function):
            g.interpolate(f)
        else:
            g.x.array[:] = f.x.array
        self.state.x.array[umap] = g.x.array
        self.state.x.scatter_forward()

    def snapshot(self) -> tuple:
        """A copy of the state (this rank's array, ghosts included) and of the pressure, for
        :meth:`restore`: a run's equilibrium kept while a path moves on, a guard's last good state."""
        return self.state.x.array.copy(), float(self.pressure.value)

    def restore(self, snapshot: tuple) -> None:
        """Put back a :meth:`snapshot` (state and pressure)."""
        self.state.x.array[:] = snapshot[0]
        self.state.x.scatter_forward()
        self.pressure.value = snapshot[1]

    # -- PETSc assembly ---------------------------------------------------
    def _assemble_form_vector(self, key, b, bcs):
        """Vector of compiled form ``key`` with the pinned rows set to 0 (homogeneous BCs)."""
        bcs = self.bcs if bcs is None else bcs
        form = self.compiled[key]
        if b is None:
            b = compat.create_vector(form)
        with b.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        dolfinx.fem.petsc.set_bc(b, bcs)
        return b

    def assemble_residual(self, b=None, bcs=None):
        """R = dΠ/dw (PETSc Vec, pinned rows 0)."""
        return self._assemble_form_vector("residual", b, bcs)

    def assemble_dvolume(self, b=None, bcs=None):
        """dR/dp = dV/dw (PETSc Vec, pinned rows 0)."""
        return self._assemble_form_vector("dvolume", b, bcs)

    def assemble_jacobian(self, A=None, bcs=None):
        """J = dR/dw (PETSc Mat, pinned rows and columns zeroed, 1 on their diagonal), into ``A``
        or a new matrix; a matrix made here is refilled through dolfinx's CSR matrix in serial
        (:class:`fem_shells.compat.MatrixAssembler`: the same values, a third less time)."""
        bcs = self.bcs if bcs is None else bcs
        if self._jacobian_assembler is None:
            self._jacobian_assembler = compat.MatrixAssembler(self.compiled["jacobian"])
        if A is None:
            A = self._jacobian_assembler.create_matrix()
        return self._jacobian_assembler.assemble(A, bcs)

    def residual_blocks(self):
        """Rows of the residual measured apart, each with its scale-free reference norm.

        [("u", owned displacement rows, f_ref), ("sigma", owned moment rows, s_ref)]:
        f_ref = p_s ‖dV/du‖ (force) with p_s = max(|p|, p_c) (Y/R for a membrane) is the
        norm of the pressure load at the shell's own pressure scale; the σ rows are
        measured against the norm of the reference curvature's pairing with the σ test
        functions, ‖⟨Hess_N x_ref, τ⟩‖ (the size of the terms that cancel in them; for
        Helfrich's scalar s, τ = t P: the reference mean curvature's pairing).
        Independent of the units of Y, κ and R.
        """
        nown = self.space.dofmap.index_map.size_local * self.space.dofmap.index_map_bs
        umap = self.u_space[2]
        u_rows = np.sort(umap[umap < nown]).astype(np.int32)
        g = self.assemble_dvolume()
        p_s = max(abs(float(self.pressure.value)), self.params.pressure_scale)
        f_ref = p_s * math.sqrt(self.comm.allreduce(float(np.sum(g.array[u_rows] ** 2)), op=MPI.SUM))
        g.destroy()
        blocks = [("u", u_rows, f_ref)]
        if self.has_bending:
            if "curvature_rows" not in self.compiled:
                _, tau = ufl.split(ufl.TestFunction(self.space))
                if self.params.bending_model == "helfrich":
                    tau = tau * self.kin.P()      # the scalar test function's σ = t J C⁺ at rest
                self.compiled["curvature_rows"] = dolfinx.fem.form(
                    hessian_pairing(self.kin, tau, self.dx, self.dS, deformed=False))
            sigma_rows = np.setdiff1d(np.arange(nown, dtype=np.int32), u_rows)
            c = self._assemble_form_vector("curvature_rows", None, [])
            s_ref = math.sqrt(self.comm.allreduce(float(np.sum(c.array[sigma_rows] ** 2)), op=MPI.SUM))
            c.destroy()
            blocks.append(("sigma", sigma_rows, s_ref))
        return blocks

    def u_bcs(self):
        """Homogeneous BCs on every displacement dof (used to solve for sigma at fixed u)."""
        Wu, Vu, umap = self.u_space
        zero = dolfinx.fem.Function(Vu)
        return [dolfinx.fem.dirichletbc(zero, [umap.astype(np.int32), np.arange(len(umap), dtype=np.int32)], Wu)]


def model_shape_arrays(model):
    """Reference nodes (n, 3), cells (gmsh/dolfinx order, global node numbers) and the nodal
    displacement (n, 3) of ``model``, gathered on rank 0 ((None, None, None) elsewhere): the
    shape as the dolfinx-free ``shapes`` package reads it (spectra, self-intersection)."""
    mesh, comm = model.mesh, model.comm
    u = model.displacement()
    nloc = mesh.geometry.index_map().size_local
    x = mesh.geometry.x[:nloc]
    gnodes = mesh.geometry.index_map().local_to_global(np.arange(len(mesh.geometry.x), dtype=np.int32))
    ncells = mesh.topology.index_map(2).size_local
    dofmap = compat.geometry_dofmap(mesh)
    cells = gnodes[dofmap[:ncells]]
    # displacement at geometry nodes: P2 on a P2 mesh shares the node set; evaluate by interpolation
    disp = _values_at_geometry_nodes(u, mesh)[:nloc]
    start = mesh.geometry.index_map().local_range[0]
    parts = comm.gather((start, x, disp, cells), root=0)
    if comm.rank != 0:
        return None, None, None
    n = sum(len(p[1]) for p in parts)
    X, D = np.zeros((n, 3)), np.zeros((n, 3))
    for s, xx, dd, _ in parts:
        X[s:s + len(xx)], D[s:s + len(dd)] = xx, dd
    return X, np.vstack([p[3] for p in parts]), D


def _values_at_geometry_nodes(u, mesh):
    """u evaluated at every (local) geometry node, by interpolating into a space with those nodes."""
    degree = compat.geometry_degree(mesh)
    V = compat.lagrange_space(mesh, degree, 3)
    w = dolfinx.fem.Function(V)
    w.interpolate(u)
    # map geometry nodes to dofs of V cell by cell (both use the same local node layout)
    gdofs = compat.geometry_dofmap(mesh)
    vdofs = compat.cell_dofs(V)
    values = np.zeros((len(mesh.geometry.x), 3))
    arr = w.x.array.reshape(-1, 3)
    values[gdofs.ravel()] = arr[vdofs.ravel()]
    return values
