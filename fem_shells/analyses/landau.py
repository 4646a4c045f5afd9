"""The Landau picture of a traced loop: mode amplitudes, cubic invariants, a fitted expansion.

The paper (Elastic Platonic Shells, Eqs. for F_l and F_{l_i,l_j}) writes the free energy of
the buckling shell in the rotational invariants of its shape's coefficients a_lm. Along a
loop every state has a_lm (surface estimator, :mod:`fem_shells.shapes.spectroscopy`);
relative to a_00 (dimensionless):

    A_l          = (Σ_m |a_lm|²)^{1/2} / a_00                        amplitude of the l-mode
    C_{l, l, l'} = Σ_Ω (l l l'; m1 m2 m3) a_lm1 a_lm2 a_l'm3 / a_00³   cubic invariants

C_{l,l,l} = W_l A_l³ is the single-mode cubic term of F_l; C_{l,l,l'} (l' ≠ l) the mode
coupling F_{l,l'}, through which a large l-mode drives l' modes.

**Which symmetry the cubic term selects.** At fixed A_l the cubic term β_l W_l A_l³ is
extremal where W_l is: :func:`wl_extremum` finds min W_l over all real shapes (even l;
W_l(−a) = −W_l(a), so max = −min). For l = 4 the extrema are the cube (min) and the
octahedron (max), for l = 6 the icosahedron (min) and the dodecahedron (max)
(``tests/test_landau.py``, against the solids' W_l computed from their geometry); the sign
of β_l picks one of each dual pair.

**The single-mode expansion along the loading branch.** The defects' frozen field h makes
the rest shape faceted already (A ≠ 0 at p = 0), and the pressure p (units of p_c) lowers
the quadratic stiffness:

    F(A; p) = −h A + ½ (α − p) A² + ⅓ β A³ + ¼ δ A⁴

Its equilibria ∂F/∂A = 0,  p A = α A + β A² + δ A³ − h,  are linear in (α, β, δ, h): a
least-squares fit to the traced (A, p) of the dominant mode (:func:`fit_landau`, cubic:
δ = 0, or quartic). Its fold dp/dA = 0 is the snap under pressure control it predicts
(:func:`landau_fold`), compared with the branch's own pressure maximum.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.optimize import minimize

from fem_shells.shapes.spectroscopy import cubic_sum, wl_value


def amplitudes(alm: list[np.ndarray]) -> np.ndarray:
    """A_l = (Σ_m |a_lm|²)^{1/2} / a_00 for l = 0..lmax (A_0 = 1)."""
    a00 = alm[0][0].real
    return np.array([math.sqrt(float(np.sum(np.abs(a) ** 2))) / a00 for a in alm])


def cubic_invariant(alm: list[np.ndarray], l: int, lp: int) -> float:
    """C_{l,l,l'} = Re Σ (l l l'; m1 m2 m3) a_lm1 a_lm2 a_l'm3 / a_00³ (real for a real shape)."""
    return float(cubic_sum(alm[l], alm[lp]).real / alm[0][0].real ** 3)


def real_shape_alm(l: int, b: np.ndarray) -> np.ndarray:
    """The a_lm (index m + l) of the real function Σ_m b_m S_lm (S_lm real orthonormal
    harmonics): a_l0 = b_0, a_lm = (b_m + i b_−m)/√2, a_l,−m = (−1)^m conj(a_lm); |a| = |b|."""
    a = np.zeros(2 * l + 1, dtype=complex)       # S_lm = √2 Re Y_lm, √2 Im Y_l|m| (Condon–Shortley phase kept)
    a[l] = b[l]
    for m in range(1, l + 1):
        am = (b[l + m] + 1j * b[l - m]) / math.sqrt(2.0)
        a[l + m], a[l - m] = am, (-1) ** m * np.conj(am)
    return a


@lru_cache(maxsize=None)
def wl_extremum(l: int, starts: int = 24, seed: int = 0) -> tuple[float, tuple]:
    """(min W_l, its real coefficients b) over all real shapes with a pure l-mode, by BFGS from
    ``starts`` deterministic random starts (even l; for odd l W_l ≡ 0). max W_l = −min."""
    if l % 2:
        return 0.0, tuple(np.eye(2 * l + 1)[l])
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(starts):
        r = minimize(lambda b: wl_value(l, real_shape_alm(l, b)), rng.standard_normal(2 * l + 1),
                     method="BFGS", options={"gtol": 1e-10})
        if best is None or r.fun < best.fun:
            best = r
    return float(best.fun), tuple(best.x / np.linalg.norm(best.x))


