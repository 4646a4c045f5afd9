"""Shape spectroscopy: a_lm, Q_l, W_l (fem_shells.shapes.spectroscopy, fem_shells.shapes.platonic)."""

import math

import numpy as np
import pytest
import scipy.special
from scipy.spatial.transform import Rotation

from fem_shells.shapes import platonic as pl
from fem_shells.shapes import spectroscopy as sp

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast

RNG_SEED = 20240607


def real_shape_vector(rng, l):
    """Random a_l of a real function: a_{-m} = (-1)^m conj(a_m)."""
    a = np.zeros(2 * l + 1, dtype=complex)
    a[l] = rng.normal()
    for m in range(1, l + 1):
        a[l + m] = rng.normal() + 1j * rng.normal()
        a[l - m] = (-1) ** m * np.conj(a[l + m])
    return a


def real_ylm(l, m, dirs):
    """√2 Re Y_lm (orthonormal real harmonic) at unit directions."""
    theta = np.arccos(np.clip(dirs[:, 2], -1, 1))
    phi = np.arctan2(dirs[:, 1], dirs[:, 0])
    y = sp.sph_harm_cs(l, m, theta, phi)
    return y.real if m == 0 else math.sqrt(2) * y.real


def assert_same_spectrum(s1, s2, tol=1e-10):
    assert s1["l"] == s2["l"]
    np.testing.assert_allclose(s1["Q"], s2["Q"], rtol=0, atol=tol)
    for w1, w2 in zip(s1["W"], s2["W"]):
        assert (w1 is None) == (w2 is None)
        if w1 is not None:
            assert abs(w1 - w2) < tol


# ---------------------------------------------------------------- building blocks

def test_wigner3j_against_sympy_and_closed_forms():
    import sympy.physics.wigner as wigner
    rng = np.random.default_rng(RNG_SEED)
    cases = [(1, 1, 0, 0, 0, 0), (2, 2, 2, 0, 0, 0), (6, 6, 6, 0, 5, -5),
             (12, 12, 12, 3, -7, 4), (3, 3, 3, 1, 0, -1)]
    for _ in range(40):
        l = int(rng.integers(0, 13))
        m1, m2 = (int(x) for x in rng.integers(-l, l + 1, size=2))
        cases.append((l, l, l, m1, m2, -m1 - m2))
    for c in cases:
        assert abs(sp.wigner3j(*c) - float(wigner.wigner_3j(*c))) < 1e-15
    assert sp.wigner3j(1, 1, 0, 0, 0, 0) == pytest.approx(-1 / math.sqrt(3), rel=4e-16)
    assert sp.wigner3j(2, 2, 2, 0, 0, 0) == pytest.approx(-math.sqrt(2 / 35), rel=4e-16)
    assert sp.wigner3j(3, 3, 3, 0, 0, 0) == 0.0          # odd l: (l l l; 0 0 0) = 0
    assert sp.wigner3j(2, 2, 2, 1, 1, -1) == 0.0         # m1+m2+m3 != 0


def scipy_ylm(l, m, theta, phi):
    """scipy's Y_lm(θ polar, φ azimuth): sph_harm_y since scipy 1.15 (sph_harm gone in 1.17)."""
    if hasattr(scipy.special, "sph_harm_y"):
        return scipy.special.sph_harm_y(l, m, theta, phi)
    return scipy.special.sph_harm(m, l, phi, theta)


def test_sph_harm_matches_scipy_and_is_orthonormal():
    rng = np.random.default_rng(RNG_SEED)
    theta, phi = np.arccos(rng.uniform(-1, 1, 50)), rng.uniform(0, 2 * np.pi, 50)
    for l in range(13):
        for m in range(-l, l + 1):
            ref = scipy_ylm(l, m, theta, phi)
            np.testing.assert_allclose(sp.sph_harm_cs(l, m, theta, phi), ref,
                                       rtol=0, atol=1e-12)
    dirs, w = sp.sphere_grid(13)                                # exact for l+l' <= 25
    ones = sp.alm_samples(dirs, w * sp.sph_harm_cs(12, 7, np.arccos(dirs[:, 2]),
                                                    np.arctan2(dirs[:, 1], dirs[:, 0])), 12)
    for l, a in enumerate(ones):
        expect = np.zeros(2 * l + 1)
        if l == 12:
            expect[12 + 7] = 1.0
        np.testing.assert_allclose(a, expect, rtol=0, atol=1e-13)


