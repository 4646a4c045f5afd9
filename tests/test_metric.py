"""The conformal rest metric of disclinations (fem_shells.physics.metric, analyses.metric).

Exact facts checked: the regularised Green's function solves its Poisson
equation; the FEM and closed-form ω agree and converge at the P2 rate (fitted);
outside the cores the regularised form is the point-source form (up to the
constant); the Gauss–Bonnet deficit of each core is qπ/3 and the total 4π;
the defect points are mesh nodes.
"""
import math

import numpy as np
import pytest

_trapezoid = getattr(np, "trapezoid", None) or np.trapz   # numpy 2 renamed trapz
import ufl
from mpi4py import MPI

from fem_shells.analyses import metric as am
from fem_shells.mesh import sphere_arrays, sphere_mesh, SphereMeshSpec
from fem_shells.physics import metric as pm
from fem_shells.physics.defects import layout_disclinations

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast


def _integral(form):
    import dolfinx.fem
    return MPI.COMM_WORLD.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(form)), op=MPI.SUM)


def test_regularised_green_function_solves_its_poisson_equation():
    """d/du(u(2−u) dG_a/du) = R²(ρ_a − 1/4πR²) (the radial Laplacian in u = 1 − cos θ), by finite
    differences; G_a = ln(u)/4π outside the core; unit mass of ρ_a."""
    R, a = 1.3, 0.4
    b = pm.core_parameter(a, R)
    u = np.linspace(1e-3, 1.9, 20001)
    h = u[1] - u[0]
    G = pm.regularised_green(u, b)
    lap = np.gradient(u * (2 - u) * np.gradient(G, h), h)
    x = np.stack([np.sqrt(u * (2 - u)), np.zeros_like(u), 1 - u], axis=1) * R   # points at angle θ from ẑ
    rho = pm.core_density(x, (0, 0, 1), a, R)
    interior = slice(10, -10)
    assert np.abs(lap - R**2 * (rho - 1 / (4 * math.pi * R**2)))[interior].max() < 1e-4 * rho.max() * R**2
    far = u > b
    assert np.allclose(G[far], np.log(u[far]) / (4 * math.pi), rtol=0, atol=1e-14)
    u0 = np.linspace(0, b, 20001)
    x0 = np.stack([np.sqrt(u0 * (2 - u0)), np.zeros_like(u0), 1 - u0], axis=1) * R
    assert 2 * math.pi * R**2 * _trapezoid(pm.core_density(x0, (0, 0, 1), a, R), u0) == pytest.approx(1.0, rel=1e-6)


def test_fem_and_closed_form_omega_converge_at_the_p2_rate():
    """Tetrahedral cores a = 0.4: ‖ω_fem − ω_closed‖_L2 falls as h^3 (P2); outside the cores the
    FEM ω is the point-source form up to a constant."""
    d = layout_disclinations("tetrahedral")
    sites = [x.position for x in d]
    a, hs, errors = 0.4, (0.4, 0.2, 0.1), []
    for h in hs:
        mesh = sphere_mesh(1.0, h, 2, refine_points=sites, core_size=h, node_points=True)
        V = am.scalar_space(mesh)
        fem = am.fem_omega(V, d, a, 1.0)
        closed = am.closed_form_omega(V, d, a, 1.0)
        am.normalise_area(fem, 1.0)
        am.normalise_area(closed, 1.0)
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 8})
        errors.append(math.sqrt(_integral((fem - closed) ** 2 * dx)))
    rate = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert 2.7 < rate < 4.5, (errors, rate)
    assert errors[-1] < 1e-4
    # outside the cores: the point-source form, up to a constant
    point = am.closed_form_omega(V, d, 0.0, 1.0)
    x = ufl.SpatialCoordinate(mesh)
    xhat = x / ufl.sqrt(ufl.dot(x, x))
    far = 1.0
    for s in sites:
        far = far * ufl.conditional(ufl.lt(ufl.dot(xhat, ufl.as_vector(np.asarray(s))), math.cos(1.5 * a)), 1.0, 0.0)
    area = _integral(far * dx)
    shift = _integral(far * (fem - point) * dx) / area
    assert math.sqrt(_integral(far * (fem - point - shift) ** 2 * dx) / area) < 2e-5


