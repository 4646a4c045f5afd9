"""Scenes: a typed, validated TOML description of one simulation.

A scene names the shell, its defects, the mesh, the load control and the
analyses to run. Every field has a default, a unit and a line of doc (the
``SCHEMA`` below; ``docs/scenes.md`` is generated from it). Sections under
``[analysis.*]`` are run only when present: a scene asks for its effects.

Bad input raises :class:`SceneError` naming the field and what is allowed,
before any work is done.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fem_shells.physics import defects as _defects
from fem_shells.physics.parameters import BENDING_MODELS, POISSON_RANGE, ShellParameters
from fem_shells.shapes import imperfections as _imperfections
from fem_shells.shapes.symmetry import point_groups as _point_groups


class SceneError(ValueError):
    """Invalid scene input; the message names the field and the fix."""


@dataclass(frozen=True)
class Field:
    """One scene key: its type, default, unit and documentation."""

    name: str
    kind: type | tuple
    default: Any
    unit: str
    doc: str
    choices: tuple = ()
    low: float | None = None        # exclusive lower bound
    high: float | None = None       # exclusive upper bound
    at_least: float | None = None   # inclusive lower bound

    def check(self, section: str, value: Any) -> Any:
        where = f"{section}.{self.name}"
        kinds = self.kind if isinstance(self.kind, tuple) else (self.kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise SceneError(f"{where}: expected {names}, got {type(value).__name__} {value!r}")
        if self.choices and value not in self.choices:
            raise SceneError(f"{where}: {value!r} is not one of {', '.join(map(repr, self.choices))}")
        if isinstance(value, float) and not math.isfinite(value):
            raise SceneError(f"{where}: must be a finite number, got {value!r}")
        if self.low is not None and isinstance(value, (int, float)) and not value > self.low:
            raise SceneError(f"{where}: must be > {self.low}, got {value!r}")
        if self.at_least is not None and isinstance(value, (int, float)) and not value >= self.at_least:
            raise SceneError(f"{where}: must be >= {self.at_least}, got {value!r}")
        if self.high is not None and isinstance(value, (int, float)) and not value < self.high:
            raise SceneError(f"{where}: must be < {self.high}, got {value!r}")
        return value


NUMBER = (float,)
#: [analysis.path] switch: a bool, "all", "axisymmetric" or a point group's Schoenflies name (n ≤ 12)
SWITCH_CHOICES = (True, False, "all", "axisymmetric", *_point_groups(12))
LMAX_LIMIT = 40  # 3j tables and harmonic evaluations grow as l^3 and l^2: beyond 40 is not spectroscopy
SCHEMA: dict[str, list[Field]] = {
    "shell": [
        Field("radius", NUMBER, 1.0, "length", "R, radius of the reference sphere", low=0.0),
        Field("young", NUMBER, 1.0e4, "force/length", "Y, 2D Young's modulus (Y = E h)", low=0.0),
        Field("poisson", NUMBER, 1.0 / 3.0, "1", "ν, Poisson ratio, in (−1, 1/2)", low=POISSON_RANGE[0],
              high=POISSON_RANGE[1]),
        Field("bending", NUMBER, 1.0, "energy", "κ, bending rigidity E h³/12(1−ν²); give this or fvk", low=0.0),
        Field("fvk", NUMBER, 0.0, "1", "γ = Y R²/κ, Föppl–von Kármán number; sets κ when given (0: use bending)", at_least=0),
        Field("rest_curvature", str, "sphere", "-", "rest curvature b̄: 'sphere' (stress-free) or 'flat' (b̄ = 0)",
              choices=("sphere", "flat")),
        Field("rest_mean_curvature", NUMBER, 0.0, "1/length", "H0 of the 'sphere' rest curvature (0: 1/R)", at_least=0),
        Field("bending_model", str, "koiter", "-", "'koiter' (Kirchhoff–Love, HHJ, in the rest metric), "
              "'helfrich' (the paper's κ_E ∫(H − H0)² dA on the current surface, κ_E = 2 × bending) or 'none' "
              "(pure membrane)", choices=BENDING_MODELS),
    ],
    "defects": [
        Field("layout", str, "none", "-", "disclination layout", choices=_defects.LAYOUTS),
        Field("core", NUMBER, 0.1, "length", "a, defect core size (lattice spacing)", low=0.0),
        Field("sites", list, [], "-", "custom layout: list of {position = [x, y, z], charge = q} or "
              "{position = [x, y, z], deficit = s} (s = qπ/3 in radians, Σs = 4π)"),
        Field("counts", list, [], "1", "euler layout: [n3, n4, n5] with 3·n3 + 2·n4 + n5 = 12 (charges 3, 2, 1), "
              "at the minimum of the sphere's elastic defect energy (docs/defect_layouts.md)"),
        Field("orientation", list, [0.0, 0.0, 0.0], "degree", "ZYZ Euler angles [α, β, γ]: every layout is "
              "turned by x ↦ Rz(α) Ry(β) Rz(γ) x"),
        Field("metric", str, "fem", "-", "conformal factor ω of the rest metric: 'fem' (P2 Poisson solve) or "
              "'closed_form' (regularised point sources)", choices=("fem", "closed_form")),
        Field("rest_area_ratio", NUMBER, 1.0, "1", "rest area ∫e^{2ω}dA / 4πR² (sets the constant of ω)", low=0.0),
        Field("ramp_steps", int, 10, "1", "steps of the metric ramp ω → tω, t = 0 → 1 (halved on failure)", low=0),
        Field("branch", str, "outward", "-", "'outward' (cones), 'inward' (dimples): the sign of the seed "
              "±seed_amplitude·R·ψ·x̂ added each ramp step; 'none': no seed", choices=("outward", "inward", "none")),
        Field("seed_amplitude", NUMBER, 0.01, "1", "seed displacement at a defect, in units of R", at_least=0),
    ],
    "mesh": [
        Field("size", (float, str), 0.2, "length",
              "global element size h (at most R), or \"auto\": min(R/5, λ_c/6), λ_c = 2πR γ^(−1/4) "
              "(6 elements per critical wavelength)", low=0.0),
        Field("degree", int, 2, "1", "geometry and displacement degree k: [Pk]³ × HHJ(k−1) on Pk geometry (1 or 2)", choices=(1, 2)),
        Field("core_size", NUMBER, 0.0, "length", "element size at defect cores (0: core/2)", at_least=0),
        Field("quadrature_degree", int, 0, "1", "quadrature degree of the shell forms (0: the model's default)",
              at_least=0),
    ],
    "load": [
        Field("control", str, "pressure", "-", "'pressure' (p given) or 'volume' (V given, p a multiplier)",
              choices=("pressure", "volume")),
    ],
    "solver": [
        Field("rtol", NUMBER, 1e-10, "1", "Newton: residual tolerance relative to the pressure load at the "
              "shell's scale, max(|p|, p_c)·‖dV/du‖ (displacement rows; moment rows apart, weighted by κ/R)",
              low=0.0),
        Field("atol", NUMBER, 0.0, "force", "Newton: absolute floor added to the residual tolerance (0: none, "
              "the test is scale-free)", at_least=0.0),
        Field("max_iterations", int, 30, "1", "Newton iterations per load step", low=0),
    ],
    "output": [
        Field("xdmf", bool, True, "-", "write the final shape (and modes) to XDMF for ParaView"),
    ],
    "analysis.equilibrium": [
        Field("pressure", NUMBER, 0.0, "force/length²", "p for pressure control (p > 0 compresses)"),
        Field("pressure_ratio", NUMBER, 0.0, "1", "p / p_c instead of pressure (0: unused)"),
        Field("volume_ratio", NUMBER, 1.0, "1", "V/V0 for volume control", low=0.0),
        Field("steps", int, 10, "1", "load steps from the rest state", low=0),
    ],
    "analysis.buckling": [
        Field("modes", int, 10, "1", "number of critical pressures and modes", low=0),
        Field("onset", str, "linearised", "-",
              "'linearised': K + Δp dK/dp about the base state; 'path': re-linearise about the "
              "equilibrium at the estimate until it stops moving (where the path loses stability)",
              choices=("linearised", "path")),
        Field("onset_rtol", NUMBER, 1e-4, "1", "'path' onset: stop when |Δp| ≤ onset_rtol · p", low=0.0),
        Field("onset_iterations", int, 12, "1", "'path' onset: at most this many re-linearisations", low=0),
        Field("shift_ratio", NUMBER, 0.0, "1",
              "'linearised' onset: shift of the eigen-solve as p/p_c, just above the levels wanted "
              "(e.g. 1.015 × a neighbouring run's last level): its inertia counts the levels below it "
              "and all are asked, one factorisation (0: automatic, docs/theory.md; at or below the base "
              "state's p/p_c: refused)", at_least=0.0),
    ],
    "analysis.path": [
        Field("ds", NUMBER, 0.05, "1", "first arc-length step, in the norm ds² = ⟨Δu,Δu⟩/(N_u R²) + (Δp/p_c)²",
              low=0.0),
        Field("ds_min", NUMBER, 1e-6, "1", "smallest step (cutbacks stop there: failure)", low=0.0),
        Field("ds_max", NUMBER, 0.1, "1", "largest step (the step grows when Newton converges fast)", low=0.0),
        Field("target_iterations", int, 4, "1", "Newton iterations per step the step size aims at", low=0),
        Field("max_steps", int, 100, "1", "stop after this many points", low=0),
        Field("until_pressure", NUMBER, 0.0, "force/length²", "stop when p crosses this value (0: unused)"),
        Field("until_volume_ratio", NUMBER, 0.0, "1", "stop when V/V0 crosses this value (0: unused)", at_least=0),
        Field("direction", str, "increasing", "-", "initial direction of the pressure",
              choices=("increasing", "decreasing")),
        Field("switch", (bool, str), False, "-",
              "switch onto a buckled branch at the first bifurcation: true (at a multiplet, the "
              "lowest-energy of the branches along its axial rays, each traced a few points), "
              "\"all\" (the same, named so), \"axisymmetric\", or the Schoenflies name of a ray's "
              "symmetry (e.g. \"D5h\"; the rays of level l: fem_shells.shapes.symmetry.axial_rays)",
              choices=SWITCH_CHOICES),
        Field("switch_ds", NUMBER, 0.02, "1", "first arc-length step off a bifurcation along the critical mode",
              low=0.0),
        Field("locate_tol", NUMBER, 1e-3, "1", "arc-length bracket to which critical points are located", low=0.0),
        Field("corrector", str, "bordered", "-",
              "arc-length step: 'bordered' (ours, any PETSc) or 'newtonal' (PETSc's SNESNEWTONAL, PETSc >= 3.22; "
              "critical points are still located by the bordered one)", choices=("bordered", "newtonal")),
    ],
    "analysis.cycle": [
        Field("p_max", NUMBER, 0.0, "force/length²", "largest pressure of the loading leg (0: 1.5 p_c)", at_least=0),
        Field("p_step", NUMBER, 0.0, "force/length²", "pressure step of the continuation, ds = p_step/p_c (0: 0.05 p_c)",
              at_least=0),
        Field("amplitude", NUMBER, 0.02, "1", "size of the perturbation along the critical mode at a jump (arc norm)",
              low=0.0),
        Field("max_steps", int, 400, "1", "continuation steps over the whole cycle", low=0),
        Field("v_min", NUMBER, 0.75, "1", "load.control = 'volume': V/V0 at the end of the deflation leg (the "
              "reinflation leg ends at the start's V/V0)", low=0.0, high=1.0),
        Field("unload", bool, True, "-", "after the loading (deflation) leg, unload to p = 0 (reinflate to the "
              "start's V/V0); false: stop at the first point past p_max (v_min), a loaded state reached "
              "through its jumps (a loaded sweep point)"),
    ],
    "analysis.knockdown": [
        Field("ds", NUMBER, 0.05, "1", "first arc-length step of the loading path (the norm of [analysis.path])",
              low=0.0),
        Field("ds_max", NUMBER, 0.1, "1", "largest step", low=0.0),
        Field("target_iterations", int, 4, "1", "Newton iterations per step the step size aims at", low=0),
        Field("max_steps", int, 200, "1", "stop after this many points", low=0),
        Field("until_pressure_ratio", NUMBER, 1.2, "1", "stop at this p/p_c when no critical point came first",
              low=0.0),
        Field("locate_tol", NUMBER, 1e-4, "1", "arc-length bracket to which the critical point is located",
              low=0.0),
    ],
    "analysis.probe": [
        Field("pressure_ratio", NUMBER, 0.5, "1", "p0/p_c, the pressure held while the probe pushes", at_least=0.0),
        Field("direction", list, [0.0, 0.0, 1.0], "-", "the probed point: the mesh node nearest this ray from "
              "the centre"),
        Field("ds", NUMBER, 0.02, "1", "first arc-length step (force scale F_s = 8√(κY)/R · h)", low=0.0),
        Field("ds_max", NUMBER, 0.1, "1", "largest step", low=0.0),
        Field("target_iterations", int, 4, "1", "Newton iterations per step the step size aims at", low=0),
        Field("max_steps", int, 300, "1", "stop after this many points (if F has not come back to 0)", low=0),
        Field("load_steps", int, 5, "1", "Newton load steps to p0 before the probe", low=0),
        Field("mesh_size", NUMBER, 0.0, "length", "element size at the probed node (a mesh node), graded back "
              "(0: min(mesh.size, ℓ/16), ℓ = γ^(-1/4) R)", at_least=0.0),
    ],
    "analysis.spectroscopy": [
        Field("lmax", int, 12, "1", f"largest l of Q_l and W_l (1 to {LMAX_LIMIT})", low=0,
              high=LMAX_LIMIT + 1),
        Field("estimator", str, "surface", "-", "'surface' (∫|φ|Y*dΩ) or 'vertex' (the paper's D)",
              choices=("surface", "vertex")),
    ],
}
#: the most dimples a random imperfection draws, and the narrowest half-width β0 (radians)
MAX_RANDOM_DIMPLES = 10000
MIN_DIMPLE_ANGLE = 1e-4
#: ``[[imperfection]]``: an array of tables, one per imperfection of the rest shape (the shell
#: is stress-free in its imperfect shape; shapes/imperfections.py, docs/imperfections.md)
IMPERFECTION_FIELDS = [
    Field("kind", str, "dimple", "-", "'dimple' (a Gaussian dent), 'harmonic' (spherical harmonics), "
          "'random' (count dimples at random sites) or 'mode' (a buckling mode of an earlier run)",
          choices=("dimple", "harmonic", "random", "mode")),
    Field("amplitude", NUMBER, 0.0, "h", "dimple: δ/h, the depth in units of the thickness "
          "h = √(12(1−ν²)κ/Y), > 0 inward (w̄ = −δ exp(−(β/β0)²)); random: the median δ/h of the lognormal "
          "depths"),
    Field("direction", list, [0.0, 0.0, 1.0], "-", "dimple: its axis, a vector [x, y, z]"),
    Field("width", NUMBER, 0.0, "1", "dimple, random: λ = [12(1−ν²)]^(1/4) (R/h)^(1/2) β0 = γ^(1/4) β0 "
          "(give width or angle)", at_least=0),
    Field("angle", NUMBER, 0.0, "radian", "dimple, random: β0, the half-width of the Gaussian (give width or "
          "angle; 3β0 ≤ π)", at_least=0),
    Field("mesh_size", NUMBER, 0.0, "length", "dimple, random: element size within 3β0 of a dimple's axis "
          "(0: min(mesh.size, β0R/6))", at_least=0),
    Field("terms", list, [], "-", "harmonic: [{l = 2, m = 0, amplitude = δ/h}, ...], w̄ = −h Σ δ Ŷ_lm, Ŷ_lm the "
          "real harmonic of rms 1 over the sphere (m < 0: the sine), 2 ≤ l ≤ 40"),
    Field("count", int, 0, "1", f"random: number of dimples (at most {MAX_RANDOM_DIMPLES})", at_least=0,
          high=MAX_RANDOM_DIMPLES + 1),
    Field("sigma", NUMBER, 0.0, "1", "random: shape σ of the lognormal depths (0: all of the median)", at_least=0),
    Field("seed", int, 0, "1", "random: seed of numpy's default_rng (the sites and the depths)", at_least=0),
    Field("folder", str, "", "-", "mode: the output folder of a run with [analysis.buckling] (its modes.xdmf); "
          "amplitude = δ/h of the mode's largest normal displacement, > 0 inward there"),
    Field("index", int, 0, "1", "mode: which mode of modes.xdmf (mode_INDEX, from 0)", at_least=0),
    Field("lmax", int, 24, "1", f"mode: largest degree of the harmonic fit that carries the mode to this mesh "
          f"(1 to {LMAX_LIMIT})", low=0, high=LMAX_LIMIT + 1),
]
#: the keys each kind of imperfection reads
IMPERFECTION_KEYS = {
    "dimple": ("kind", "amplitude", "direction", "width", "angle", "mesh_size"),
    "harmonic": ("kind", "terms"),
    "random": ("kind", "count", "amplitude", "sigma", "width", "angle", "mesh_size", "seed"),
    "mode": ("kind", "folder", "index", "amplitude", "lmax"),
}
#: default elements across a dimple's half-width β0 (mesh_size = 0), and the fewest not warned about
DIMPLE_ELEMENTS = 6
MIN_DIMPLE_ELEMENTS = 4
#: the refined zone about a dimple's axis, in half-widths β0
DIMPLE_ZONE = 3.0
#: the probe's elements ℓ/PROBE_ELEMENTS at the probed node, ℓ = γ^(-1/4) R the bending length
PROBE_ELEMENTS = 16
#: mesh.size = "auto": elements per critical wavelength λ_c = 2πR γ^(-1/4)
AUTO_ELEMENTS_PER_WAVELENGTH = 6
#: fewer elements per λ_c than this under [analysis.buckling] is warned about
MIN_ELEMENTS_PER_WAVELENGTH = 4
#: fewer elements across a defect core (a / core_size) than this is warned about
MIN_ELEMENTS_PER_CORE = 2
ALWAYS = ("shell", "defects", "mesh", "load", "solver", "output")
ANALYSES = tuple(s for s in SCHEMA if s.startswith("analysis."))


@dataclass(frozen=True)
class Scene:
    """A resolved scene: ``data[section][key]`` for every section it has."""

    data: dict

    def __getitem__(self, section: str) -> dict:
        return self.data[section]

    def value(self, key: str):
        """The value of a dotted key: ``shell.fvk``, or ``imperfection.N.amplitude`` (the N-th table)."""
        section, _, name = key.rpartition(".")
        if section.startswith("imperfection."):
            return self.data["imperfection"][int(section.split(".", 1)[1])][name]
        return self.data[section][name]

    def asks(self, analysis: str) -> bool:
        """True when ``[analysis.<analysis>]`` is in the scene."""
        return f"analysis.{analysis}" in self.data

    @property
    def bending(self) -> float:
        """κ, from ``bending`` or from ``fvk``: κ = Y R²/γ."""
        s = self.data["shell"]
        return s["young"] * s["radius"] ** 2 / s["fvk"] if s["fvk"] > 0 else s["bending"]

    def parameters(self) -> ShellParameters:
        """The shell's :class:`~fem_shells.physics.parameters.ShellParameters`."""
        s = self.data["shell"]
        return ShellParameters(radius=s["radius"], young=s["young"], poisson=s["poisson"], bending=self.bending,
                               rest_curvature=s["rest_curvature"],
                               rest_mean_curvature=s["rest_mean_curvature"] or None,
                               bending_model=s["bending_model"])

    def derived(self) -> dict:
        """γ, h, h/R, p_c = 4√(κY)/R², l_c with l_c(l_c+1) = √γ, H0 (from ShellParameters), R/a."""
        return {**self.parameters().derived(),
                "lattice_ratio": self.data["shell"]["radius"] / self.data["defects"]["core"]}

    @property
    def mesh_size(self) -> float:
        """Global element size: mesh.size, or for "auto" min(R/5, λ_c/AUTO_ELEMENTS_PER_WAVELENGTH)."""
        size = self.data["mesh"]["size"]
        if size != "auto":
            return size
        par = self.parameters()
        return min(par.radius / 5, par.critical_wavelength / AUTO_ELEMENTS_PER_WAVELENGTH)

    def resolution_warnings(self) -> list:
        """Why the mesh may not resolve what the scene asks (empty when it does)."""
        out = []
        par, h = self.parameters(), self.mesh_size
        per_wave = par.critical_wavelength / h
        if self.asks("buckling") and per_wave < MIN_ELEMENTS_PER_WAVELENGTH:
            out.append(f"mesh.size = {h:.4g}: {per_wave:.2g} elements per critical wavelength "
                       f"λ_c = 2πR γ^(-1/4) = {par.critical_wavelength:.4g} (fewer than "
                       f"{MIN_ELEMENTS_PER_WAVELENGTH}): buckling modes near l_c = {par.critical_l:.3g} are "
                       f"not resolved; use mesh.size <= {par.critical_wavelength / AUTO_ELEMENTS_PER_WAVELENGTH:.3g} "
                       "or \"auto\"")
        R = self.data["shell"]["radius"]
        for i, imp in enumerate(self.data.get("imperfection", ())):
            if imp["kind"] in ("dimple", "random") and imp["mesh_size"]:
                across = self._dimple_angle(imp) * R / imp["mesh_size"]
                if across < MIN_DIMPLE_ELEMENTS:
                    out.append(f"imperfection.{i}.mesh_size = {imp['mesh_size']:.4g}: {across:.3g} elements across "
                               f"the dimple's half-width β0R = {self._dimple_angle(imp) * R:.4g} (fewer than "
                               f"{MIN_DIMPLE_ELEMENTS}); use mesh_size <= "
                               f"{self._dimple_angle(imp) * R / MIN_DIMPLE_ELEMENTS:.3g} or 0")
        if self.disclinations():
            a = self.data["defects"]["core"]
            across = a / self.core_size
            if across < MIN_ELEMENTS_PER_CORE:
                out.append(f"mesh.core_size = {self.core_size:.4g}: {across:.2g} elements across a defect core "
                           f"a = {a:.4g} (fewer than {MIN_ELEMENTS_PER_CORE}); use mesh.core_size <= "
                           f"{a / MIN_ELEMENTS_PER_CORE:.3g}")
        return out

    def disclinations(self) -> list:
        """The layout's :class:`~fem_shells.physics.defects.Disclination` list (position, charge, angle_deficit)."""
        d = self.data["defects"]
        return _defects.layout_disclinations(d["layout"], d["sites"], d["counts"], d["orientation"])

    def imperfections(self) -> list:
        """The rest shape's imperfections as :mod:`~fem_shells.shapes.imperfections` terms, in
        lengths: δ = amplitude·h, β0 = angle or width·γ^(−1/4); a random table gives its dimples."""
        h = self.parameters().thickness
        out = []
        for imp in self.data.get("imperfection", ()):
            if imp["kind"] == "harmonic":
                out.append(_imperfections.Harmonics(tuple((t["l"], t["m"], t["amplitude"] * h) for t in imp["terms"])))
            elif imp["kind"] == "mode":
                points, displacement = _imperfections.read_mode(imp["folder"], imp["index"])
                out.append(_imperfections.ModeShape.from_nodes(points, displacement, imp["amplitude"] * h, imp["lmax"]))
            elif imp["kind"] == "dimple":
                out.append(_imperfections.Dimple(tuple(imp["direction"]), imp["amplitude"] * h, self._dimple_angle(imp)))
            else:
                out += _imperfections.random_dimples(imp["count"], imp["amplitude"] * h, imp["sigma"],
                                                     self._dimple_angle(imp), imp["seed"])
        return out

    def _dimple_angle(self, imp: dict) -> float:
        return imp["angle"] or imp["width"] * self.parameters().gamma ** -0.25

    def refinement_zones(self) -> list:
        """(axis, element size, zone radius, the axis a mesh node) where the mesh is refined:
        DIMPLE_ZONE·β0·R about every dimple's axis; about the probe ([analysis.probe]) a node at the
        probed point with elements ℓ/PROBE_ELEMENTS (ℓ = γ^(-1/4) R) within two of them, graded
        back (the pinched sphere's recipe: the point load's error falls as the size²)."""
        R, out = self.data["shell"]["radius"], []
        for imp in self.data.get("imperfection", ()):
            if imp["kind"] in ("harmonic", "mode"):
                continue
            beta0 = self._dimple_angle(imp)
            size = imp["mesh_size"] or min(self.mesh_size, beta0 * R / DIMPLE_ELEMENTS)
            axes = ([imp["direction"]] if imp["kind"] == "dimple" else
                    [d.direction for d in _imperfections.random_dimples(imp["count"], 1.0, 0.0, beta0, imp["seed"])])
            out += [(tuple(float(c) for c in a), size, DIMPLE_ZONE * beta0 * R, False) for a in axes]
        if self.asks("probe"):
            ell = self.parameters().gamma ** -0.25 * R
            probe = self.data["analysis.probe"]
            size = probe["mesh_size"] or min(self.mesh_size, ell / PROBE_ELEMENTS)
            out.append((tuple(float(c) for c in probe["direction"]), size, 2 * size, True))
        return out

    @property
    def core_size(self) -> float:
        """mesh.core_size, or a/2 (for mesh.size = "auto" at most the global size)."""
        m = self.data["mesh"]
        if m["core_size"]:
            return m["core_size"]
        half_core = self.data["defects"]["core"] / 2
        return min(half_core, self.mesh_size) if m["size"] == "auto" else half_core