def test_odd_l_triple_sum_cancels():
    """(l l l; m1 m2 m3) is odd under exchange of two columns for odd l."""
    rng = np.random.default_rng(RNG_SEED)
    for l in (1, 3, 5, 7, 9, 11):
        assert abs(sp.wl_value(l, real_shape_vector(rng, l))) < 1e-15
        s = sp.spectrum([np.array([1.0])] + [real_shape_vector(rng, k) for k in range(1, 13)])
        assert s["W"][l] == 0.0
        assert s["W"][l + 1] != 0.0


# ---------------------------------------------------------------- invariance

def test_rotations_scalings_translations_leave_invariants_unchanged():
    rng = np.random.default_rng(RNG_SEED)
    x, cells = pl.icosphere(2)
    deformed = x * (1 + 0.1 * rng.standard_normal((len(x), 1)))
    cloud = rng.standard_normal((300, 3)) * [1.0, 0.8, 1.3] + 0.2
    solid_pts, solid_tri = pl.split_triangles(*pl.solid("tetrahedron"), 2)
    base_mesh = sp.spectrum_of_mesh(x, cells, deformed - x)
    base_vertex = sp.spectrum(sp.alm_vertex(cloud))
    base_solid = sp.spectrum(sp.alm_surface(None, solid_tri, solid_pts, quadrature=8,
                                            weights="solid_angle"))
    for rot in Rotation.random(3, random_state=RNG_SEED):
        scale, shift = rng.uniform(0.2, 5.0), rng.normal(size=3)
        move = lambda p: scale * rot.apply(p) + shift  # noqa: E731
        assert_same_spectrum(base_mesh, sp.spectrum_of_mesh(x, cells, move(deformed) - x))
        assert_same_spectrum(base_vertex, sp.spectrum(sp.alm_vertex(move(cloud))))
        assert_same_spectrum(base_solid, sp.spectrum(sp.alm_surface(
            None, solid_tri, move(solid_pts), quadrature=8, weights="solid_angle")))


# ---------------------------------------------------------------- analytic shapes

@pytest.mark.parametrize("l", [2, 3, 4, 6, 11])
def test_axisymmetric_mode_closed_form(l):
    """r = R(1 + ε Y_l0): a_00 = R√(4π), Q_l = ε/√(4π(2l+1)), W_l = (l l l; 0 0 0)."""
    big_r, eps = 2.5, 0.3
    alm = sp.alm_radial(lambda d: big_r * (1 + eps * real_ylm(l, 0, d)), 12, n=16)
    q, w = sp.invariants(alm)
    assert alm[0][0].real == pytest.approx(big_r * math.sqrt(4 * math.pi), rel=1e-14)
    assert q[l] == pytest.approx(eps / math.sqrt(4 * math.pi * (2 * l + 1)), rel=1e-13)
    assert max(q[k] for k in range(1, 13) if k != l) < 1e-14
    if l == 2:   # prolate (ε > 0): W_2 = -√(2/35) < 0
        assert w[2] == pytest.approx(-math.sqrt(2 / 35), abs=1e-13)
    assert w[l] == pytest.approx(sp.wigner3j(l, l, l, 0, 0, 0), abs=1e-13)


@pytest.mark.parametrize("l,m,c", [(4, 2, 0.7), (6, 5, -1.3), (3, 1, 2.0)])
def test_two_mode_closed_form(l, m, c):
    """r = R(1 + ε(Y_l0 + c √2 Re Y_lm)): Q_l = ε √((1+c²)/(4π(2l+1)))."""
    big_r, eps = 1.7, 0.1
    alm = sp.alm_radial(lambda d: big_r * (1 + eps * (real_ylm(l, 0, d) + c * real_ylm(l, m, d))),
                        12, n=16)
    q, _ = sp.invariants(alm)
    assert q[l] == pytest.approx(eps * math.sqrt((1 + c * c) / (4 * math.pi * (2 * l + 1))),
                                 rel=1e-13)
    assert abs(alm[l][l + m]) == pytest.approx(big_r * eps * abs(c) / math.sqrt(2), rel=1e-13)


