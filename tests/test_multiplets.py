"""Leaving a multiple bifurcation along a ray: the constrained solve and the ray search of
fem_shells.solvers.multiplets against the exact rays and loads of a D₃-symmetric double
bifurcation (tests/d3_problem.py), and the zonal combination of a rotated sphere multiplet
against Y_l0 computed from the harmonics themselves."""
import math

import numpy as np
import pytest
from d3_problem import D3Problem, exact_multiplier, exact_pressure
from scipy.spatial.transform import Rotation

from fem_shells.shapes.spectroscopy import real_spherical_harmonics
from fem_shells.shapes.symmetry import axial_rays
from fem_shells.solvers.multiplets import pattern_ray, ray_point, refine_ray

pytestmark = pytest.mark.fast


def _critical(problem):
    """The bifurcation point (w, x, y) = (1, 0, 0), p* = 1, and its modes e_x, e_y."""
    base = problem.state_vector.duplicate()
    base.setArray([1.0, 0.0, 0.0])
    modes = []
    for i in (1, 2):
        e = base.duplicate()
        e.set(0.0)
        e.setValue(i, 1.0)
        e.assemble()
        modes.append(e)
    return base, modes


def _at(problem, base, modes, theta, eps):
    a = np.array([math.cos(theta), math.sin(theta)])
    base.copy(problem.state_vector)
    for c, phi in zip(a, modes):
        problem.state_vector.axpy(eps * c, phi)
    problem.pressure.value = 1.0
    return a, ray_point(problem, base, modes, a, eps, atol=1e-13)


@pytest.mark.parametrize("theta", [0.0, 0.3, math.pi / 3, 2.0])
def test_constrained_point_has_the_exact_load_and_multiplier(theta):
    """p(ε, θ) = 1 + c ε cos 3θ + (b − ½) ε² and |μ| = |c| ε² |sin 3θ|, exactly, on and off the rays."""
    problem = D3Problem()
    base, modes = _critical(problem)
    eps = 0.1
    a, info = _at(problem, base, modes, theta, eps)
    assert info["pressure"] == pytest.approx(exact_pressure(eps, theta), abs=1e-12)
    assert info["multiplier"] == pytest.approx(exact_multiplier(eps, theta), abs=1e-12)
    assert abs(a @ np.array(info["multipliers"])) < 1e-14
    w, x, y = problem.values()
    assert (x, y) == pytest.approx((eps * a[0], eps * a[1]), abs=1e-14)
    assert w == pytest.approx(info["pressure"] + 0.5 * eps**2, abs=1e-12)


@pytest.mark.parametrize("start, ray", [(0.2, 0.0), (0.9, math.pi / 3), (-2.5, -2 * math.pi / 3)])
def test_ray_search_finds_the_nearest_exact_ray(start, ray):
    """From a start within π/6 of a ray the search lands on it (the six rays θ = nπ/3)."""
    problem = D3Problem()
    base, modes = _critical(problem)

    def multipliers(a):
        return _at(problem, base, modes, math.atan2(a[1], a[0]), 0.1)[1]["multipliers"]

    a, mu, its = refine_ray(multipliers, [math.cos(start), math.sin(start)], tol=1e-12)
    assert math.atan2(a[1], a[0]) == pytest.approx(ray, abs=1e-9)
    assert its <= 6


@pytest.mark.parametrize("group", ["C∞v", "D5h", "D2d"])
def test_pattern_ray_of_a_rotated_multiplet(group):
    """Modes that span level l in a rotated frame (the harmonics of rotated directions,
    mixed by a random orthogonal matrix): the combination for an axial ray's pattern (the
    zonal Y_l0, and two with finite isotropy) gives that pattern exactly, with its sign."""
    l = 5
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(4000, 3))
    pts /= np.linalg.norm(pts, axis=1)[:, None]
    rot = Rotation.from_rotvec([0.3, -0.7, 0.5])
    Y = real_spherical_harmonics(l, pts)[:, l * l:]
    Yrot = real_spherical_harmonics(l, rot.apply(pts))[:, l * l:]
    q, _ = np.linalg.qr(rng.normal(size=(2 * l + 1, 2 * l + 1)))
    modes = Yrot @ q                                         # 11 fields spanning level l
    # their coefficients on Y_lm by least squares on the sample (exact: both span level l)
    coefficients = np.linalg.lstsq(Y, modes, rcond=None)[0].T
    target = -{r.group: r.ray for r in axial_rays(l)}[group]
    a, share = pattern_ray(coefficients, target)
    field, pattern = modes @ a, Y @ target
    assert share == pytest.approx(1.0, abs=1e-12)
    assert field @ pattern / (np.linalg.norm(field) * np.linalg.norm(pattern)) == pytest.approx(1.0, abs=1e-12)