def _parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value, or a bare word taken as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _flatten_sections(raw: dict) -> dict:
    """{'analysis': {'buckling': {...}}} → {'analysis.buckling': {...}}."""
    out = {}
    for name, body in raw.items():
        if name == "imperfection":
            if not isinstance(body, list) or not all(isinstance(b, dict) for b in body):
                raise SceneError("imperfection: must be an array of tables, [[imperfection]] (one per imperfection)")
            out[name] = [dict(b) for b in body]
            continue
        if not isinstance(body, dict):
            raise SceneError(f"{name}: top-level keys must be sections like [shell], got a value")
        if name == "analysis":
            for sub, subbody in body.items():
                if not isinstance(subbody, dict):
                    raise SceneError(f"analysis.{sub}: must be a section [analysis.{sub}]")
                out[f"analysis.{sub}"] = subbody
        else:
            out[name] = body
    return out


def apply_overrides(sections: dict, overrides) -> dict:
    """Apply ``["shell.young=2.0", ...]``: set key ``young`` of section ``shell``."""
    for item in overrides or ():
        if "=" not in item:
            raise SceneError(f"--set {item!r}: expected KEY=VALUE, e.g. shell.young=2.0")
        key, text = item.split("=", 1)
        section, _, name = key.strip().rpartition(".")
        if not section:
            raise SceneError(f"--set {key!r}: name the section too, e.g. shell.{key.strip()}")
        sections.setdefault(section, {})[name] = _parse_value(text.strip())
    return sections


