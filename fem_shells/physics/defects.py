"""Disclination layouts on the sphere: positions, charges, angle deficits, their energy.

A disclination of charge q (coordination z = 6 − q) is a cone point of angle
deficit s = qπ/3 (radians). Gauss–Bonnet on a closed genus-0 shell fixes
Σs = 4π (Euler: Σq = 12). Layouts:

* ``icosahedral``, ``octahedral``, ``tetrahedral``: 12 × q = 1, 6 × 2, 4 × 3
  at the vertices of the solid;
* ``dodecahedron_cones``, ``cube_cones``: the duals' cone sets, 20 × s = π/5
  and 8 × s = π/2 at the face centres of the icosahedron and octahedron
  above (so dual and solid share a frame);
* ``euler``: the class {n3, n4, n5} (3n3 + 2n4 + n5 = 12; charges 3, 2, 1)
  at the minimum of the continuum elastic energy, :func:`minimal_energy_layout`;
* ``custom``: sites given one by one (charge q or deficit s).

Every layout is then turned by ``orientation`` = ZYZ Euler angles (α, β, γ)
in degrees: x ↦ Rz(α) Ry(β) Rz(γ) x (:func:`rotation_zyz`).

Elastic energy (Bowick, Nelson, Travesset, PRB 62, 8738 (2000)): the Airy
stress function φ of a sphere of radius R obeys Δ²φ/Y = ρ, with
ρ = Σ_k s_k δ_k − 1/R² (defect density minus Gaussian curvature; ∫ρ = 0).
Its energy ∫(Δφ)²/2Y is

    E = (Y/2) Σ_{i,j} s_i s_j Γ(x_i, x_j) = (Y R²/8π) Σ_{i,j} s_i s_j χ(β_ij),

with Γ = R² χ/4π the Green's function of Δ² on the sphere, Δ²Γ = δ − 1/(4πR²),
∫Γ dA = 0 (so the uniform curvature drops out). Solving that ODE in
z = (1 − cos β)/2 (docs/defect_layouts.md) gives

    χ(β) = 1 + ∫_0^z ln u/(1 − u) du = 1 − π²/6 + Li₂(1 − z),

finite at β = 0 (χ(0) = 1: the self-energy of a point disclination is finite),
and ΔΓ = (1/4π)[ln((1 − cos β)/2) + 1], the zero-mean Green's function of Δ.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import ConvexHull
from scipy.special import spence

EULER_TOTAL_CHARGE = 12.0         # Euler: Σq on a closed genus-0 shell
TOTAL_DEFICIT = 4 * np.pi         # Gauss–Bonnet: Σs = (π/3) Σq
EULER_CHARGES = (3.0, 2.0, 1.0)   # the charges of the n3, n4, n5 disclinations
MULTI_STARTS = 48                 # random starts of the "euler" minimisation
LAYOUT_SEED = 2000                # numpy seed of those starts (fixed: layouts are reproducible)


@dataclass(frozen=True)
class Disclination:
    """A point defect: ``position`` a unit vector, ``charge`` q = 6 − z = 3s/π."""

    position: tuple[float, float, float]
    charge: float

    @property
    def angle_deficit(self) -> float:
        """s = qπ/3 (radians)."""
        return self.charge * np.pi / 3

    @classmethod
    def from_deficit(cls, position, deficit: float) -> "Disclination":
        """The disclination of angle deficit ``deficit`` s (radians), q = 3s/π."""
        return cls(tuple(position), 3 * float(deficit) / np.pi)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _icosahedron_vertices() -> np.ndarray:
    g = (1 + 5**0.5) / 2
    v = [(0, s1, s2 * g) for s1 in (-1, 1) for s2 in (-1, 1)]
    v = v + [(a[1], a[2], a[0]) for a in v] + [(a[2], a[0], a[1]) for a in v]
    return _unit(v)


def _octahedron_vertices() -> np.ndarray:
    return np.vstack([np.eye(3), -np.eye(3)])


def _tetrahedron_vertices() -> np.ndarray:
    return _unit([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)])


def _dual_vertices(vertices: np.ndarray) -> np.ndarray:
    """Face centres (projected on the sphere) of the convex hull of ``vertices``.

    Hull triangles are merged by their plane, so a pentagon counts once."""
    hull = ConvexHull(vertices)
    normals = hull.equations[:, :3]
    _, face = np.unique(np.round(normals, 9), axis=0, return_inverse=True)
    return _unit(np.array([normals[face.ravel() == k].mean(axis=0) for k in range(face.max() + 1)]))


# layout name -> (unit vertices, charge of each): lattice disclinations at a solid's vertices,
PLATONIC_LAYOUTS = {
    "icosahedral": (_icosahedron_vertices, 1.0),
    "octahedral": (_octahedron_vertices, 2.0),
    "tetrahedral": (_tetrahedron_vertices, 3.0),
}
# and the duals' cone sets (non-integer charges)
CONE_LAYOUTS = {
    "dodecahedron_cones": (lambda: _dual_vertices(_icosahedron_vertices()), 0.6),  # s = π/5
    "cube_cones": (lambda: _dual_vertices(_octahedron_vertices()), 1.5),           # s = π/2
}
SOLID_LAYOUTS = PLATONIC_LAYOUTS | CONE_LAYOUTS
LAYOUTS = ("none",) + tuple(SOLID_LAYOUTS) + ("euler", "custom")


def rotation_zyz(angles_degrees) -> np.ndarray:
    """R = Rz(α) Ry(β) Rz(γ) for ZYZ Euler angles (α, β, γ) in degrees (active: x ↦ R x)."""
    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    def ry(b):
        c, s = np.cos(b), np.sin(b)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    a, b, g = np.radians(np.asarray(angles_degrees, float))
    return rz(a) @ ry(b) @ rz(g)


# --- the elastic Green's function of the sphere --------------------------------------------

def biharmonic_green(cos_beta):
    """χ(β) = 1 + ∫_0^z ln u/(1−u) du, z = (1 − cos β)/2 (dimensionless).

    Γ = R²χ/4π solves Δ²Γ = δ − 1/(4πR²) with ∫Γ dA = 0 on the sphere of radius R.
    scipy's ``spence(z)`` is ∫_1^z ln u/(1−u) du, and spence(0) = π²/6."""
    z = (1 - np.clip(cos_beta, -1.0, 1.0)) / 2
    return 1 - np.pi**2 / 6 + spence(z)