def fit_landau(amplitude, pressure, quartic: bool = False) -> dict:
    """Least-squares fit of p A = α A + β A² (+ δ A³) − h to points (A, p) of one branch
    (in A scaled by its mean, so that the columns are of one size).

    Returns {"alpha", "beta", "delta" (0 for the cubic fit), "h", "rms" (of p(A) − p over the
    points, units of p)}."""
    A, p = np.asarray(amplitude, dtype=float), np.asarray(pressure, dtype=float)
    scale = float(np.mean(np.abs(A)))          # fitted in x = A/scale: p x = α x + βs x² + δs² x³ − h/s
    x = A / scale
    cols = [x, x ** 2] + ([x ** 3] if quartic else []) + [-np.ones_like(x)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), p * x, rcond=None)
    alpha, beta = coef[0], coef[1] / scale
    delta = coef[2] / scale ** 2 if quartic else 0.0
    h = coef[-1] * scale
    fit = {"alpha": float(alpha), "beta": float(beta), "delta": float(delta), "h": float(h)}
    fit["rms"] = float(np.sqrt(np.mean((landau_pressure(fit, A) - p) ** 2)))
    return fit


def landau_pressure(fit: dict, amplitude) -> np.ndarray:
    """p(A) = α + β A + δ A² − h/A on the fitted expansion's equilibrium branch."""
    A = np.asarray(amplitude, dtype=float)
    return fit["alpha"] + fit["beta"] * A + fit["delta"] * A ** 2 - fit["h"] / A


def landau_fold(fit: dict, above: float) -> dict | None:
    """The first fold dp/dA = β + 2δ A + h/A² = 0 with A > ``above`` (a maximum of p: the snap
    under pressure control), as {"amplitude", "pressure"}; None if the expansion has none."""
    roots = np.roots([2.0 * fit["delta"], fit["beta"], 0.0, fit["h"]])   # A² dp/dA = 2δA³ + βA² + h
    real = sorted(r.real for r in roots if abs(r.imag) <= 1e-12 * max(1.0, abs(r)) and r.real > above)
    for a in real:
        if 2.0 * fit["delta"] - 2.0 * fit["h"] / a ** 3 < 0:           # d²p/dA² < 0: a maximum
            return {"amplitude": float(a), "pressure": float(landau_pressure(fit, a))}
    return None


#: S / A_l above which the modes outside the solid's set have left the mesh's noise (measured
#: 1e-3–4e-3 on the icosahedral demo shells while the symmetry holds): the onset of mode coupling
ONSET_RATIO = 0.05