def resolve(sections: dict) -> Scene:
    """Check every section and key and fill in defaults; raise SceneError on bad input."""
    data = {}
    sections = _merge_imperfection_overrides(sections)
    tables = [_resolve_imperfection(i, body) for i, body in enumerate(sections.pop("imperfection", []))]
    for name, body in sections.items():
        if name not in SCHEMA:
            raise SceneError(f"[{name}]: unknown section; allowed: {', '.join(SCHEMA)}")
        fields = {f.name: f for f in SCHEMA[name]}
        for key in body:
            if key not in fields:
                raise SceneError(f"{name}.{key}: unknown key; allowed: {', '.join(fields)}")
        data[name] = {f.name: f.check(name, body.get(f.name, f.default)) for f in SCHEMA[name]}
    for name in ALWAYS:
        data.setdefault(name, {f.name: f.default for f in SCHEMA[name]})
    if tables:
        data["imperfection"] = tables
    scene = Scene(data)
    _check_consistency(scene, sections)
    return scene


def _merge_imperfection_overrides(sections: dict) -> dict:
    """``--set imperfection.N.key=value`` (section ``imperfection.N``) into the N-th table."""
    sections = dict(sections)
    tables = [dict(t) for t in sections.get("imperfection", [])]
    for name in [n for n in sections if n.startswith("imperfection.")]:
        index = name.split(".", 1)[1]
        if not index.isdigit() or int(index) >= len(tables):
            raise SceneError(f"--set {name}.…: the scene has {len(tables)} [[imperfection]] table(s), numbered "
                             f"from 0; use imperfection.0.amplitude=… for the first")
        tables[int(index)].update(sections.pop(name))
    if tables:
        sections["imperfection"] = tables
    return sections