def biharmonic_green_slope(cos_beta):
    """dχ/d(cos β) = −½ ln z/(1 − z), z = (1 − cos β)/2 (−∞ at β = 0, ½ at β = π)."""
    t = np.clip(cos_beta, -1.0, 1.0)
    w = (1 + t) / 2                                   # 1 − z, small near the antipode
    safe = np.where(w > 1e-8, w, 1.0)
    ratio = np.where(w > 1e-8, np.log1p(-safe) / safe, -1 - w / 2)   # ln(1−w)/w = ln z/(1−z)
    return -0.5 * ratio


def laplace_green(cos_beta):
    """Δ_S χ on the unit sphere: ln((1 − cos β)/2) + 1 = 4π × the zero-mean Green's function of Δ."""
    return np.log((1 - np.asarray(cos_beta, float)) / 2) + 1


def elastic_energy(positions, deficits, young: float = 1.0, radius: float = 1.0) -> float:
    """E = (Y R²/8π) Σ_{i,j} s_i s_j χ(β_ij) (energy; includes the finite self-energies i = j)."""
    x = _unit(positions)
    s = np.asarray(deficits, float)
    return float(young * radius**2 / (8 * np.pi) * s @ biharmonic_green(x @ x.T) @ s)


def _energy_and_gradient(flat: np.ndarray, s: np.ndarray) -> tuple[float, np.ndarray]:
    """E/(Y R²) and its gradient for unnormalised positions ``flat`` (3N) projected on the sphere."""
    x = flat.reshape(-1, 3)
    norm = np.linalg.norm(x, axis=1)
    u = x / norm[:, None]
    t = u @ u.T
    np.fill_diagonal(t, 0.0)                          # placeholder; the diagonal is χ(0) = 1, slope unused
    ss = np.outer(s, s)
    with np.errstate(divide="ignore", invalid="ignore"):   # coincident trial points in a line search
        chi = biharmonic_green(t)
        slope = biharmonic_green_slope(t)
    np.fill_diagonal(chi, 1.0)
    np.fill_diagonal(slope, 0.0)
    energy = np.sum(ss * chi) / (8 * np.pi)
    grad_u = (ss * slope) @ u / (4 * np.pi)           # ∂E/∂u_i = (2/8π) Σ_j s_i s_j χ'(t_ij) u_j
    grad_u -= np.sum(grad_u * u, axis=1)[:, None] * u
    return float(energy), (grad_u / norm[:, None]).ravel()


# --- the 19 Euler classes --------------------------------------------------------------------

