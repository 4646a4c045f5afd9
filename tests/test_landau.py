"""The Landau picture's pieces against mathematics that fixes them.

* The cubic invariant W_l of a pure l-mode is extremal at the Platonic symmetries: min W_4
  is the cube's, max W_4 the octahedron's, min W_6 the icosahedron's, max W_6 the
  dodecahedron's, each solid's W_l computed from its geometry (platonic.solid_spectrum), the
  extremum by optimisation over all 2l+1 real coefficients.
* The single-mode expansion's fit recovers the coefficients of exact equilibria
  p A = α A + β A² + δ A³ − h, and its fold is the analytic one (cubic: A* = √(−h/β),
  p* = α + 2β A*).
* The coupling invariant C_{l,l,l'} is rotation invariant (the shape sampled turned by a
  random rotation) and C_{l,l,l} = W_l A_l³.
"""
import math

import numpy as np
import pytest

from fem_shells.analyses.landau import (amplitudes, cubic_invariant, fit_landau, landau_fold, landau_pressure,
                                        real_shape_alm, wl_extremum)
from fem_shells.shapes.platonic import solid_spectrum
from fem_shells.shapes.spectroscopy import alm_radial, sph_harm_cs, wl_value

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast


@pytest.mark.parametrize("l, minimum, maximum", [(4, "cube", "octahedron"), (6, "icosahedron", "dodecahedron")])
def test_wl_extrema_are_the_platonic_solids(l, minimum, maximum):
    w_min, b = wl_extremum(l)
    assert abs(w_min - solid_spectrum(minimum)["W"][l]) < 1e-6
    assert abs(-w_min - solid_spectrum(maximum)["W"][l]) < 1e-6
    assert abs(wl_value(l, real_shape_alm(l, np.asarray(b))) - w_min) < 1e-12     # the returned shape has it


def test_real_shape_alm_is_the_spectrum_of_the_real_function():
    """a_lm of Σ_m b_m S_lm, sampled and projected, equal real_shape_alm's (S_lm from Y_lm)."""
    l, b = 3, np.array([0.3, -0.7, 0.2, 0.5, -0.1, 0.4, 0.9])

    def r(dirs):
        theta, phi = np.arccos(np.clip(dirs[:, 2], -1, 1)), np.arctan2(dirs[:, 1], dirs[:, 0])
        f = b[l] * sph_harm_cs(l, 0, theta, phi).real
        for m in range(1, l + 1):
            y = sph_harm_cs(l, m, theta, phi)
            f = f + math.sqrt(2) * (b[l + m] * y.real - b[l - m] * y.imag)
        return f

    a = alm_radial(r, lmax=l, n=32)[l]
    assert np.allclose(a, real_shape_alm(l, b), atol=1e-12)
    assert abs(np.linalg.norm(a) - np.linalg.norm(b)) < 1e-12


@pytest.mark.parametrize("quartic", [False, True])
def test_fit_recovers_exact_landau_equilibria_and_their_fold(quartic):
    exact = {"alpha": 1.3, "beta": -2.0, "delta": 0.7 if quartic else 0.0, "h": 0.02}
    A = np.linspace(0.02, 0.08, 15)
    p = landau_pressure(exact, A)
    fit = fit_landau(A, p, quartic)
    for k in exact:
        assert abs(fit[k] - exact[k]) < 1e-9 * max(1.0, abs(exact[k]))
    assert fit["rms"] < 1e-12
    fold = landau_fold(fit, above=A[0])
    if not quartic:
        a_star = math.sqrt(-exact["h"] / exact["beta"])
        assert abs(fold["amplitude"] - a_star) < 1e-9
        assert abs(fold["pressure"] - (exact["alpha"] + 2 * exact["beta"] * a_star)) < 1e-9
    a = fold["amplitude"]
    dpda = exact["beta"] + 2 * exact["delta"] * a + exact["h"] / a ** 2
    assert abs(dpda) < 1e-9
    assert all(landau_pressure(exact, a + s) < fold["pressure"] for s in (-1e-3, 1e-3))   # a maximum


def _shape(rotation):
    """r(x̂) = 1 + 0.05 (Y_4-like + Y_6-like real bumps) of the turned direction R x̂."""
    def r(dirs):
        d = dirs @ rotation.T
        x, y, z = d[:, 0], d[:, 1], d[:, 2]
        return 1 + 0.05 * (x ** 4 + y ** 4 + z ** 4 - 0.6) + 0.03 * (x ** 2 * y ** 2 * z ** 2) + 0.02 * x * y ** 3
    return r


def test_coupling_invariants_are_rotation_invariant():
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    a = alm_radial(_shape(np.eye(3)), lmax=8, n=64)
    b = alm_radial(_shape(q), lmax=8, n=64)
    A = amplitudes(a)
    assert np.allclose(A, amplitudes(b), atol=1e-12)
    for l, lp in [(4, 4), (4, 2), (4, 6), (6, 4), (6, 6), (2, 4)]:
        scale = A[l] ** 2 * A[lp]                   # the natural size of C_{l,l,l'}
        ca, cb = cubic_invariant(a, l, lp), cubic_invariant(b, l, lp)
        assert abs(ca) > 1e-3 * scale, (l, lp)    # not a zero-equals-zero check
        assert abs(ca - cb) < 1e-9 * scale, (l, lp, ca, cb)
    for l in (4, 6):
        assert abs(cubic_invariant(a, l, l) - wl_value(l, a[l]) * amplitudes(a)[l] ** 3) < 1e-14