def _resolve_imperfection(i: int, body: dict) -> dict:
    """One [[imperfection]] table checked (its kind's keys only) and filled with defaults."""
    where = f"imperfection.{i}"
    fields = {f.name: f for f in IMPERFECTION_FIELDS}
    kind = fields["kind"].check(where, body.get("kind", "dimple"))
    for key in body:
        if key not in IMPERFECTION_KEYS[kind]:
            raise SceneError(f"{where}.{key}: not a key of kind = {kind!r}; allowed: {', '.join(IMPERFECTION_KEYS[kind])}")
    imp = {f.name: f.check(where, body.get(f.name, f.default)) for f in IMPERFECTION_FIELDS}
    if kind == "harmonic":
        if not imp["terms"]:
            raise SceneError(f"{where}.terms: kind 'harmonic' needs terms = [{{l = 2, m = 0, amplitude = 0.1}}, ...]")
        for j, t in enumerate(imp["terms"]):
            ok = isinstance(t, dict) and set(t) == {"l", "m", "amplitude"} and all(
                isinstance(t[k], int) and not isinstance(t[k], bool) for k in ("l", "m")) and _is_number(t["amplitude"])
            if not ok or not 2 <= t["l"] <= LMAX_LIMIT or abs(t["m"]) > t["l"]:
                raise SceneError(f"{where}.terms[{j}]: expected {{l = L, m = M, amplitude = δ/h}} with integers "
                                 f"2 <= L <= {LMAX_LIMIT}, |M| <= L (l = 0 is shell.radius, l = 1 a translation), "
                                 f"got {t!r}")
            imp["terms"][j] = {"l": t["l"], "m": t["m"], "amplitude": float(t["amplitude"])}
        return imp
    if kind == "mode":
        if not imp["folder"]:
            raise SceneError(f"{where}.folder: kind 'mode' needs folder = the output folder of a buckling run")
        try:
            _imperfections.read_mode(imp["folder"], imp["index"])
        except (OSError, KeyError, ValueError) as err:
            raise SceneError(f"{where}.folder: {err}") from None
        return imp
    if (imp["width"] > 0) == (imp["angle"] > 0):
        raise SceneError(f"{where}: give width (λ) or angle (β0), exactly one of them, > 0")
    if kind == "dimple":
        axis = imp["direction"]
        if len(axis) != 3 or not all(_is_number(c) for c in axis) or math.hypot(*axis) == 0:
            raise SceneError(f"{where}.direction: expected a non-zero vector [x, y, z], got {axis!r}")
        imp["direction"] = [float(c) for c in axis]
    else:
        if imp["count"] < 1:
            raise SceneError(f"{where}.count: kind 'random' needs count >= 1 dimples")
        if not imp["amplitude"] > 0:
            raise SceneError(f"{where}.amplitude: the median depth δ/h of random dimples must be > 0")
    return imp


