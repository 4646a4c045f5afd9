"""Calibrate Evolver's moduli against the continuum on spheres and harmonic bumps.

Bending. A sphere r(Ω) = R0 (1 + ε Y_l0(Ω)) (real orthonormal Y_l0) has, to
second order in ε, mean curvature H = 1/R0 + ε (L − 2) Y_l0/(2 R0),
L = l(l+1), so with H0 = 1/R0

    ∫ (H − H0)² dA = ε² (L − 2)²/4          (∫ Y_l0² dΩ = 1).

Evolver's bending energy of that polyhedron is measured by the symmetric
second difference E2 = [E(ε) + E(−ε) − 2E(0)]/2, which cancels the
discretisation's O(ε) cross term and its O(1) rest energy; the ratio
E2/(κ_E ε²(L−2)²/4) → 1 says the modulus κ_E multiplies ∫(H − H0)² dA.
l = 0 is the uniformly scaled sphere (E = 4πκ_E(λ − 1)², λ = 1 + ε Y_00).

Our energy (docs/theory.md) has the mean-curvature part (κ/2)(2ΔH)² = 2κΔH²,
so κ_E = 2κ; its Koiter ν-term, −κ(1−ν) det Δb, which Evolver's energy lacks,
adds (1−ν)/(L − 2) at level l for a near-isometric bump (∫ det Δb = −(L−2)/2 ε²
with Δb = −(∇∇w + w g)/R0², w = R0 ε Y_l0; Bochner ∫|∇∇Y|² = L(L−1)), so

    Koiter bending / Evolver bending (κ_E = 2κ) = (L − 1 − ν)/(L − 2).

Stretching. A uniform scaling λ of the stress-free sphere (rest = its own
facets) has the Green strain C = (λ² − 1)/2 · I on every facet, so
``linear_elastic`` must give exactly Y/(1−ν) ((λ²−1)/2)² A (A the facets'
area); springs give Σ (k/2)(λ − 1)² ℓ0², the continuum Y/(1−ν)(λ−1)² A
(linear strain) with Y = 2k/√3 up to the lattice's non-uniformity.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

import evolver_model as em
import icosadeltahedron as ico


def real_ylm0(l: int, points: np.ndarray) -> np.ndarray:
    """Orthonormal zonal harmonic Y_l0 = sqrt((2l+1)/4π) P_l(cos θ) at the points' directions."""
    ct = points[:, 2] / np.linalg.norm(points, axis=1)
    c = np.zeros(l + 1)
    c[l] = 1.0
    return math.sqrt((2 * l + 1) / (4 * math.pi)) * np.polynomial.legendre.legval(ct, c)


def evolver_energies(points, triangles, workdir: Path, **model) -> tuple[float, float, float]:
    """(stretch, bend, volume) of the surface as given (Evolver ``recalc``, no evolution)."""
    text = em.datafile(points, triangles, **model)
    recs, _, _ = em.run(text, em.energy_commands(), workdir, name="calib")
    return tuple(recs[-1][:3])


def bending_ratio(p: int, l: int, eps: float = 1e-3, kappa_e: float = 1.0,
                  workdir: Path | None = None) -> dict:
    """E2 / (κ_E ε² (L−2)²/4) for the bump of degree l on the (P, 0) lattice of radius R0."""
    x, tri = ico.caspar_klug(p, em.R0)
    y = real_ylm0(l, x)
    L = l * (l + 1)
    with tempfile.TemporaryDirectory() as tmp:
        wd = Path(workdir or tmp)
        e = []
        for s in (0.0, eps, -eps):
            xs = x * (1 + s * y)[:, None]
            e.append(evolver_energies(xs, tri, wd, young=1.0, kappa_e=kappa_e,
                                      h_zero=1 / em.R0, rest="sphere")[1])
    e2 = 0.5 * (e[1] + e[2] - 2 * e[0])
    exact = kappa_e * eps**2 * (L - 2) ** 2 / 4
    return {"P": p, "l": l, "vertices": len(x), "E0": e[0], "E2": e2, "continuum": exact,
            "ratio": e2 / exact}


def koiter_over_evolver(l: int, poisson: float = 1 / 3) -> float:
    """Koiter bending of a near-isometric bump of degree l over Evolver's at κ_E = 2κ."""
    L = l * (l + 1)
    return (L - 1 - poisson) / (L - 2)


def stretching_ratio(p: int, stretching: str, stretch: float = 1.01, young: float = 1.0,
                     poisson: float = 1 / 3, workdir: Path | None = None) -> dict:
    """Evolver's stretching energy of the uniformly scaled stress-free (P, 0) sphere over the
    continuum: exact Green-strain energy (linear_elastic) or the linear-strain one (springs)."""
    x, tri = ico.caspar_klug(p, em.R0)
    area = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]),
                                axis=1).sum()
    with tempfile.TemporaryDirectory() as tmp:
        wd = Path(workdir or tmp)
        text = em.datafile(x, tri, young=young, kappa_e=0.0, h_zero=1 / em.R0, poisson=poisson,
                           stretching=stretching, rest="sphere")
        # the rest (form factors, spring lengths) is that of x; evaluate at λx
        text = _scale_vertices(text, stretch)
        recs, _, _ = em.run(text, em.energy_commands(), wd, name="calib_s")
    lam = stretch
    if stretching == "linear_elastic":
        exact = young / (1 - poisson) * ((lam**2 - 1) / 2) ** 2 * area
    else:
        exact = young / (1 - poisson) * (lam - 1) ** 2 * area
    return {"P": p, "stretching": stretching, "energy": recs[-1][0], "continuum": exact,
            "ratio": recs[-1][0] / exact}


def _scale_vertices(text: str, lam: float) -> str:
    """Scale the coordinates in the ``vertices`` section of a datafile by lam."""
    out, inside = [], False
    for line in text.splitlines():
        if line == "vertices":
            inside = True
        elif inside and not line.strip():
            inside = False
        elif inside:
            i, *xyz = line.split()
            line = f"{i} " + " ".join(f"{lam * float(c):.17g}" for c in xyz)
        out.append(line)
    return "\n".join(out) + "\n"
