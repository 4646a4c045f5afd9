"""Material and geometry of a shell, and the numbers derived from them (defined here only).

No dolfinx: the scene (``scene.derived()``), the shell forms (``physics/shell.py``) and the
closed forms all read p_c, γ, h and l_c from :class:`ShellParameters`.

    γ   = Y R²/κ                          Föppl–von Kármán number (1)
    h   = √(12(1−ν²) κ/Y)                 equivalent thickness (length)
    p_c = 4 √(κY)/R²                      classical buckling pressure (force/length²)
    l_c : l_c(l_c+1) = √γ                 wave number at p_c (1)
    λ_c = 2πR/√(l_c(l_c+1)) = 2πR γ^(-1/4)  wavelength of the critical mode (length)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: Poisson ratio range (exclusive) accepted everywhere: a thin plate of an isotropic 3D
#: solid has −1 < ν < 1/2.
POISSON_RANGE = (-1.0, 0.5)
#: the bending energies a shell can have ("none": a membrane)
BENDING_MODELS = ("koiter", "helfrich", "none")


@dataclass
class ShellParameters:
    """Material and geometry of the shell.

    radius: reference sphere radius R; young: 2D Young's modulus Y (force/length);
    poisson: ν in POISSON_RANGE; bending: bending rigidity κ = E h³ / (12 (1 − ν²));
    rest_curvature: "sphere" (b̄ = H0 R × discrete curvature of the reference,
    H0 = rest_mean_curvature or 1/R) or "flat" (b̄ = 0);
    bending_model: "koiter" (HHJ mixed: κ/2 e^{−2ω}[(1−ν)|b−b̄|² + ν tr(b−b̄)²] in the rest metric),
    "helfrich" (the paper's and Surface Evolver's κ_E ∫(H − H0)² dA on the current surface,
    κ_E = 2κ, no Gaussian-curvature term; mixed with a scalar multiplier) or "none" (pure
    membrane).
    """

    radius: float = 1.0
    young: float = 1.0
    poisson: float = 1.0 / 3.0
    bending: float = 1.0e-4
    rest_curvature: str = "sphere"
    rest_mean_curvature: float | None = None
    bending_model: str = "koiter"

    def __post_init__(self):
        if self.rest_curvature not in ("sphere", "flat"):
            raise ValueError(f"rest_curvature must be 'sphere' or 'flat', got {self.rest_curvature!r}")
        if self.bending_model not in BENDING_MODELS:
            raise ValueError(f"bending_model must be one of {BENDING_MODELS}, got {self.bending_model!r}")
        low, high = POISSON_RANGE
        if not (low < self.poisson < high):
            raise ValueError(f"poisson must lie in ({low:g}, {high:g}), got {self.poisson}")
        if not (self.radius > 0 and self.young > 0 and self.bending >= 0):
            raise ValueError("radius and young must be > 0, bending >= 0")

    @classmethod
    def from_gamma(cls, gamma: float, radius: float = 1.0, young: float = 1.0, **kw):
        """Parameters with Föppl–von Kármán number gamma = Y R² / κ."""
        return cls(radius=radius, young=young, bending=young * radius**2 / gamma, **kw)

    @property
    def gamma(self) -> float:
        """γ = Y R²/κ (inf for a membrane)."""
        return self.young * self.radius**2 / self.bending if self.bending > 0 else math.inf

    @property
    def critical_pressure(self) -> float:
        """Classical buckling pressure p_c = 4 √(κ Y) / R²."""
        return 4.0 * math.sqrt(self.bending * self.young) / self.radius**2

    @property
    def thickness(self) -> float:
        """h = √(12 (1 − ν²) κ / Y)."""
        return math.sqrt(12.0 * (1.0 - self.poisson**2) * self.bending / self.young)

    @property
    def critical_l(self) -> float:
        """l_c with l_c (l_c + 1) = √γ."""
        return (math.sqrt(1.0 + 4.0 * math.sqrt(self.gamma)) - 1.0) / 2.0

    @property
    def critical_wavelength(self) -> float:
        """λ_c = 2π R / √(l_c (l_c + 1)) = 2π R γ^(−1/4) (inf for a membrane)."""
        return 2.0 * math.pi * self.radius * self.gamma ** -0.25 if self.bending > 0 else math.inf

    @property
    def mean_curvature(self) -> float:
        """H0 of the 'sphere' rest curvature (1/R unless given)."""
        return self.rest_mean_curvature if self.rest_mean_curvature is not None else 1.0 / self.radius

    @property
    def curvature_factor(self) -> float:
        """c = H0 R: b̄ = c × (discrete reference curvature) for 'sphere', 0 for 'flat'."""
        return 0.0 if self.rest_curvature == "flat" else self.mean_curvature * self.radius

    @property
    def pressure_scale(self) -> float:
        """The pressure that sets the load scale: p_c, or Y/R for a membrane (κ = 0)."""
        return self.critical_pressure or self.young / self.radius

    def derived(self) -> dict:
        """γ, h, h/R, p_c, l_c, H0 (the numbers ``fem-shells check`` prints)."""
        return {"bending": self.bending, "fvk": self.gamma, "thickness": self.thickness,
                "aspect_ratio": self.thickness / self.radius, "p_c_classical": self.critical_pressure,
                "l_c": self.critical_l, "rest_mean_curvature": self.mean_curvature}