def _check_imperfections(scene: Scene) -> None:
    """Imperfections the shell can carry: a thickness to measure them in, dimples narrower than
    the sphere, and dents that do not reach the centre (where the surface would fold through itself)."""
    tables = scene.data.get("imperfection", [])
    if not tables:
        return
    par = scene.parameters()
    if par.bending_model == "none" or par.bending <= 0:
        raise SceneError("imperfection: amplitudes are in units of the thickness h = √(12(1−ν²)κ/Y), which a "
                         "membrane (bending_model = 'none' or κ = 0) has not; give the shell a bending rigidity")
    for i, imp in enumerate(tables):
        if imp["kind"] in ("dimple", "random"):
            beta0 = scene._dimple_angle(imp)
            if beta0 < MIN_DIMPLE_ANGLE:
                raise SceneError(f"imperfection.{i}: β0 = {beta0:.4g} rad is narrower than {MIN_DIMPLE_ANGLE:g} rad "
                                 "(no mesh resolves it); use a larger angle or width")
            if 3 * beta0 > math.pi:
                raise SceneError(f"imperfection.{i}: the dimple is wider than the sphere: β0 = {beta0:.4g} rad "
                                 f"(3β0 > π, the Gaussian has not decayed at the antipode); use angle <= "
                                 f"{math.pi / 3:.4g} or width <= {math.pi / 3 * par.gamma ** 0.25:.4g}")
    reach = _imperfections.offset_bound(scene.imperfections())
    R = scene["shell"]["radius"]
    if reach >= R:
        raise SceneError(f"imperfection: the offsets reach {reach:.4g} (a bound of |w̄|), at least the radius "
                         f"R = {R:g}: an inward dent would pass through the centre and fold the surface "
                         f"through itself; use amplitudes whose sum is below {R / par.thickness:.4g} "
                         f"(δ/h with h = {par.thickness:.4g})")