def landau_picture(points, jumps, allowed_l, fit_fraction: float = 0.8, pressure_scale: float = 1.0) -> dict:
    """The Landau picture of a loop: ``points`` (dicts with "pressure", "alm", "leg", "total_energy"),
    ``jumps`` (with "index_before", "index_after"), ``allowed_l`` the l > 0 the ideal solid carries.

    The dominant l is the allowed one whose amplitude grows most along the loading branch
    (leg 0, up to the first jump). The expansion is fitted to the loading points before the
    branch's pressure maximum with p ≤ ``fit_fraction`` × that maximum, and its fold is
    compared with the maximum (when it is one: "interior", not the branch's last point). The
    symmetry-breaking amplitude S = (Σ A_l²)^{1/2}, over the l ≥ 2 at which the solid has no harmonic at all (l = 1 is a shift of the centre,
    not a shape; a part of an allowed l outside the solid's invariant harmonic is not counted)
    says where modes outside the solid's set (mode coupling) take over: its onset is the first
    point of the loop where S exceeds ONSET_RATIO × A_l of the dominant mode."""
    A = np.array([amplitudes(pt["alm"]) for pt in points])
    p = np.array([pt["pressure"] for pt in points]) / pressure_scale
    lmax = A.shape[1] - 1
    allowed = sorted(set(int(l) for l in allowed_l if 0 < l <= lmax))
    if not allowed or not points or points[0]["leg"] != 0:
        raise ValueError("landau_picture needs a loop starting on its loading leg (leg 0) and the l > 0 "
                         f"of the solid's harmonics up to lmax = {lmax}; got allowed_l = {list(allowed_l)}")
    others = [l for l in range(2, lmax + 1) if l not in allowed]
    loading_end = jumps[0]["index_before"] + 1 if jumps else len(points)
    loading = [i for i in range(loading_end) if points[i]["leg"] == 0]
    growth = A[loading[-1]] - A[loading[0]]
    dominant = max(allowed, key=lambda l: growth[l])
    i_max = loading[int(np.argmax(p[loading]))]
    fitted = [i for i in loading if i <= i_max and p[i] <= fit_fraction * p[i_max]]
    S = np.sqrt(np.sum(A[:, others] ** 2, axis=1)) if others else np.zeros(len(points))
    ratio = S / A[:, dominant]
    onset = next((i for i in range(len(points)) if ratio[i] > ONSET_RATIO), None)
    interior = i_max < loading[-1]       # a maximum the fold can be compared with, not the last point
    picture = {"dominant_l": dominant, "allowed_l": allowed, "fit_fraction": fit_fraction,
               "loading": loading, "fitted": fitted,
               "symmetry_breaking_onset": None if onset is None else {
                   "index": onset, "pressure": float(p[onset]), "ratio": float(ratio[onset]),
                   "ratio_at_start": float(ratio[loading[0]])},
               "branch_maximum": {"index": i_max, "pressure": float(p[i_max]), "amplitude": float(A[i_max, dominant]),
                                  "interior": interior},
               "symmetry_breaking": S.tolist(), "dominant_amplitude": A[:, dominant].tolist(),
               "amplitudes": A.tolist(), "pressure": p.tolist()}
    extremum = wl_extremum(dominant)[0] if dominant % 2 == 0 else 0.0
    picture["W_dominant"] = {"loading_start": wl_value(dominant, points[loading[0]]["alm"][dominant]),
                             "branch_maximum": wl_value(dominant, points[i_max]["alm"][dominant]),
                             "extrema": [extremum, -extremum]}
    for name, quartic in (("cubic", False), ("quartic", True)):
        need = 4 if quartic else 3
        if len(fitted) < need + 1:
            picture[name] = None
            continue
        fit = fit_landau(A[fitted, dominant], p[fitted], quartic)
        fold = landau_fold(fit, above=float(A[fitted[0], dominant]))
        fit["fold"] = fold
        fit["fold_error"] = None if fold is None or not interior else float((fold["pressure"] - p[i_max]) / p[i_max])
        picture[name] = fit
    picture["jumps"] = []
    for j in jumps:
        b, a = j["index_before"], j["index_after"]
        if a >= len(points):
            continue
        picture["jumps"].append({
            "pressure": float(j.get("pressure", p[b] * pressure_scale) / pressure_scale),
            "symmetry_breaking": [float(S[b]), float(S[a])],
            "amplitude_dominant": [float(A[b, dominant]), float(A[a, dominant])],
            "coupling": {str(lp): [cubic_invariant(points[b]["alm"], dominant, lp),
                                   cubic_invariant(points[a]["alm"], dominant, lp)]
                         for lp in range(2, lmax + 1, 2)}})
    return picture


def expansion_curves(picture: dict, samples: int = 200) -> dict:
    """The fitted expansions' p(A) (:func:`landau_pressure`) sampled for a plot: per fit name
    ("cubic", "quartic") that was fitted, {"amplitude", "pressure"} on ``samples`` amplitudes of the
    dominant mode from the loading branch's smallest to 1.05 × the largest of the branch's
    and the predicted folds'."""
    A = np.array(picture["amplitudes"])[picture["loading"], picture["dominant_l"]]
    fits = {name: picture[name] for name in ("cubic", "quartic") if picture[name]}
    hi = max([A.max()] + [f["fold"]["amplitude"] for f in fits.values() if f["fold"]])
    grid = np.linspace(A.min(), 1.05 * hi, samples)
    return {name: {"amplitude": grid, "pressure": landau_pressure(fit, grid)} for name, fit in fits.items()}
