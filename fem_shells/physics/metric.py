"""The conformal rest metric of a shell with disclinations: ḡ = e^{2ω} g on the reference sphere.

ω solves, on the sphere S of radius R,

    Δ_S ω = 1/R² − Σ_k s_k ρ_a(·, x_k),                                  (1)

so that the rest Gaussian curvature K̄ = e^{−2ω}(1/R² − Δ_S ω) = e^{−2ω} Σ_k s_k ρ_a
vanishes away from the cores and carries the angle deficit s_k (radians) of
defect k in its core (Σ s_k = 4π makes (1) solvable). ω is dimensionless.

Core profile (unit mass, support the geodesic disc of radius a = ``core``):

    ρ_a(x; x_k) = 3/(2πR² b) (1 − u/b)²₊,   u = 1 − x̂·x̂_k,   b = 1 − cos(a/R).

Why this one: it has compact support, so the rest metric is *exactly* flat
outside the cores and the regularised closed form equals the point-source one
there (no Gaussian tail spreads curvature over the sphere); it is a
polynomial in u = 1 − x̂·x̂_k, hence smooth at the centre, and C¹ across
the edge of its support, enough for P2 to converge at its full rate; and its
Green's function is elementary (below).

Closed form (the Green's function G_a with Δ_S G_a = ρ_a − 1/(4πR²)):

    ω(x) = −Σ_k s_k G_a(u_k(x)) + c,
    G_a(u) = ln(u)/(4π)                                            for u ≥ b
           = [ln b − A0 ln((2−u)/(2−b)) − A1 (b−u) − A2((2−u)² − (2−b)²)/2]/(4π)   for u < b,

with A2 = 2/b³, A1 = 6/b² − 8/b³, A0 = 6/b − 1 − 12/b² + 8/b³ (from
dG_a/du = (2M(u) − u)/(4π u (2 − u)), M(u) = 1 − (1 − u/b)³ the mass inside u).
For a → 0 this is the point-source form ω = −(1/4π) Σ s_k ln(1 − x̂·x̂_k) + c
(a cone of angle 2π − s_k at each x_k).

The constant c: by default the rest area ∫ e^{2ω} dA = 4πR² (R keeps its
meaning); ``rest_area_ratio`` scales that target.

The FEM route (P2 Poisson problem on the sphere mesh) is built here as UFL
forms; it is solved by :mod:`fem_shells.analyses.metric` (physics does not
import solvers). Also here: the conformal factor of a Möbius map of the
sphere (an exact check: ḡ is then isometric to the round sphere) and the
cut-off used to measure the deficits by Gauss–Bonnet.
"""
from __future__ import annotations

import math

import numpy as np
import ufl

from fem_shells import compat
from petsc4py import PETSc

import dolfinx.fem


# ---------------------------------------------------------------------------
# the core profile and its Green's function (numpy; x: (..., 3) points)
# ---------------------------------------------------------------------------
def core_parameter(core: float, radius: float) -> float:
    """b = 1 − cos(a/R): the core's support in the chordal variable u = 1 − x̂·x̂_k."""
    return 1.0 - math.cos(min(core / radius, math.pi))


def _chordal(x: np.ndarray, site) -> np.ndarray:
    xhat = x / np.linalg.norm(x, axis=-1, keepdims=True)
    return 1.0 - xhat @ (np.asarray(site, float) / np.linalg.norm(site))


def core_density(x: np.ndarray, site, core: float, radius: float) -> np.ndarray:
    """ρ_a(x; site) = 3/(2πR²b) (1 − u/b)²₊ (1/length²; unit mass on the sphere of ``radius``)."""
    b = core_parameter(core, radius)
    u = _chordal(x, site)
    return 3.0 / (2 * math.pi * radius**2 * b) * np.clip(1.0 - u / b, 0.0, None) ** 2


def regularised_green(u: np.ndarray, b: float) -> np.ndarray:
    """G_a(u) of the module docstring: Δ_S G_a = ρ_a − 1/(4πR²); b = 0 gives ln(u)/(4π)."""
    u = np.asarray(u, float)
    out = np.empty_like(u)
    far = u >= b
    out[far] = np.log(np.maximum(u[far], 1e-300)) / (4 * math.pi)
    if b > 0 and not far.all():
        v = u[~far]
        A2 = 2.0 / b**3
        A1 = 6.0 / b**2 - 8.0 / b**3
        A0 = 6.0 / b - 1.0 - 12.0 / b**2 + 8.0 / b**3
        w, wb = 2.0 - v, 2.0 - b
        out[~far] = (math.log(b) - A0 * np.log(w / wb) - A1 * (b - v) - 0.5 * A2 * (w**2 - wb**2)) / (4 * math.pi)
    return out


def closed_form_omega(x: np.ndarray, sites, deficits, core: float, radius: float) -> np.ndarray:
    """ω(x) − c = −Σ_k s_k G_a(1 − x̂·x̂_k) (core = 0: point sources; x: (n, 3))."""
    b = core_parameter(core, radius) if core > 0 else 0.0
    omega = np.zeros(len(x))
    for site, s in zip(sites, deficits):
        omega -= s * regularised_green(_chordal(x, site), b)
    return omega