def _check_consistency(scene: Scene, given: dict) -> None:
    shell, mesh, load = scene["shell"], scene["mesh"], scene["load"]
    given_as = f"R = {shell['radius']:g}, Y = {shell['young']:g}, κ = {shell['bending']:g}, γ = {shell['fvk']:g}"
    try:
        derived = scene.derived()
    except (OverflowError, ZeroDivisionError, ValueError) as err:
        raise SceneError(f"shell: {given_as} give no finite derived numbers ({err}); "
                         "use magnitudes within about 1e±100") from None
    bad = [k for k, v in derived.items() if not (math.isfinite(v) and v > 0)]
    if bad:
        raise SceneError(f"shell: {given_as} give {', '.join(bad)} outside (0, inf); "
                         "use magnitudes within about 1e±100")
    if "bending" in given.get("shell", {}) and "fvk" in given.get("shell", {}):
        raise SceneError("shell.bending and shell.fvk: give one of them, not both (fvk sets κ = Y R²/γ)")
    if isinstance(mesh["size"], str) and mesh["size"] != "auto":
        raise SceneError(f"mesh.size: expected a number or \"auto\", got {mesh['size']!r}")
    if scene.mesh_size > shell["radius"]:
        raise SceneError(f"mesh.size: {mesh['size']} is larger than shell.radius {shell['radius']}; "
                         "use a size of at most R (R/5 or less for accuracy)")
    _check_defects(scene, given.get("defects", {}))
    _check_imperfections(scene)
    if scene.asks("equilibrium"):
        eq = given.get("analysis.equilibrium", {})
        if load["control"] == "pressure" and "volume_ratio" in eq:
            raise SceneError("analysis.equilibrium.volume_ratio: needs load.control = 'volume'; "
                             "under pressure control give pressure or pressure_ratio")
        if load["control"] == "volume" and ("pressure" in eq or "pressure_ratio" in eq):
            raise SceneError("analysis.equilibrium.pressure: needs load.control = 'pressure'; "
                             "under volume control give volume_ratio")
        if "pressure" in eq and "pressure_ratio" in eq:
            raise SceneError("analysis.equilibrium.pressure and pressure_ratio: give one of them")
    shift_ratio = scene["analysis.buckling"]["shift_ratio"] if scene.asks("buckling") else 0.0
    if shift_ratio:
        if scene["analysis.buckling"]["onset"] != "linearised":
            raise SceneError("analysis.buckling.shift_ratio: only for onset = 'linearised'; the 'path' onset "
                             "chooses its own shifts (remove shift_ratio or set onset = 'linearised')")
        if shell["bending_model"] == "none":
            raise SceneError("analysis.buckling.shift_ratio: is a ratio to p_c = 4 sqrt(κY)/R², which a pure "
                             "membrane (shell.bending_model = 'none') has not; remove shift_ratio")
        if scene.asks("equilibrium") and load["control"] == "pressure":
            base = scene["analysis.equilibrium"]
            base_ratio = base["pressure_ratio"] or base["pressure"] / scene.parameters().critical_pressure
            if shift_ratio <= base_ratio:
                raise SceneError(f"analysis.buckling.shift_ratio: {shift_ratio:g} is not above the base state's "
                                 f"p/p_c = {base_ratio:g} (analysis.equilibrium); the shift must lie above it, "
                                 "just above the levels wanted")
    if scene.asks("probe"):
        axis = scene["analysis.probe"]["direction"]
        if len(axis) != 3 or not all(_is_number(c) for c in axis) or math.hypot(*axis) == 0:
            raise SceneError(f"analysis.probe.direction: expected a non-zero vector [x, y, z], got {axis!r}")
        if shell["bending_model"] == "none":
            raise SceneError("analysis.probe: pressure_ratio is p/p_c = 4√(κY)/R², which a membrane "
                             "(shell.bending_model = 'none') has not; give the shell a bending rigidity")
        if load["control"] != "pressure":
            raise SceneError("analysis.probe: the probe holds the pressure p0 fixed; set load.control = 'pressure'")
    if scene.asks("knockdown") and load["control"] != "pressure":
        raise SceneError("analysis.knockdown: the knockdown is the first critical point of the path under "
                         "pressure control; set load.control = 'pressure'")
    if scene.asks("cycle") and load["control"] == "volume" and scene["analysis.cycle"]["p_max"]:
        raise SceneError("analysis.cycle.p_max: needs load.control = 'pressure'; a volume-controlled "
                         "cycle deflates to analysis.cycle.v_min")


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_defects(scene: Scene, given: dict) -> None:
    d = scene["defects"]
    if d["layout"] != "custom" and d["sites"]:
        raise SceneError("defects.sites: only used with defects.layout = 'custom'")
    if d["layout"] != "euler" and d["counts"]:
        raise SceneError("defects.counts: only used with defects.layout = 'euler'")
    angles = d["orientation"]
    if len(angles) != 3 or not all(_is_number(a) for a in angles):
        raise SceneError(f"defects.orientation: expected three ZYZ Euler angles in degrees [α, β, γ], "
                         f"got {angles!r}")
    if d["layout"] == "euler":
        if not d["counts"]:
            raise SceneError("defects.counts: layout 'euler' needs counts = [n3, n4, n5] with 3·n3 + 2·n4 + n5 = 12")
        try:
            _defects.check_euler_counts(d["counts"])
        except ValueError as err:
            raise SceneError(f"defects.counts: {err}") from None
    if d["layout"] == "custom":
        if not d["sites"]:
            raise SceneError("defects.sites: layout 'custom' needs sites = [{position = [x, y, z], charge = q}, ...]")
        for i, site in enumerate(d["sites"]):
            _check_site(f"defects.sites[{i}]", site)
    found = scene.disclinations()
    if found:
        total = sum(x.angle_deficit for x in found)
        if abs(total - _defects.TOTAL_DEFICIT) > 1e-9:
            raise SceneError(f"defects.sites: angle deficits sum to {total / math.pi:.6g}π (Σq = "
                             f"{sum(x.charge for x in found):.6g}); Gauss–Bonnet on a closed shell needs "
                             f"Σs = 4π (Euler: Σq = 12)")
        R, a = scene["shell"]["radius"], d["core"]
        gap = _defects.min_geodesic_distance(found, R)
        if gap < 2 * a:
            raise SceneError(f"defects.core: two defects are {gap:.4g} apart, closer than two cores "
                             f"(2a = {2 * a:.4g}); move them apart or use a smaller core")
        if scene.core_size > scene.mesh_size:
            raise SceneError(f"mesh.core_size: {scene.core_size:g} exceeds mesh.size {scene.mesh_size:g}")