def test_landau_picture_of_an_exact_loop():
    """A synthetic loop: pure icosahedral l = 6 shapes on the exact equilibria of a quartic
    expansion up to its fold, then a jump onto shapes with an l = 2 part. The picture finds
    l = 6, fits the expansion back (its fold exact), no mode coupling before the jump and its
    onset right after it."""
    from fem_shells.analyses.landau import landau_picture
    from fem_shells.shapes.platonic import solid_alm

    e6 = solid_alm("icosahedron", lmax=6)[6]
    e6 = e6 / np.linalg.norm(e6)
    e2 = real_shape_alm(2, np.array([0.0, 0.0, 1.0, 0.0, 0.0]))            # axisymmetric l = 2
    exact = {"alpha": 12.0, "beta": -100.0, "delta": 200.0, "h": 0.25}
    fold = landau_fold(exact, above=0.0)
    amps = np.linspace(0.025, 0.98 * fold["amplitude"], 20)

    e4 = solid_alm("cube", lmax=4)[4]
    e4 = e4 / np.linalg.norm(e4)

    def shape(a6, a2=0.0):
        alm = [np.zeros(2 * l + 1, dtype=complex) for l in range(7)]
        alm[0][0], alm[6], alm[2] = 1.0, a6 * e6, a2 * e2
        alm[4] = (0.001 + 0.1 * (a6 - 0.025)) * e4                       # an allowed mode that grows less
        return alm

    points = [{"pressure": float(landau_pressure(exact, a)), "alm": shape(a), "leg": 0, "total_energy": 0.0}
              for a in amps]
    points += [{"pressure": 0.5 * points[-1]["pressure"], "alm": shape(0.2, 0.05), "leg": 0, "total_energy": 0.0},
               {"pressure": 0.4 * points[-1]["pressure"], "alm": shape(0.2, 0.04), "leg": 1, "total_energy": 0.0}]
    jumps = [{"index_before": 19, "index_after": 20, "pressure": points[19]["pressure"]}]
    pic = landau_picture(points, jumps, allowed_l=[4, 6])
    assert pic["dominant_l"] == 6 and pic["branch_maximum"]["index"] == 19
    assert pic["loading"] == list(range(20))                            # up to the jump, not past it
    assert pic["branch_maximum"]["interior"] is False and pic["quartic"]["fold_error"] is None
    assert abs(pic["quartic"]["fold"]["pressure"] - fold["pressure"]) < 1e-9
    assert abs(pic["quartic"]["fold"]["amplitude"] - fold["amplitude"]) < 1e-9
    assert max(pic["symmetry_breaking"][:20]) < 1e-15
    assert pic["symmetry_breaking_onset"]["index"] == 20
    assert abs(pic["jumps"][0]["symmetry_breaking"][1] - 0.05) < 1e-12          # A_2 = |a_2| / a_00
    assert abs(pic["W_dominant"]["branch_maximum"] - solid_spectrum("icosahedron")["W"][6]) < 1e-9


def test_fold_is_the_maximum_not_a_minimum_before_it():
    """p(A) = α + βA + δA² − h/A with h < 0, δ < 0 falls, has a minimum, rises, has a maximum:
    the fold (the snap) is the maximum."""
    exact = {"alpha": 0.0, "beta": 20.0, "delta": -100.0, "h": -0.001}
    fold = landau_fold(exact, above=0.002)
    grid = np.linspace(0.002, 0.2, 99001)
    p = landau_pressure(exact, grid)
    i_min = int(np.argmin(p[grid < 0.05]))
    i = i_min + int(np.argmax(p[i_min:]))                      # the maximum after the minimum
    assert 0 < i_min and grid[i] > 0.05                         # both exist inside the grid
    assert abs(fold["amplitude"] - grid[i]) < 2e-6 and abs(fold["pressure"] - p[i]) < 1e-9


def test_landau_plot_of_a_short_loop_without_fits(tmp_path):
    """Three loading points: too few to fit either expansion; the picture and its plot still come."""
    from fem_shells.analyses.landau import landau_picture
    from fem_shells.io.plots import plot_landau

    e6 = np.asarray(solid_spectrum_alm6())
    points = [{"pressure": p, "alm": [np.array([1.0 + 0j])] + [np.zeros(2 * l + 1, complex) for l in range(1, 6)]
               + [a * e6], "leg": 0, "total_energy": p} for p, a in ((0.0, 0.01), (0.1, 0.011), (0.2, 0.012))]
    pic = landau_picture(points, [], allowed_l=[6])
    assert pic["cubic"] is None and pic["quartic"] is None
    assert plot_landau(pic, points, tmp_path / "landau.png").stat().st_size > 10_000


def solid_spectrum_alm6():
    from fem_shells.shapes.platonic import solid_alm

    e6 = solid_alm("icosahedron", lmax=6)[6]
    return e6 / np.linalg.norm(e6)
