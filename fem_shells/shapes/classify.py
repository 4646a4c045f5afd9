"""Shape classes of a closed shell: spherical, polyhedral (which solid) or buckled.

Pure numpy (no FEM): a function of the shape's spectrum Q_l, W_l (surface
estimator, ``spectroscopy.spectrum``) alone, so it is rotation invariant and
blind to the mesh. The reasoning behind each threshold is in
docs/sweeps.md ("Classifying a final state"); the references are the ideal
solids' spectra, computed from geometry by :func:`platonic.solid_spectrum`.

Asphericity (dimensionless): the solid-angle average
    A = ⟨(r − r̄)²⟩_Ω / r̄²,  r̄ = ⟨r⟩_Ω,
of the radial function r(Ω) about the centroid. With a_lm = ∫ r Y*_lm dΩ,
r̄ = a_00/√(4π) and ⟨(r − r̄)²⟩ = Σ_{l≥1} Σ_m |a_lm|²/(4π), so
    A = Σ_{l=2}^{lmax} (2l+1) Q_l²
(l = 1 is a translation to first order and is left out, as centring on the
centroid removes it). This is ⟨(R_i − R̄)²⟩/R̄² over vertices with the
vertices replaced by equal solid angles, so that mesh refinement at the
defect cores does not weight them.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from fem_shells.shapes import platonic

CLASSES = ("spherical", "polyhedral", "buckled")

LMAX = 12
"""Largest l the classifier reads: it holds the dominant l of every solid (3, 4, 6) and
the next ones (8, 10, 12) that tell the icosahedron's pattern from the dodecahedron's."""

SPHERICAL_FRACTION = 0.1
"""Spherical: A < SPHERICAL_FRACTION × A(icosahedron), the roundest Platonic solid
(A_ico = 2.0e-3, an rms radial deviation of 4.5 %). A tenth of it in A is a third
of it in amplitude: a shell that close to round carries no facets one could count."""

PATTERN_MATCH = 0.9
"""Polyhedral needs the cosine between the shape's and the solid's amplitude spectra
√((2l+1)) Q_l, l = 2..LMAX, to be at least PATTERN_MATCH (1 = proportional): over 81 %
of the shape's deviation power then lies in the solid's own pattern."""

W_MATCH_FRACTION = 0.5
"""Polyhedral also needs W_l at the solid's fingerprint l (its even l of largest
power) to have the solid's sign and at least W_MATCH_FRACTION of its size. W_l is
scale invariant, so a rounded solid keeps it; it tells the icosahedron (W_6 < 0)
from the dodecahedron (W_6 > 0) and the cube (W_4 < 0) from the octahedron."""

W_SIGNIFICANT = 0.05
"""A solid whose fingerprint |W_l| is below W_SIGNIFICANT (the tetrahedron: W_6 ≈ 0.013;
its power sits at odd l = 3, where W_l ≡ 0) is matched by its Q pattern alone."""


def asphericity(q) -> float:
    """A = Σ_{l=2}^{lmax} (2l+1) Q_l² (see the module docstring)."""
    q = np.asarray(q, dtype=float)
    ls = np.arange(len(q))
    return float(np.sum(((2 * ls + 1) * q**2)[2:]))


def _amplitudes(q, lmax: int) -> np.ndarray:
    q = np.asarray(q, dtype=float)[: lmax + 1]
    return (np.sqrt(2 * np.arange(len(q)) + 1) * q)[2:]


@dataclass(frozen=True)
class Reference:
    """The fingerprint of one ideal solid (computed from its surface r(Ω))."""

    name: str
    asphericity: float
    dominant_l: int          # l ≥ 2 of largest power (2l+1) Q_l²
    fingerprint_l: int       # even l ≥ 2 of largest power
    fingerprint_w: float     # W_l there
    amplitudes: tuple        # √(2l+1) Q_l, l = 2..LMAX


@lru_cache(maxsize=None)
def reference(name: str, lmax: int = LMAX) -> Reference:
    """The fingerprint of solid ``name`` (surface estimator), computed once per process."""
    sp = platonic.solid_spectrum(name, estimator="surface", lmax=lmax)
    amp = _amplitudes(sp["Q"], lmax)
    power = amp**2
    even = [i for i in range(len(power)) if i % 2 == 0]  # index i is l = i + 2
    fl = 2 + max(even, key=lambda i: power[i])
    return Reference(name, asphericity(sp["Q"]), 2 + int(np.argmax(power)), fl, float(sp["W"][fl]), tuple(amp))


def classify(q, w, lmax: int = LMAX) -> dict:
    """Class of a shape from its surface-estimator Q_l, W_l (lists from l = 0; W entries may be None).

    Returns {"class", "solid" (or None), "asphericity", "dominant_l", "pattern"
    (best cosine with a solid's amplitude spectrum), "W" (the shape's W_l at that
    solid's fingerprint l, or None)}.
    """
    if len(q) <= lmax:
        raise ValueError(f"classify needs Q_l up to l = {lmax}, got l ≤ {len(q) - 1}")
    amp = _amplitudes(q, lmax)
    a = asphericity(np.asarray(q, dtype=float)[: lmax + 1])
    out = {"asphericity": a, "dominant_l": 2 + int(np.argmax(amp)), "solid": None, "pattern": None, "W": None}
    if a < SPHERICAL_FRACTION * reference("icosahedron", lmax).asphericity:
        return {**out, "class": "spherical"}
    best = None
    for ref in (reference(name, lmax) for name in platonic.SOLIDS):
        cosine = float(amp @ np.asarray(ref.amplitudes) / (np.linalg.norm(amp) * np.linalg.norm(ref.amplitudes)))
        wl = w[ref.fingerprint_l]
        matches = out["dominant_l"] == ref.dominant_l and cosine >= PATTERN_MATCH
        if abs(ref.fingerprint_w) >= W_SIGNIFICANT:
            matches = matches and wl is not None and wl * ref.fingerprint_w > 0 \
                and abs(wl) >= W_MATCH_FRACTION * abs(ref.fingerprint_w)
        if best is None or (matches, cosine) > (best[0], best[1]):
            best = (matches, cosine, ref.name, wl)
    matched, cosine, name, wl = best
    out.update(pattern=cosine, W=wl)
    if matched:
        return {**out, "class": "polyhedral", "solid": name}
    return {**out, "class": "buckled"}