def _check_site(where: str, site) -> None:
    """One custom site: a position and exactly one of charge q < 6 or deficit s < 2π (non-zero)."""
    if not isinstance(site, dict) or "position" not in site or not set(site) <= {"position", "charge", "deficit"}:
        raise SceneError(f"{where}: expected {{position = [x, y, z], charge = q}} or "
                         f"{{position = [x, y, z], deficit = s}}, got {site!r}")
    if ("charge" in site) == ("deficit" in site):
        raise SceneError(f"{where}: give charge (q) or deficit (s = qπ/3), exactly one of them, got {site!r}")
    pos = site["position"]
    if not isinstance(pos, list) or len(pos) != 3 or not all(_is_number(c) for c in pos):
        raise SceneError(f"{where}.position: expected three numbers [x, y, z], got {pos!r}")
    if math.hypot(*pos) == 0:
        raise SceneError(f"{where}.position: must not be the origin (it is projected onto the sphere)")
    key, limit, text = (("charge", 6, "6 (coordination z = 6 − q > 0)") if "charge" in site
                        else ("deficit", 2 * math.pi, "2π (cone angle 2π − s > 0)"))
    value = site[key]
    if not _is_number(value) or value == 0 or value >= limit:
        raise SceneError(f"{where}.{key}: expected a non-zero number below {text}, got {value!r}")