@pytest.mark.parametrize("layout", ["icosahedral", "octahedral", "tetrahedral"])
@pytest.mark.parametrize("method", ["fem", "closed_form"])
def test_measured_deficits_are_q_pi_over_3_and_add_to_4_pi(layout, method):
    d = layout_disclinations(layout)
    R, a = 1.0, 0.2
    mesh = sphere_mesh(R, 0.3, 2, refine_points=[x.position for x in d], core_size=a / 2, node_points=True)
    omega = am.rest_conformal_factor(mesh, d, a, R, method)
    measured = am.measured_deficits(omega, d, a, R)
    expected = [x.charge * math.pi / 3 for x in d]
    assert np.allclose(measured, expected, rtol=0.01, atol=0)
    assert sum(measured) == pytest.approx(4 * math.pi, rel=0.01)
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 6})
    assert _integral(ufl.exp(2 * omega) * dx) == pytest.approx(4 * math.pi * R**2, rel=1e-12)


def test_defect_points_are_mesh_nodes_of_a_closed_mesh_and_the_cache_is_deterministic(tmp_path, monkeypatch):
    """Octahedral points sit on the OCC sphere's poles and seam: still single nodes, Euler χ = 2."""
    monkeypatch.setenv("FEM_SHELLS_MESH_CACHE", str(tmp_path))
    points = tuple(tuple(x.position) for x in layout_disclinations("octahedral"))
    spec = SphereMeshSpec(1.0, 0.4, 1, points, 0.1, True)
    nodes, cells = sphere_arrays(spec)
    assert max(np.linalg.norm(nodes - np.asarray(p), axis=1).min() for p in points) < 1e-12
    edges = {tuple(sorted(e)) for c in cells for e in ((c[0], c[1]), (c[1], c[2]), (c[2], c[0]))}
    assert len(nodes) - len(edges) + len(cells) == 2
    assert len(np.unique(np.round(nodes, 9), axis=0)) == len(nodes)
    next(tmp_path.glob("sphere-*.npz")).unlink()
    again = sphere_arrays(spec)   # regenerated by gmsh: the same mesh
    assert np.array_equal(again[0], nodes) and np.array_equal(again[1], cells)
    # without embedded points the key (and the mesh) of existing caches is unchanged
    assert SphereMeshSpec(1.0, 0.4, 1, points, 0.1).key() != spec.key()


@pytest.mark.slow
def test_fem_omega_converges_to_the_point_source_form_as_h_and_a_shrink():
    """Icosahedral, a = 4h, cores refined to h: away from the cores (r > 0.5 R) the FEM ω
    tends to the point-source closed form (up to a constant). Measured: 2.5e-5, 2.6e-6,
    6.9e-7 at h = 0.05, 0.025, 0.0125 (rate ≈ 2.6)."""
    d = layout_disclinations("icosahedral")
    sites = [x.position for x in d]
    hs, errors = (0.05, 0.025, 0.0125), []
    for h in hs:
        mesh = sphere_mesh(1.0, 4 * h, 2, refine_points=sites, core_size=h, node_points=True)
        V = am.scalar_space(mesh)
        fem = am.fem_omega(V, d, 4 * h, 1.0)
        point = am.closed_form_omega(V, d, 0.0, 1.0)
        x = ufl.SpatialCoordinate(mesh)
        xhat = x / ufl.sqrt(ufl.dot(x, x))
        far = 1.0
        for s in sites:
            far = far * ufl.conditional(ufl.lt(ufl.dot(xhat, ufl.as_vector(np.asarray(s))), math.cos(0.5)), 1.0, 0.0)
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 8})
        area = _integral(far * dx)
        shift = _integral(far * (fem - point) * dx) / area
        errors.append(math.sqrt(_integral(far * (fem - point - shift) ** 2 * dx) / area))
    rate = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert rate > 1.8, (errors, rate)