def euler_classes() -> list[tuple[int, int, int]]:
    """All (n3, n4, n5) ≥ 0 with 3n3 + 2n4 + n5 = 12: the minimal defect sets of a closed shell."""
    return [(n3, n4, 12 - 3 * n3 - 2 * n4) for n3 in range(5) for n4 in range((12 - 3 * n3) // 2 + 1)]


def check_euler_counts(counts) -> tuple[int, int, int]:
    """``counts`` as (n3, n4, n5); ValueError unless three integers ≥ 0 with 3n3 + 2n4 + n5 = 12."""
    if (len(counts) != 3 or not all(isinstance(n, (int, np.integer)) and not isinstance(n, bool)
                                    for n in counts) or min(counts) < 0):
        raise ValueError(f"expected three integers [n3, n4, n5] >= 0, got {list(counts)!r}")
    n3, n4, n5 = (int(n) for n in counts)
    if 3 * n3 + 2 * n4 + n5 != 12:
        raise ValueError(f"3·n3 + 2·n4 + n5 = {3 * n3 + 2 * n4 + n5} for {[n3, n4, n5]}; Euler's formula "
                         "needs 12 (e.g. [0, 0, 12], [0, 6, 0], [4, 0, 0], [1, 2, 5])")
    return n3, n4, n5


def _canonical_frame(x: np.ndarray) -> np.ndarray:
    """Rotate so that site 0 is at +z and its nearest neighbour in the x–z plane, x > 0."""
    e3 = x[0]
    dots = x[1:] @ e3
    near = x[1 + int(np.argmax(np.where(dots < 1 - 1e-9, dots, -np.inf)))]
    e1 = _unit(near - (near @ e3) * e3)
    frame = np.array([e1, np.cross(e3, e1), e3])     # rows: new axes in old coordinates
    return x @ frame.T


@dataclass(frozen=True)
class MinimalLayout:
    """The best of ``starts`` minimisations for one class: positions (N×3), charges (N,), E/(Y R²)."""

    counts: tuple[int, int, int]
    positions: np.ndarray
    charges: np.ndarray
    energy: float            # E/(Y R²)
    hits: int                # starts that reached ``energy`` (to 1e-9 relative)
    starts: int
    gradient_norm: float     # |∂E/∂x| tangential, at the returned positions


@functools.lru_cache(maxsize=None)
def minimal_energy_layout(counts, starts: int = MULTI_STARTS, seed: int = LAYOUT_SEED) -> MinimalLayout:
    """Minimise E over the positions of the class ``counts`` = (n3, n4, n5): charges 3, 2, 1.

    ``starts`` uniform random configurations (numpy ``default_rng(seed)``), each
    relaxed by L-BFGS with the analytic gradient; the lowest wins and is put in
    :func:`_canonical_frame`. Sites are ordered q = 3, 2, 1. Deterministic."""
    n3, n4, n5 = check_euler_counts(tuple(counts))
    charges = np.repeat(EULER_CHARGES, (n3, n4, n5))
    s = charges * np.pi / 3
    rng = np.random.default_rng(seed)
    results = []
    for _ in range(starts):
        x0 = _unit(rng.normal(size=(len(s), 3))).ravel()
        res = minimize(_energy_and_gradient, x0, args=(s,), jac=True, method="L-BFGS-B",
                       options={"maxiter": 5000, "gtol": 1e-11, "ftol": 1e-15})
        results.append((float(res.fun), _unit(res.x.reshape(-1, 3))))
    energies = np.array([e for e, _ in results])
    best = int(np.argmin(energies))
    x = _canonical_frame(results[best][1])
    energy, grad = _energy_and_gradient(x.ravel(), s)
    hits = int(np.sum(energies <= energies[best] + 1e-9 * abs(energies[best])))
    x.setflags(write=False)
    charges.setflags(write=False)                     # the result is cached and shared
    return MinimalLayout((n3, n4, n5), x, charges, float(energy), hits, starts, float(np.linalg.norm(grad)))


# --- point groups ------------------------------------------------------------------------------

def symmetry_operations(positions, labels, tol: float = 1e-5) -> list[np.ndarray]:
    """All orthogonal maps (rotations and improper ones) taking the labelled point set onto itself.

    Candidates map site 0 and a site b not collinear with it onto every pair with
    the same labels and angle; a candidate is kept if it maps every site onto a site
    of the same label within ``tol``."""
    x = _unit(positions)
    lab = np.asarray(labels, float)
    if len(x) < 3:
        raise ValueError("a point group needs at least three sites")
    a = 0
    b = int(np.argmin(np.abs(x @ x[a])))
    if abs(x[a] @ x[b]) > 1 - 1e-9:
        raise ValueError("all sites on one axis: the symmetry group is continuous")

    def frame(p, q):
        e2 = _unit(q - (q @ p) * p)
        return np.array([p, e2, np.cross(p, e2)]).T

    source = frame(x[a], x[b])
    found = []
    for i in np.flatnonzero(np.isclose(lab, lab[a])):
        for j in np.flatnonzero(np.isclose(lab, lab[b])):
            if i == j or abs(x[i] @ x[j] - x[a] @ x[b]) > tol:
                continue
            target = frame(x[i], x[j])
            for sign in (1.0, -1.0):
                m = (target * [1.0, 1.0, sign]) @ source.T
                images = x @ m.T
                dist = np.linalg.norm(images[:, None, :] - x[None, :, :], axis=2)
                match = np.argmin(dist, axis=1)
                if (np.all(dist[np.arange(len(x)), match] < tol) and np.allclose(lab[match], lab)
                        and len(set(match)) == len(x)):
                    found.append(m)
    return found


def _axis_and_order(m: np.ndarray) -> tuple[np.ndarray, int]:
    """Axis (unit, the eigenvector of eigenvalue 1) and order n (smallest n with mⁿ = I) of a rotation."""
    w, v = np.linalg.eig(m)
    axis = _unit(np.real(v[:, np.argmin(np.abs(w - 1))]))
    power, n = m, 1
    while not np.allclose(power, np.eye(3), atol=1e-6) and n <= 120:
        power, n = power @ m, n + 1
    return axis, n


def _mirror_normal(m: np.ndarray) -> np.ndarray:
    """Unit normal of a reflection m = I − 2 n nᵀ: the largest column of (I − m)/2 = n nᵀ."""
    p = (np.eye(3) - m) / 2
    return _unit(p[:, np.argmax(np.linalg.norm(p, axis=0))])


def point_group(positions, labels, tol: float = 1e-5) -> dict:
    """The point group of a labelled point set: rotation subgroup (C_n, D_n, T, O, I), its order,
    and the Schoenflies name of the full group (with reflections: C_nv, D_nh, T_d, I_h, ...)."""
    ops = symmetry_operations(positions, labels, tol)
    proper = [m for m in ops if np.linalg.det(m) > 0]
    improper = [m for m in ops if np.linalg.det(m) < 0]
    order = len(proper)
    axes = [_axis_and_order(m) for m in proper if not np.allclose(m, np.eye(3), atol=1e-6)]
    nmax = max((n for _, n in axes), default=1)
    main = next((ax for ax, n in axes if n == nmax), np.array([0.0, 0.0, 1.0]))
    one_axis = all(abs(abs(ax @ main) - 1) < 1e-6 for ax, _ in axes)
    if one_axis:
        rotation = f"C_{order}"
    elif order == 2 * nmax:
        rotation = f"D_{nmax}"
    else:
        rotation = {12: "T", 24: "O", 60: "I"}[order]
    # reflections: improper with eigenvalues (1, 1, −1); normal = the −1 eigenvector
    mirrors = [m for m in improper if abs(np.trace(m) - 1) < 1e-6]
    inversion = any(np.allclose(m, -np.eye(3), atol=1e-6) for m in improper)
    full = rotation
    if improper:
        if rotation.startswith("C_"):
            normals = [_mirror_normal(m) for m in mirrors]
            if order == 1:
                full = "C_i" if inversion else "C_s"
            elif not mirrors:
                full = f"S_{2 * order}"
            elif any(abs(abs(nv @ main) - 1) < 1e-6 for nv in normals):
                full = f"C_{order}h"
            else:
                full = f"C_{order}v"
        elif rotation.startswith("D_"):
            full = f"D_{nmax}h" if len(mirrors) == nmax + 1 else f"D_{nmax}d"
        else:
            full = {"T": "T_d" if not inversion else "T_h", "O": "O_h", "I": "I_h"}[rotation]
    return {"rotation_group": rotation, "rotations": order, "group": full, "order": len(ops)}


# --- layouts ---------------------------------------------------------------------------------

def layout_disclinations(layout: str, sites=(), counts=(), orientation=(0.0, 0.0, 0.0)) -> list[Disclination]:
    """Disclinations of a named ``layout``, turned by ``orientation`` (ZYZ degrees).

    ``sites`` (for "custom"): dicts with ``position`` and ``charge`` q or ``deficit`` s;
    ``counts`` (for "euler"): (n3, n4, n5)."""
    if layout == "none":
        return []
    if layout == "custom":
        points = _unit([s["position"] for s in sites])
        charges = [float(s["charge"]) if "charge" in s else 3 * float(s["deficit"]) / np.pi for s in sites]
    elif layout == "euler":
        found = minimal_energy_layout(tuple(int(n) for n in counts))
        points, charges = found.positions, list(found.charges)
    else:
        vertices, charge = SOLID_LAYOUTS[layout]
        points = vertices()
        charges = [charge] * len(points)
    points = points @ rotation_zyz(orientation).T
    return [Disclination(tuple(float(c) for c in p), q) for p, q in zip(points, charges)]


def min_geodesic_distance(disclinations, radius: float = 1.0) -> float:
    """Smallest great-circle distance between two defects on a sphere of ``radius``."""
    x = np.array([d.position for d in disclinations])
    if len(x) < 2:
        return np.inf
    cos = np.clip(x @ x.T, -1.0, 1.0)
    np.fill_diagonal(cos, -1.0)
    return radius * float(np.arccos(cos.max()))