def test_mesh_of_analytic_shape_converges_to_closed_form():
    """Radial r = 1 + ε Y_40 on P1 icospheres: Q_4 error falls as h² (ratio 4)."""
    eps = 0.2
    err = []
    for level in (3, 4, 5):
        x, cells = pl.icosphere(level)
        r = 1 + eps * real_ylm(4, 0, x)
        q = sp.spectrum_of_mesh(x, cells, x * (r - 1)[:, None])["Q"][4]
        err.append(abs(q - eps / math.sqrt(36 * math.pi)))
    ratios = np.array(err[:-1]) / np.array(err[1:])
    assert np.all((ratios > 3.6) & (ratios < 4.4))


def fitted_rate(levels, q):
    """Slope of -log Q against log(1/h) with h ∝ 2^-level."""
    return -np.polyfit(np.array(levels) * math.log(2), np.log(q), 1)[0]


def test_sphere_mesh_asphericity_falls_at_geometric_rate():
    """Flat P1 triangles inscribed in the unit sphere: Q_l (l > 0) ~ h².

    An icosphere keeps icosahedral symmetry (as does the symmetric rule), so
    Q_l vanishes to rounding except l = 6, 10, 12 (the icosahedral ones)."""
    levels = (3, 4, 5, 6)
    q = np.array([sp.spectrum_of_mesh(*pl.icosphere(k))["Q"] for k in levels])
    for l in (6, 10):
        assert abs(fitted_rate(levels, q[:, l]) - 2) < 0.1
    assert abs(fitted_rate(levels[1:], q[1:, 12]) - 2) < 0.1
    others = [l for l in range(1, 13) if l not in (6, 10, 12)]
    assert np.max(q[:, others]) < 1e-13


def test_p2_sphere_mesh_converges_at_fourth_order():
    """Isoparametric P2 triangles: Q_6 falls as h⁴."""
    levels = (2, 3, 4)
    q6 = [sp.spectrum_of_mesh(*pl.icosphere(k, p2=True))["Q"][6] for k in levels]
    assert abs(fitted_rate(levels, q6) - 4) < 0.25


@pytest.mark.parametrize("p2", [False, True])
def test_tangential_sliding_of_nodes_leaves_sphere_spherical(p2):
    """Nodes slid along a unit sphere (same shape): solid-angle weights still
    see a sphere (Q_l at the mesh level, < 1e-5 at level 4 where the unslid
    mesh has Q_6 ~ 3e-5 (P1)); reference-area weights count the sliding."""
    x, cells = pl.icosphere(4 if not p2 else 3, p2)
    phi = x + 0.1 * (np.array([0, 0, 1.0]) - x[:, 2:3] * x)
    phi /= np.linalg.norm(phi, axis=1)[:, None]
    q = sp.spectrum_of_mesh(x, cells, phi - x)["Q"]
    assert max(q[1:6]) < 1e-5
    q_ref = sp.spectrum_of_mesh(x, cells, phi - x, weights="reference")["Q"]
    assert q_ref[1] > 1e-2


def test_p2_edge_order_is_detected():
    x, cells = pl.icosphere(2, p2=True)
    u = 0.05 * np.sin(3 * x[:, [1, 2, 0]])
    dolfinx_order = cells[:, [0, 1, 2, 4, 5, 3]]    # edge k opposite vertex k
    assert_same_spectrum(sp.spectrum_of_mesh(x, cells, u),
                         sp.spectrum_of_mesh(x, dolfinx_order, u), tol=1e-14)


# ---------------------------------------------------------------- Platonic solids

