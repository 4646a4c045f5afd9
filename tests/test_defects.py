"""Disclination layouts: the sphere's elastic Green's function, minimal-energy positions, point groups.

References are fixed by mathematics: the Legendre series of the inverse
bi-Laplacian, finite-difference Laplacians, the Platonic solids' geometry
(fem_shells.shapes.platonic, built independently of the layouts) and the
orders of the rotation groups.
"""
import itertools

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import eval_legendre

from fem_shells.physics import defects as d
from fem_shells.shapes import platonic

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast


def _pair_angles(x):
    x = np.asarray(x, float)
    x = x / np.linalg.norm(x, axis=1)[:, None]
    i, j = np.triu_indices(len(x), 1)
    return np.sort(np.arccos(np.clip(np.einsum("ij,ij->i", x[i], x[j]), -1, 1)))


def _layout(name, **kw):
    found = d.layout_disclinations(name, **kw)
    return np.array([s.position for s in found]), np.array([s.charge for s in found])


# --- Green's function ------------------------------------------------------------------------

@pytest.mark.parametrize("beta", [1e-3, 0.1, 0.7, 1.5, 2.4, 3.0, np.pi])
def test_green_is_bnt_integral(beta):
    """χ(β) = 1 + ∫_0^{(1−cos β)/2} ln z/(1−z) dz (Bowick–Nelson–Travesset), by quadrature: QUADPACK's
    log-weighted rule on [0, min(z, ½)], the smooth integrand ln u/(1−u) (→ −1 at u = 1) beyond."""
    z = (1 - np.cos(beta)) / 2
    near = quad(lambda u: 1 / (1 - u), 0, min(z, 0.5), weight="alg-loga", wvar=(0, 0), epsabs=1e-14)[0]
    far = quad(lambda u: np.log1p(-(1 - u)) / (1 - u) if u < 1 else -1.0, 0.5, z, epsabs=1e-14)[0] if z > 0.5 else 0
    integral = near + far
    assert d.biharmonic_green(np.cos(beta)) == pytest.approx(1 + integral, abs=1e-12)


def test_green_is_the_inverse_bilaplacian_series():
    """4π Γ = Σ_{l≥1} (2l+1) P_l(cos β)/(l(l+1))²: Δ² acts as (l(l+1))² on Y_lm, l = 0 removed.

    The tail after L terms is below Σ_{l>L} 2/l³ < 1/L²; at β = 0 the series telescopes to χ(0) = 1."""
    L = 3000
    ls = np.arange(1, L + 1)
    for t in np.cos(np.linspace(0.0, np.pi, 13)):
        series = np.sum((2 * ls + 1) * eval_legendre(ls, t) / (ls * (ls + 1.0)) ** 2)
        assert d.biharmonic_green(t) == pytest.approx(series, abs=2 / L**2)
    assert d.biharmonic_green(1.0) == 1.0


def _fd_laplacian(f, points, h=1e-3):
    """Surface Laplacian on the unit sphere of f(x) extended by f(x/|x|): the 3D Laplacian at |x| = 1
    (a degree-0 homogeneous function has no radial part), by central differences."""
    out = np.zeros(len(points))
    for e in np.eye(3):
        out += (f(points + h * e) - 2 * f(points) + f(points - h * e)) / h**2
    return out


def test_laplacian_of_green_by_finite_differences():
    """Δχ = ln((1−cos β)/2) + 1 (the zero-mean Green's function of Δ, times 4π) and Δ(Δχ) = −1
    away from the source: Δ²χ = 4πδ − 1 on the unit sphere."""
    y = np.array([0.3, -0.2, 0.9])
    y /= np.linalg.norm(y)
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(40, 3))
    pts /= np.linalg.norm(pts, axis=1)[:, None]
    pts = pts[pts @ y < 0.9]                             # at least ~25° from the source

    def chi(x):
        return d.biharmonic_green((x / np.linalg.norm(x, axis=1)[:, None]) @ y)

    def g(x):
        return d.laplace_green((x / np.linalg.norm(x, axis=1)[:, None]) @ y)

    assert np.allclose(_fd_laplacian(chi, pts), g(pts), atol=2e-5)
    assert np.allclose(_fd_laplacian(g, pts), -1.0, atol=2e-5)


def test_green_functions_have_zero_mean_and_the_2d_singularity():
    """∫χ dA = ∫ Δχ dA = 0 (dA/4π = dz on z = (1−cos β)/2 ∈ [0, 1]); near the source
    Δχ ≈ 2 ln β − ln 4 + 1, i.e. ΔΓ ≈ (1/2π) ln r: the fundamental solution of Δ in the plane."""
    assert quad(lambda z: d.biharmonic_green(1 - 2 * z), 0, 1)[0] == pytest.approx(0, abs=1e-12)
    assert quad(lambda z: d.laplace_green(1 - 2 * z), 0, 1)[0] == pytest.approx(0, abs=1e-12)
    beta = 1e-4
    assert d.laplace_green(np.cos(beta)) == pytest.approx(2 * np.log(beta) - np.log(4) + 1, abs=1e-7)


