"""The point groups' action on one level of spherical harmonics (fem_shells.shapes.symmetry)
against the character formula, the axial rays against the zonal harmonic, and the energy
order of the branches along them (fem_shells.analyses.path.lowest_energy_branch)."""
import math

import numpy as np
import pytest

from fem_shells.shapes.symmetry import axial_rays, fixed_space, group_elements, level_action, point_groups, rotation

pytestmark = pytest.mark.fast


def character(l, A):
    """χ_l(A) from the rotation angle of ±A alone: sin((2l+1)θ/2)/sin(θ/2), times (−1)^l for
    an improper A (A = −R, and −I acts as (−1)^l on level l)."""
    det = round(np.linalg.det(A))
    R = det * A
    theta = math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    chi = 2 * l + 1 if theta < 1e-9 else math.sin((2 * l + 1) * theta / 2) / math.sin(theta / 2)
    return chi * (det ** l)


@pytest.mark.parametrize("l", [2, 3, 4, 5])
def test_fixed_space_dimensions_equal_the_character_average(l):
    """dim Fix_l(H) = |H|⁻¹ Σ χ_l(h) for every finite point group listed (orders up to 120)."""
    for name, gens in point_groups(l + 1).items():
        if "∞" in name:
            continue
        elements = group_elements(gens)
        expected = sum(character(l, A) for A in elements) / len(elements)
        assert abs(expected - round(expected)) < 1e-9, name
        assert fixed_space(l, gens).shape[1] == round(expected), (name, len(elements))


def test_level_action_is_an_orthogonal_representation():
    """D(AB) = D(A) D(B) and D(A)ᵀD(A) = I (to round-off), improper elements included."""
    A, B = rotation((1, 2, 3), 0.7), -rotation((0, 1, 1), 2.1)
    for l in (1, 4, 7):
        DA, DB, DAB = level_action(l, A), level_action(l, B), level_action(l, A @ B)
        assert np.allclose(DAB, DA @ DB, atol=1e-11)
        assert np.allclose(DA.T @ DA, np.eye(2 * l + 1), atol=1e-11)


@pytest.mark.parametrize("l, group", [(5, "C∞v"), (4, "D∞h"), (3, "C∞v")])
def test_the_zonal_ray_is_axisymmetric_with_its_parity(l, group):
    """The zonal Y_l0 is a ray of every level, fixed by rotations about z and the vertical
    mirrors; by z → −z too for even l only (Y_l0(π − θ) = (−1)^l Y_l0(θ))."""
    rays = {r.group: r.ray for r in axial_rays(l)}
    e = np.zeros(2 * l + 1)
    e[l] = 1.0
    assert abs(rays[group] @ e) == pytest.approx(1.0, abs=1e-10)


def test_lowest_energy_branch_compares_at_a_common_control_value():
    """Three branches leaving the bifurcation v = V/V0 = 0.89 (U = 0, dU/dv = 0 there) upwards,
    each with U(v) a cubic and its points carrying U and dU/dv: at v = 0.90 (the end of their common range farthest
    from the bifurcation) the Hermite interpolant is exact, U = 3, 1, 2: order b, c, a, however
    sparse their points; with a branch that leaves downwards there is no common range, and the
    order is kept."""
    from fem_shells.analyses.path import lowest_energy_branch

    def branch(name, vs, c):
        u = lambda v: c * 1e4 * (v - 0.89) ** 2 + 1e5 * (v - 0.89) ** 3          # noqa: E731
        du = lambda v: 2e4 * c * (v - 0.89) + 3e5 * (v - 0.89) ** 2           # noqa: E731
        return {"symmetry": name, "points": [{"volume_ratio": v, "energy": u(v), "slope": du(v)} for v in vs]}

    start = {"volume_ratio": 0.89, "energy": 0.0, "slope": 0.0}
    # U(0.90) = c + 0.1, so c = 2.9, 0.9, 1.9 give 3, 1, 2
    up = [branch("a", [0.891, 0.90, 0.91], 2.9), branch("b", [0.895, 0.905], 0.9), branch("c", [0.90], 1.9)]
    ordered = lowest_energy_branch(up, "volume", start)
    assert [r["symmetry"] for r in ordered] == ["b", "c", "a"]
    assert [r["energy_compared"] for r in up] == pytest.approx([3.0, 1.0, 2.0], rel=1e-12)
    down = up + [{"symmetry": "d", "points": [{"volume_ratio": 0.88, "energy": 0.1, "slope": 0.0}]}]
    assert [r["symmetry"] for r in lowest_energy_branch(down, "volume", start)] == ["a", "b", "c", "d"]