def align(axis):
    """A rotation taking `axis` to +z (about the axis ẑ × axis)."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.cross(axis, [0, 0, 1])
    if np.linalg.norm(k) < 1e-14:
        return Rotation.identity()
    return Rotation.from_rotvec(k / np.linalg.norm(k) * math.acos(axis[2]))


def test_solid_surface_faces_agree_with_radial_function_grid():
    """Face-by-face exact integration vs ray–plane r(Ω) on a Gauss grid (kinks
    make the grid converge as n^-2: 1e-5 relative at n = 300)."""
    for name in ("tetrahedron", "icosahedron"):
        faces = pl.solid_alm(name, "surface")
        grid = sp.alm_radial(lambda d: pl.radial_function(name, d), 12, n=300)
        scale = faces[0][0].real
        assert max(np.max(np.abs(a - b)) for a, b in zip(faces, grid)) / scale < 1e-5


def test_solid_surface_converged():
    for name in pl.SOLIDS:
        a = pl.solid_alm(name, "surface")
        b = pl.solid_alm(name, "surface", order=24, split=6)
        assert max(np.max(np.abs(x - y)) for x, y in zip(a, b)) < 1e-12


def test_icosahedral_and_cubic_coefficient_ratios():
    """5-fold axis on z: only a_6^0, a_6^{±5}, (a_6^0)² = 11/7 |a_6^5|²;
    4-fold axis on z: only a_4^0, a_4^{±4}, (a_4^0)² = 14/5 |a_4^4|²."""
    for name, axis, l, m, ratio in (("icosahedron", pl.vertices("icosahedron")[0], 6, 5, 11 / 7),
                                    ("cube", [0, 0, 1], 4, 4, 14 / 5)):
        v, tri = pl.solid(name)
        pts, sub = pl.split_triangles(align(axis).apply(v), tri, 4)
        for a in (sp.alm_surface(None, sub, pts, quadrature=16, weights="solid_angle")[l],
                  sp.alm_vertex(align(axis).apply(v), l)[l]):
            others = [k for k in range(-l, l + 1) if k not in (0, m, -m)]
            assert np.max(np.abs(a[np.array(others) + l])) < 1e-12 * abs(a[l])
            assert a[l].real ** 2 / abs(a[l + m]) ** 2 == pytest.approx(ratio, rel=1e-11)


def test_icosahedral_w6_and_cubic_w4_are_extremal():
    """Steinhardt, Nelson, Ronchetti: the icosahedral a_6 maximises |W_6|, the cubic a_4
    maximises |W_4|: 3000 random real l-vectors stay below (the optimisation that finds the
    extremum is analyses/landau.py's wl_extremum, tested in tests/test_landau.py)."""
    rng = np.random.default_rng(RNG_SEED)
    for name, l in (("icosahedron", 6), ("cube", 4)):
        w = pl.solid_spectrum(name)["W"][l]
        trials = [abs(sp.wl_value(l, real_shape_vector(rng, l))) for _ in range(3000)]
        assert max(trials) < abs(w)


def lowest_nonzero_w(s):
    return next((l, w) for l, w in zip(s["l"], s["W"]) if l > 0 and w)


@pytest.mark.parametrize("a,b,l", [("icosahedron", "dodecahedron", 6), ("octahedron", "cube", 4)])
def test_dual_solids_have_opposite_lowest_w(a, b, l):
    """Same symmetry group, so the same |W_l|; the sign of the lowest non-zero
    W_l of the surface tells a solid from its dual."""
    (la, wa), (lb, wb) = (lowest_nonzero_w(pl.solid_spectrum(n, "surface")) for n in (a, b))
    assert la == lb == l
    assert wa * wb < 0
    assert abs(wa) == pytest.approx(abs(wb), abs=1e-12)


def test_tetrahedron_even_l_vertex_invariants_equal_cube():
    """Cube vertices = tetrahedron ∪ its inversion, and Y_lm(-Ω) = Y_lm(Ω) for even l."""
    t, c = (pl.solid_spectrum(n, "vertex") for n in ("tetrahedron", "cube"))
    for l in range(2, 13, 2):
        assert t["Q"][l] == pytest.approx(c["Q"][l], abs=1e-13)   # a_l and a_00 both halve
        assert (t["W"][l] is None) == (c["W"][l] is None)
        if t["W"][l] is not None:
            assert t["W"][l] == pytest.approx(c["W"][l], abs=1e-12)


# ---------------------------------------------------------------- files

def test_shape_spectrum_from_vtu_and_results_directory(tmp_path, monkeypatch):
    meshio = pytest.importorskip("meshio")
    monkeypatch.chdir(tmp_path)   # meshio's TimeSeriesWriter puts the .h5 in the cwd
    x, cells = pl.icosphere(2)
    u1 = 0.1 * x * real_ylm(6, 3, x)[:, None]
    u2 = 0.1 * x * real_ylm(4, 0, x)[:, None]
    meshio.write(tmp_path / "s.vtu", meshio.Mesh(x, [("triangle", cells)],
                                                 point_data={"displacement": u1}))
    assert_same_spectrum(sp.shape_spectrum_from_file(tmp_path / "s.vtu"),
                         sp.spectrum_of_mesh(x, cells, u1), tol=1e-14)
    with meshio.xdmf.TimeSeriesWriter(str(tmp_path / "shape.xdmf")) as writer:
        writer.write_points_cells(x, [("triangle", cells)])
        for t, u in ((0.0, u1), (1.0, u2)):
            writer.write_data(t, point_data={"displacement": u})
    for index, u in ((0, u1), (-1, u2)):
        assert_same_spectrum(sp.shape_spectrum_from_file(tmp_path, index=index),
                             sp.spectrum_of_mesh(x, cells, u), tol=1e-14)


@pytest.mark.parametrize("degree", [1, 2])
def test_shape_spectrum_from_dolfinx_xdmf(tmp_path, degree):
    """dolfinx write_mesh + write_function("displacement") round trip, P1 and
    P2 (dolfinx's in-memory P2 edge order, VTK order in the file)."""
    dolfinx = pytest.importorskip("dolfinx")
    import dolfinx.fem
    import dolfinx.io
    from mpi4py import MPI

    from fem_shells import compat

    x, cells = pl.icosphere(2, p2=degree == 2)
    if degree == 2:
        cells = cells[:, [0, 1, 2, 4, 5, 3]]          # dolfinx: edge k opposite vertex k
    mesh = compat.create_mesh(MPI.COMM_SELF, cells, x, compat.ufl_mesh({1: 2, 2: 9}[degree]))
    u = dolfinx.fem.Function(compat.lagrange_space(mesh, degree, 3),
                             name="displacement")
    u.interpolate(lambda X: 0.1 * X * np.sin(3 * X[0]))
    with dolfinx.io.XDMFFile(MPI.COMM_SELF, str(tmp_path / "shape.xdmf"), "w") as f:
        f.write_mesh(mesh)
        f.write_function(u, 0.0)
    expect = sp.spectrum_of_mesh(x, cells, 0.1 * x * np.sin(3 * x[:, :1]))
    in_memory = sp.spectrum_of_mesh(mesh.geometry.x, compat.geometry_dofmap(mesh),
                                    u.x.array.reshape(-1, 3))
    # node renumbering changes the summation order: rounding ~1e-16 in a_lm,
    # amplified in W_l by 1/Q_l (Q_l down to ~1e-4 here)
    assert_same_spectrum(in_memory, expect, tol=1e-11)
    assert_same_spectrum(sp.shape_spectrum_from_file(tmp_path), expect, tol=1e-11)


def test_mesh_noise_floor_hides_w_of_a_round_state_only():
    """A uniformly scaled discrete sphere has the mesh's own Q_l: every W_l (l > 0) is
    undefined; an l = 4 bump of 1e-3 stands far above that floor and W_4 is reported."""
    x, cells = pl.icosphere(3, p2=True)
    round_state = sp.spectrum_of_mesh(x, cells, 0.1 * x)
    assert all(w is None for w in round_state["W"][1:])
    r = np.linalg.norm(x, axis=1)
    bump = 1e-3 * np.real(sp.sph_harm_cs(4, 0, np.arccos(x[:, 2] / r), np.arctan2(x[:, 1], x[:, 0])))
    bumped = sp.spectrum_of_mesh(x, cells, x * bump[:, None])
    assert bumped["W"][4] is not None and abs(bumped["W"][4]) > 0.1
