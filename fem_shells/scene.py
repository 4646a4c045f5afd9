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
LMAX_LIMIT = 40  # 3j tables and harmonic evaluations grow as l^3 and l^2: beyond 40 is not spectroscopy
SCHEMA: dict[str, list[Field]] = {
    "shell": [
        Field("radius", NUMBER, 1.0, "length", "R, radius of the reference sphere", low=0.0),
        Field("young", NUMBER, 1.0e4, "force/length", "Y, 2D Young's modulus (Y = E h)", low=0.0),
        Field("poisson", NUMBER, 1.0 / 3.0, "1", "ν, Poisson ratio, in (−1, 1/2)", low=-1.0, high=0.5),
        Field("bending", NUMBER, 1.0, "energy", "κ, bending rigidity E h³/12(1−ν²); give this or fvk", low=0.0),
        Field("fvk", NUMBER, 0.0, "1", "γ = Y R²/κ, Föppl–von Kármán number; sets κ when given (0: use bending)", at_least=0),
        Field("rest_curvature", str, "sphere", "-", "rest curvature b̄: 'sphere' (stress-free) or 'flat' (b̄ = 0)",
              choices=("sphere", "flat")),
        Field("rest_mean_curvature", NUMBER, 0.0, "1/length", "H0 of the 'sphere' rest curvature (0: 1/R)", at_least=0),
        Field("bending_model", str, "koiter", "-", "'koiter' (Kirchhoff–Love, HHJ) or 'none' (pure membrane)",
              choices=("koiter", "none")),
    ],
    "defects": [
        Field("layout", str, "none", "-", "disclination layout", choices=_defects.LAYOUTS),
        Field("core", NUMBER, 0.1, "length", "a, defect core size (lattice spacing)", low=0.0),
        Field("sites", list, [], "-", "custom layout: list of {position = [x, y, z], charge = q}"),
        Field("metric", str, "fem", "-", "conformal factor ω of the rest metric: 'fem' (P2 Poisson solve) or "
              "'closed_form' (regularised point sources)", choices=("fem", "closed_form")),
        Field("rest_area_ratio", NUMBER, 1.0, "1", "rest area ∫e^{2ω}dA / 4πR² (sets the constant of ω)", low=0.0),
        Field("ramp_steps", int, 10, "1", "steps of the metric ramp ω → tω, t = 0 → 1 (halved on failure)", low=0),
        Field("branch", str, "outward", "-", "'outward' (cones), 'inward' (dimples): the sign of the seed "
              "±seed_amplitude·R·ψ·x̂ added each ramp step; 'none': no seed", choices=("outward", "inward", "none")),
        Field("seed_amplitude", NUMBER, 0.01, "1", "seed displacement at a defect, in units of R", at_least=0),
    ],
    "mesh": [
        Field("size", NUMBER, 0.2, "length", "global element size h (at most R)", low=0.0),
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
        Field("rtol", NUMBER, 1e-10, "1", "Newton: residual tolerance relative to max(‖R₀‖, |p|·‖dV/dw‖) of each load step", low=0.0),
        Field("atol", NUMBER, 1e-12, "energy/length", "Newton: absolute residual norm", low=0.0),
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
    ],
    "analysis.spectroscopy": [
        Field("lmax", int, 12, "1", f"largest l of Q_l and W_l (1 to {LMAX_LIMIT})", low=0,
              high=LMAX_LIMIT + 1),
        Field("estimator", str, "surface", "-", "'surface' (∫|φ|Y*dΩ) or 'vertex' (the paper's D)",
              choices=("surface", "vertex")),
    ],
}
ALWAYS = ("shell", "defects", "mesh", "load", "solver", "output")
ANALYSES = tuple(s for s in SCHEMA if s.startswith("analysis."))