def test_green_is_symmetric_and_rotation_invariant():
    """Γ(x, y) = Γ(y, x) and Γ(Rx, Ry) = Γ(x, y): the pair-energy matrix is symmetric and E is the same
    after any rotation R."""
    rng = np.random.default_rng(5)
    x = rng.normal(size=(9, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    chi = d.biharmonic_green(x @ x.T)
    assert np.allclose(chi, chi.T, rtol=0, atol=1e-15)
    r = d.rotation_zyz([12.0, 95.0, -40.0])
    assert np.allclose(d.biharmonic_green((x @ r.T) @ (x @ r.T).T), chi, atol=1e-13)


def test_energy_gradient_matches_finite_differences():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(7, 3)).ravel()
    s = np.array([3, 2, 2, 1, 1, 1, 1.0]) * np.pi / 3
    e0, grad = d._energy_and_gradient(x, s)
    h = 1e-6
    fd = [(d._energy_and_gradient(x + h * e, s)[0] - d._energy_and_gradient(x - h * e, s)[0]) / (2 * h)
          for e in np.eye(len(x))]
    assert np.allclose(grad, fd, atol=1e-8)
    assert e0 == pytest.approx(d.elastic_energy(x.reshape(-1, 3), s), rel=1e-13)


# --- minimal-energy layouts ----------------------------------------------------------------

@pytest.mark.parametrize("counts, solid", [((0, 0, 12), "icosahedron"), ((0, 6, 0), "octahedron"),
                                           ((4, 0, 0), "tetrahedron")])
def test_minimal_energy_reproduces_the_solid_from_random_starts(counts, solid):
    found = d.minimal_energy_layout.__wrapped__(counts, starts=4, seed=11)
    assert found.hits == found.starts                       # every random start ends on the solid
    assert np.allclose(_pair_angles(found.positions), _pair_angles(platonic.vertices(solid)), atol=1e-5)
    assert found.energy == pytest.approx(d.elastic_energy(platonic.vertices(solid), found.charges * np.pi / 3),
                                         rel=1e-10)


def test_every_euler_class_has_a_deterministic_layout():
    """The 19 classes (3n3 + 2n4 + n5 = 12, counted here by brute force); each layout is the same
    twice, at a stationary point, with Σs = 4π and the charges in order 3, 2, 1."""
    brute = {c for c in itertools.product(range(13), repeat=3) if 3 * c[0] + 2 * c[1] + c[2] == 12}
    classes = d.euler_classes()
    assert len(classes) == 19 and set(classes) == brute
    for counts in classes:
        first = d.minimal_energy_layout.__wrapped__(counts, starts=3)
        again = d.minimal_energy_layout.__wrapped__(counts, starts=3)
        assert np.array_equal(first.positions, again.positions) and first.energy == again.energy
        assert np.sum(first.charges) * np.pi / 3 == pytest.approx(4 * np.pi, rel=1e-14)
        assert list(first.charges) == [3.0] * counts[0] + [2.0] * counts[1] + [1.0] * counts[2]
        assert first.gradient_norm < 1e-6
        assert np.allclose(np.linalg.norm(first.positions, axis=1), 1.0, atol=1e-14)


def test_euler_layout_through_layout_disclinations():
    found = d.layout_disclinations("euler", counts=(2, 3, 0))
    assert [s.charge for s in found] == [3, 3, 2, 2, 2]
    assert sum(s.angle_deficit for s in found) == pytest.approx(4 * np.pi, rel=1e-14)
    x = np.array([s.position for s in found])
    assert x[0] == pytest.approx([0, 0, 1], abs=1e-14)      # the documented frame: site 0 at +z


def test_euler_counts_are_checked():
    for bad in ((1, 1, 1), (0, 0, 12.0), (-1, 3, 9), (0, 6)):
        with pytest.raises(ValueError):
            d.check_euler_counts(bad)


# --- orientation -------------------------------------------------------------------------------

def test_orientation_is_zyz_and_keeps_the_energy():
    # Rz(90°) takes x to y; Ry(90°) takes z to x
    assert np.allclose(d.rotation_zyz([90, 0, 0]) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    assert np.allclose(d.rotation_zyz([0, 90, 0]) @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    r = d.rotation_zyz([30, 40, 50])
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-15) and np.linalg.det(r) == pytest.approx(1)
    angles = [33.0, 71.0, -12.0]
    for name, kw in (("tetrahedral", {}), ("euler", {"counts": (3, 1, 1)}), ("cube_cones", {})):
        x0, q0 = _layout(name, **kw)
        x1, q1 = _layout(name, orientation=angles, **kw)
        assert np.allclose(x1, x0 @ d.rotation_zyz(angles).T, atol=1e-14)
        assert not np.allclose(x1, x0, atol=1e-3)
        assert d.elastic_energy(x1, q1 * np.pi / 3) == pytest.approx(d.elastic_energy(x0, q0 * np.pi / 3),
                                                                     rel=1e-12)


# --- dual cone sets and custom sites --------------------------------------------------------

@pytest.mark.parametrize("layout, solid, deficit, primal", [("cube_cones", "cube", np.pi / 2, "octahedral"),
                                                            ("dodecahedron_cones", "dodecahedron", np.pi / 5,
                                                             "icosahedral")])
def test_dual_cone_sets(layout, solid, deficit, primal):
    """8 × π/2 at the cube's vertices, 20 × π/5 at the dodecahedron's, each at a face centre of the
    primal layout (equidistant from its nearest primal vertices: 3 for the octahedron and icosahedron)."""
    found = d.layout_disclinations(layout)
    x = np.array([s.position for s in found])
    assert np.allclose([s.angle_deficit for s in found], deficit, rtol=1e-14)
    assert np.allclose(_pair_angles(x), _pair_angles(platonic.vertices(solid)), atol=1e-12)
    p, _ = _layout(primal)
    for c in x:
        dist = np.sort(np.arccos(np.clip(p @ c, -1, 1)))
        assert dist[2] - dist[0] < 1e-12 and dist[3] - dist[2] > 0.1


def test_custom_sites_take_charge_or_deficit():
    sites = [{"position": list(v), "deficit": np.pi / 2} for v in platonic.vertices("cube")]
    found = d.layout_disclinations("custom", sites=sites)
    assert [s.charge for s in found] == pytest.approx([1.5] * 8, rel=1e-14)
    assert d.Disclination.from_deficit((0, 0, 1), np.pi / 5).charge == pytest.approx(0.6, rel=1e-14)
    mixed = d.layout_disclinations("custom", sites=[{"position": [0, 0, 2], "charge": 2}])
    assert mixed[0].position == (0.0, 0.0, 1.0) and mixed[0].angle_deficit == pytest.approx(2 * np.pi / 3)


# --- point groups --------------------------------------------------------------------------------

@pytest.mark.parametrize("layout, rotation, order, full", [
    ("icosahedral", "I", 60, "I_h"), ("octahedral", "O", 24, "O_h"), ("tetrahedral", "T", 12, "T_d"),
    ("cube_cones", "O", 24, "O_h"), ("dodecahedron_cones", "I", 60, "I_h")])
def test_point_group_of_the_solids(layout, rotation, order, full):
    x, q = _layout(layout, orientation=[17, 29, 41])
    group = d.point_group(x, q)
    assert (group["rotation_group"], group["rotations"], group["group"], group["order"]) == \
        (rotation, order, full, 2 * order)


def _ring(n, z, phase=0.0):
    a = phase + 2 * np.pi * np.arange(n) / n
    r = np.sqrt(1 - z**2)
    return np.column_stack([r * np.cos(a), r * np.sin(a), np.full(n, z)])


@pytest.mark.parametrize("points, labels, rotation, full", [
    (np.vstack([_ring(3, 0.5), _ring(3, -0.5)]), [1] * 6, "D_3", "D_3h"),                 # prism
    (np.vstack([_ring(3, 0.5), _ring(3, -0.5, np.pi / 3)]), [1] * 6, "D_3", "D_3d"),      # antiprism
    (np.vstack([_ring(3, 0.5), _ring(3, -0.5, 0.4)]), [1] * 6, "D_3", "D_3"),             # twisted: chiral
    (np.vstack([_ring(4, 0.0), [[0, 0, 1], [0, 0, -1]]]), [1, 1, 1, 1, 2, 1], "C_4", "C_4v"),
    (np.vstack([_ring(5, 0.3), _ring(5, -0.6, 0.2)]), [1] * 10, "C_5", "C_5"),
    (np.vstack([_ring(2, 0.4), [[0, 0, -1]]]), [1, 1, 2], "C_2", "C_2v"),
    (np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0.2]]), [1, 2, 3], "C_1", "C_1"),
    (np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]]), [1, 2, 2], "C_1", "C_s"),
    (np.array([[1, 0.2, 0.3], [0.1, 1, -0.4], [0.3, -0.5, 1]] * 2) * np.repeat([[1], [-1]], 3, axis=0),
     [1, 2, 3, 1, 2, 3], "C_1", "C_i"),                                                    # three ± pairs
    (np.vstack([_ring(4, 0.5)[[0, 2]], _ring(4, -0.5)[[1, 3]],
                _ring(4, 0.3, 0.35)[[0, 2]], _ring(4, -0.3, 0.35)[[1, 3]]]), [1] * 8, "C_2", "S_4"),
    (np.vstack([_ring(2, 0.5), _ring(2, -0.5), _ring(2, 0.3, 0.35), _ring(2, -0.3, 0.35)]), [1] * 8,
     "C_2", "C_2h"),
    (np.unique([(v[0] * a, v[1] * b, v[2] * c) for v in ((0, 1, 2), (1, 2, 0), (2, 0, 1))
                for a in (1, -1) for b in (1, -1) for c in (1, -1)], axis=0), [1] * 12, "T", "T_h"),  # pyritohedron
])
def test_point_group_of_simple_sets(points, labels, rotation, full):
    group = d.point_group(points, labels)
    assert (group["rotation_group"], group["group"]) == (rotation, full)