# ---------------------------------------------------------------------------
# Möbius maps (exact check: a conformal factor with zero Gaussian-curvature change)
# ---------------------------------------------------------------------------
def mobius_map(x: np.ndarray, axis, rapidity: float, radius: float = 1.0) -> np.ndarray:
    """The Möbius (Lorentz-boost) map f of the sphere of ``radius`` along unit ``axis``:
    f(x) = R [x̂ − (x̂·n)n + (sinh t + cosh t x̂·n) n]/(cosh t + sinh t x̂·n)."""
    n = np.asarray(axis, float) / np.linalg.norm(axis)
    xhat = x / np.linalg.norm(x, axis=-1, keepdims=True)
    c = xhat @ n
    ch, sh = math.cosh(rapidity), math.sinh(rapidity)
    image = xhat - np.outer(c, n) + np.outer(sh + ch * c, n)
    return radius * image / (ch + sh * c)[:, None]


def mobius_omega(x: np.ndarray, axis, rapidity: float) -> np.ndarray:
    """Conformal factor of :func:`mobius_map`: f*g = e^{2ω} g, e^{ω} = 1/(cosh t + sinh t x̂·n)."""
    n = np.asarray(axis, float) / np.linalg.norm(axis)
    xhat = x / np.linalg.norm(x, axis=-1, keepdims=True)
    return -np.log(math.cosh(rapidity) + math.sinh(rapidity) * (xhat @ n))


# ---------------------------------------------------------------------------
# UFL: the Poisson problem (1) and the Gauss–Bonnet cut-off
# (sites and radii enter as dolfinx Constants: one compiled form serves every layout)
# ---------------------------------------------------------------------------
def _constant(mesh, value):
    return dolfinx.fem.Constant(mesh, PETSc.ScalarType(value) if np.ndim(value) == 0
                                else np.asarray(value, dtype=PETSc.ScalarType))


def _unit(site):
    return np.asarray(site, float) / np.linalg.norm(site)


def _ufl_xhat(mesh):
    x = ufl.SpatialCoordinate(mesh)
    return x / ufl.sqrt(ufl.dot(x, x))


def ufl_core_density(mesh, site, core: float, radius: float):
    """ρ_a(·; site) as a UFL expression of the mesh coordinates."""
    b = _constant(mesh, core_parameter(core, radius))
    u = 1.0 - ufl.dot(_ufl_xhat(mesh), _constant(mesh, _unit(site)))
    return 3.0 / (2 * math.pi * radius**2 * b) * ufl.conditional(ufl.lt(u, b), (1.0 - u / b) ** 2, 0.0)


def poisson_forms(V, sites, deficits, core: float, radius: float, quadrature_degree: int = 6):
    """(a, L, m): ∫∇ω·∇v dA, −∫(1/R² − Σ s_k ρ_a) v dA, ∫ v dA on the P2 space V.

    a(ω, v) = L(v) is the weak form of (1); the constant null space of a is
    handled by the solver (make L orthogonal to the constants with m, fix
    the constant). The cores must be resolved by the mesh (core_size < a).
    """
    mesh = V.mesh
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": quadrature_degree})
    w, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    source = 1.0 / radius**2
    for site, s in zip(sites, deficits):
        source = source - _constant(mesh, s) * ufl_core_density(mesh, site, core, radius)
    return ufl.inner(ufl.grad(w), ufl.grad(v)) * dx, -source * v * dx, v * dx


def ufl_cutoff(mesh, site, inner, outer, radius: float):
    """χ = 1 within geodesic distance ``inner`` of ``site`` (a unit-vector Constant), 0 beyond
    ``outer``, a C¹ smoothstep in between (distance r = R·atan2(|x̂×n|, x̂·n))."""
    xhat, n = _ufl_xhat(mesh), site
    r = radius * compat.atan2(ufl.sqrt(ufl.dot(ufl.cross(xhat, n), ufl.cross(xhat, n)) + 1e-300), ufl.dot(xhat, n))
    t = (r - inner) / (outer - inner)
    step = 1.0 - t**2 * (3.0 - 2.0 * t)
    return ufl.conditional(ufl.lt(r, inner), 1.0, ufl.conditional(ufl.gt(r, outer), 0.0, step))


class DeficitForm:
    """s_k = ∫ χ K̄ dĀ = ∫ χ/R² dA + ∫ ∇χ·∇ω dA, compiled once; ``value(site, inner, outer)``
    evaluates it (rank-local part) for one site.

    Gauss–Bonnet on the discs D_r around the site, averaged with weight −χ'(r)
    over inner ≤ r ≤ outer: ∫_{D_r} K̄ dĀ = 2π − ∮ k̄_g ds̄, and K̄ e^{2ω} =
    1/R² − Δω. Exact when χ = 1 on the core and 0 on every other core (K̄ = 0 in between).
    """

    def __init__(self, omega, radius: float, quadrature_degree: int = 8):
        mesh = omega.function_space.mesh
        self.site = _constant(mesh, (0.0, 0.0, 1.0))
        self.inner, self.outer = _constant(mesh, 0.1), _constant(mesh, 0.2)
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": quadrature_degree})
        chi = ufl_cutoff(mesh, self.site, self.inner, self.outer, radius)
        self.form = dolfinx.fem.form((chi / radius**2 + ufl.inner(ufl.grad(chi), ufl.grad(omega))) * dx)

    def value(self, site, inner: float, outer: float) -> float:
        self.site.value[:] = _unit(site)
        self.inner.value, self.outer.value = inner, outer
        return dolfinx.fem.assemble_scalar(self.form)


def gauss_bonnet_radii(core: float, gap: float) -> tuple[float, float] | None:
    """(inner, outer) radii of the measuring annulus: from the core edge a to
    min(3a, gap − a), ``gap`` the distance to the nearest other defect (never into another core);
    None where that leaves less than 0.1 a (defects closer than 2.1 a: the core alone cannot
    be measured)."""
    outer = min(3.0 * core, gap - core)
    return (core, outer) if outer >= 1.1 * core else None
