"""The shape classifier on shapes whose class geometry fixes: a sphere, the five ideal
solids (an icosphere projected radially onto each, randomly rotated), rounded solids
on either side of the spherical threshold, and a sphere with one dimple."""
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from fem_shells.shapes import classify, platonic
from fem_shells.shapes.spectroscopy import alm_surface, spectrum_of_mesh

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast

SPHERE, TRIANGLES = platonic.icosphere(4)  # 5120 flat triangles, edge ≈ 0.06 R


def _classify(radius):
    """Class of the surface r(Ω) = radius at the icosphere's nodes."""
    sp = spectrum_of_mesh(SPHERE * np.asarray(radius)[:, None], TRIANGLES, lmax=classify.LMAX)
    return classify.classify(sp["Q"], sp["W"])


def _solid_radius(name, seed=1):
    rotation = Rotation.random(random_state=seed).as_matrix()
    return platonic.radial_function(name, SPHERE @ rotation)


def test_sphere_is_spherical():
    c = _classify(np.ones(len(SPHERE)))
    assert c["class"] == "spherical" and c["solid"] is None
    assert c["asphericity"] < 1e-6  # flat facets of the icosphere only: O(h⁴)


@pytest.mark.parametrize("name", platonic.SOLIDS)
def test_ideal_solid_is_polyhedral_and_named(name):
    c = _classify(_solid_radius(name))
    assert c["class"] == "polyhedral" and c["solid"] == name
    ref = classify.reference(name)
    assert c["asphericity"] == pytest.approx(ref.asphericity, rel=0.05)  # the icosphere cuts the edges
    assert c["W"] == pytest.approx(ref.fingerprint_w, abs=1e-3)


def test_rounded_icosahedron_crosses_the_spherical_threshold_where_asphericity_says():
    """r_t = 1 − t + t r_ico: a_lm (l ≥ 1) scale by t and a₀₀ = (1−t)√(4π) + t a₀₀(1), so
    A(t) = t² A(1) a₀₀(1)² / a₀₀(t)²; the class turns polyhedral at A(t*) = SPHERICAL_FRACTION A_ico."""
    r = _solid_radius("icosahedron")
    a00 = alm_surface(None, TRIANGLES, SPHERE * r[:, None], lmax=0)[0][0].real
    a1 = _classify(r)["asphericity"]

    def predicted(t):
        return t**2 * a1 * a00**2 / ((1 - t) * np.sqrt(4 * np.pi) + t * a00) ** 2

    threshold = classify.SPHERICAL_FRACTION * classify.reference("icosahedron").asphericity
    t_star = brentq(lambda t: predicted(t) - threshold, 1e-3, 1.0)
    for t, expected in ((0.9 * t_star, "spherical"), (1.1 * t_star, "polyhedral")):
        c = _classify(1 - t + t * r)
        assert c["asphericity"] == pytest.approx(predicted(t), rel=1e-2)
        assert c["class"] == expected
        assert c["solid"] == ("icosahedron" if expected == "polyhedral" else None)


def test_sphere_with_one_dimple_is_buckled():
    theta = np.arccos(SPHERE[:, 2])
    c = _classify(1 - 0.3 * np.exp(-(theta / 0.6) ** 2))
    assert c["class"] == "buckled" and c["solid"] is None
    assert c["dominant_l"] == 2 and c["pattern"] < classify.PATTERN_MATCH


def test_rotation_does_not_change_the_class():
    for seed in (2, 3):
        assert _classify(_solid_radius("cube", seed))["solid"] == "cube"


def test_too_few_l_refused():
    with pytest.raises(ValueError, match="up to l = 12"):
        classify.classify([1.0] + [0.0] * 6, [None] * 7)