def load_scene(path: str | Path | None, overrides=()) -> Scene:
    """Read a TOML scene (or only defaults when ``path`` is None) and apply ``--set`` overrides."""
    sections: dict = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise SceneError(f"scene file {str(path)!r}: not found")
        try:
            raw = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as err:
            raise SceneError(f"scene file {str(path)!r}: invalid TOML: {err}") from None
        except UnicodeDecodeError:
            raise SceneError(f"scene file {str(path)!r}: not UTF-8 text (TOML files are UTF-8)") from None
        sections = _flatten_sections(raw)
    return resolve(apply_overrides(sections, overrides))


def to_toml(scene: Scene) -> str:
    """The resolved scene as TOML text (reads back to the same Scene)."""
    unused = _unused_alternatives(scene)
    lines = []
    for name, body in scene.data.items():
        if name == "imperfection":
            for imp in body:
                lines += ["[[imperfection]]"] + [f"{k} = {_toml_value(imp[k])}" for k in IMPERFECTION_KEYS[imp["kind"]]
                                                 if imp[k] or k == "amplitude"] + [""]
            continue
        lines.append(f"[{name}]")
        for key, value in body.items():
            if (name, key) not in unused:
                lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def _unused_alternatives(scene: Scene) -> set:
    """Keys of which the scene uses the other alternative (writing both would be refused)."""
    unused = {("shell", "bending" if scene["shell"]["fvk"] > 0 else "fvk")}
    if scene.asks("equilibrium"):
        eq = scene["analysis.equilibrium"]
        if scene["load"]["control"] == "volume":
            unused |= {("analysis.equilibrium", "pressure"), ("analysis.equilibrium", "pressure_ratio")}
        else:
            unused |= {("analysis.equilibrium", "volume_ratio"),
                       ("analysis.equilibrium", "pressure" if eq["pressure_ratio"] else "pressure_ratio")}
    return unused


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} as TOML")


def schema_markdown() -> str:
    """docs/scenes.md: one table per section, from ``SCHEMA``."""
    out = ["# Scene files", "",
           "Generated from `fem_shells/scene.py` by `fem-shells schema` (a test keeps this file in step).",
           "A scene is a TOML file; `[analysis.*]` sections are run only when present.",
           "Any key can be overridden: `fem-shells run SCENE --set shell.young=2.0`.", ""]
    for name, fields in SCHEMA.items():
        out += [f"## [{name}]", "", "| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
        for f in fields:
            kinds = f.kind if isinstance(f.kind, tuple) else (f.kind,)
            out.append(f"| `{f.name}` | {'/'.join(k.__name__ for k in kinds)} | `{_toml_value(f.default)}` "
                       f"| {f.unit} | {f.doc} |")
        out.append("")
    out += ["## [[imperfection]]", "", "An array of tables, one per imperfection of the rest shape; each kind reads "
            "the keys listed for it (docs/imperfections.md).", "",
            "| key | type | default | unit | kinds | meaning |", "|---|---|---|---|---|---|"]
    for f in IMPERFECTION_FIELDS:
        kinds = ", ".join(k for k, keys in IMPERFECTION_KEYS.items() if f.name in keys)
        out.append(f"| `{f.name}` | {'/'.join(k.__name__ for k in (f.kind if isinstance(f.kind, tuple) else (f.kind,)))} "
                   f"| `{_toml_value(f.default)}` | {f.unit} | {kinds} | {f.doc} |")
    out.append("")
    return "\n".join(out)