@dataclass(frozen=True)
class Scene:
    """A resolved scene: ``data[section][key]`` for every section it has."""

    data: dict

    def __getitem__(self, section: str) -> dict:
        return self.data[section]

    def asks(self, analysis: str) -> bool:
        """True when ``[analysis.<analysis>]`` is in the scene."""
        return f"analysis.{analysis}" in self.data

    @property
    def bending(self) -> float:
        """κ, from ``bending`` or from ``fvk``: κ = Y R²/γ."""
        s = self.data["shell"]
        return s["young"] * s["radius"] ** 2 / s["fvk"] if s["fvk"] > 0 else s["bending"]

    def derived(self) -> dict:
        """γ, h, h/R, p_c = 4√(κY)/R², l_c with l_c(l_c+1) = √γ, H0."""
        s = self.data["shell"]
        R, Y, nu, kappa = s["radius"], s["young"], s["poisson"], self.bending
        fvk = Y * R**2 / kappa
        h = math.sqrt(12 * (1 - nu**2) * kappa / Y)
        return {
            "bending": kappa,
            "fvk": fvk,
            "thickness": h,
            "aspect_ratio": h / R,
            "p_c_classical": 4 * math.sqrt(kappa * Y) / R**2,
            "l_c": (math.sqrt(1 + 4 * math.sqrt(fvk)) - 1) / 2,
            "rest_mean_curvature": s["rest_mean_curvature"] or 1 / R,
            "lattice_ratio": R / self.data["defects"]["core"],
        }

    def disclinations(self) -> list:
        d = self.data["defects"]
        return _defects.layout_disclinations(d["layout"], d["sites"])

    @property
    def core_size(self) -> float:
        m = self.data["mesh"]
        return m["core_size"] or self.data["defects"]["core"] / 2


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
            raise SceneError(f"--set {key!r}: name the section too, e.g. shell.{key}")
        sections.setdefault(section, {})[name] = _parse_value(text.strip())
    return sections


def resolve(sections: dict) -> Scene:
    """Check every section and key and fill in defaults; raise SceneError on bad input."""
    data = {}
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
    scene = Scene(data)
    _check_consistency(scene, sections)
    return scene


def _check_consistency(scene: Scene, given: dict) -> None:
    shell, mesh, load = scene["shell"], scene["mesh"], scene["load"]
    if "bending" in given.get("shell", {}) and "fvk" in given.get("shell", {}):
        raise SceneError("shell.bending and shell.fvk: give one of them, not both (fvk sets κ = Y R²/γ)")
    if mesh["size"] > shell["radius"]:
        raise SceneError(f"mesh.size: {mesh['size']} is larger than shell.radius {shell['radius']}; "
                         "use a size of at most R (R/5 or less for accuracy)")
    _check_defects(scene, given.get("defects", {}))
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


def _check_defects(scene: Scene, given: dict) -> None:
    d = scene["defects"]
    if d["layout"] != "custom" and d["sites"]:
        raise SceneError("defects.sites: only used with defects.layout = 'custom'")
    if d["layout"] == "custom":
        if not d["sites"]:
            raise SceneError("defects.sites: layout 'custom' needs sites = [{position = [x, y, z], charge = q}, ...]")
        for i, site in enumerate(d["sites"]):
            where = f"defects.sites[{i}]"
            if not isinstance(site, dict) or set(site) != {"position", "charge"}:
                raise SceneError(f"{where}: expected {{position = [x, y, z], charge = q}}, got {site!r}")
            pos = site["position"]
            if (not isinstance(pos, list) or len(pos) != 3
                    or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in pos)):
                raise SceneError(f"{where}.position: expected three numbers [x, y, z], got {pos!r}")
            if math.hypot(*pos) == 0:
                raise SceneError(f"{where}.position: must not be the origin (it is projected onto the sphere)")
            q = site["charge"]
            if isinstance(q, bool) or not isinstance(q, (int, float)) or q == 0:
                raise SceneError(f"{where}.charge: expected a non-zero number q = 6 − z, got {q!r}")
    found = scene.disclinations()
    if found:
        total = sum(x.charge for x in found)
        if abs(total - _defects.EULER_TOTAL_CHARGE) > 1e-9:
            raise SceneError(f"defects.sites: charges sum to {total:g}; Euler's formula on a closed shell "
                             f"needs Σq = 12 (Σ angle deficits = 4π)")
        R, a = scene["shell"]["radius"], d["core"]
        gap = _defects.min_geodesic_distance(found, R)
        if gap < 2 * a:
            raise SceneError(f"defects.core: two defects are {gap:.4g} apart, closer than two cores "
                             f"(2a = {2 * a:.4g}); move them apart or use a smaller core")
        if scene.core_size > scene["mesh"]["size"]:
            raise SceneError(f"mesh.core_size: {scene.core_size:g} exceeds mesh.size {scene['mesh']['size']:g}")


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
    return "\n".join(out)
