"""The Caspar–Klug (P, 0) icosadeltahedral triangulation of the sphere, numpy only.

Each face of the icosahedron is cut into P² triangles by the barycentric grid
x = A + (a/P)(B − A) + (b/P)(C − A), a, b ≥ 0, a + b ≤ P; the grid points are
merged across the icosahedron's edges and projected centrally onto the
sphere. The result has T = P² (Caspar–Klug triangulation number, Q = 0),

    V = 10T + 2 vertices,  E = 30T edges,  F = 20T triangles,

twelve vertices of coordination 5 (the icosahedron's vertices: the twelve
five-fold disclinations) and all others of coordination 6.
The triangles are oriented outwards (their normals point away from the centre).

Also here: the linear elastic constants of a triangular network of harmonic
springs (Seung & Nelson 1988), which the Evolver datafile uses to turn a 2D
Young's modulus Y into a spring constant: ν = 1/3, Y = 2k/√3.
"""

from __future__ import annotations

import math

import numpy as np

TAU = (1 + math.sqrt(5)) / 2


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """(12 unit vertices, 20 outward-oriented triangles) of the regular icosahedron."""
    v = []
    for s1 in (1, -1):
        for s2 in (1, -1):
            v += [(0, s1, s2 * TAU), (s1, s2 * TAU, 0), (s2 * TAU, 0, s1)]
    v = np.array(v, dtype=float)
    v /= np.linalg.norm(v, axis=1)[:, None]
    edge = np.min([np.linalg.norm(v[0] - w) for w in v[1:]])
    d = np.linalg.norm(v[:, None] - v[None], axis=2)
    adj = np.abs(d - edge) < 1e-9
    faces = set()
    for i in range(12):
        for j in np.flatnonzero(adj[i]):
            for k in np.flatnonzero(adj[i] & adj[j]):
                faces.add(tuple(sorted((i, j, k))))
    tri = np.array(sorted(faces))
    n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    flip = np.einsum("ij,ij->i", n, v[tri[:, 0]]) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return v, tri


def caspar_klug(p: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(points (10P²+2, 3) on the sphere of ``radius``, triangles (20P², 3) oriented outwards)."""
    if int(p) != p or p < 1:
        raise ValueError(f"P must be a positive integer, got {p!r}")
    p = int(p)
    v, faces = icosahedron()
    a, b = np.meshgrid(np.arange(p + 1), np.arange(p + 1), indexing="ij")
    keep = a + b <= p
    a, b = a[keep], b[keep]
    local = -np.ones((p + 1, p + 1), dtype=int)
    local[a, b] = np.arange(a.size)
    up = [(local[i, j], local[i + 1, j], local[i, j + 1])
          for i in range(p) for j in range(p - i)]
    down = [(local[i + 1, j], local[i + 1, j + 1], local[i, j + 1])
            for i in range(p) for j in range(p - i - 1)]
    sub = np.array(up + down, dtype=int)
    pts = []
    tris = []
    for f in faces:
        A, B, C = v[f]
        x = A + np.outer(a / p, B - A) + np.outer(b / p, C - A)
        tris.append(sub + len(pts) * a.size)
        pts.append(x)
    pts = np.concatenate(pts)
    tris = np.concatenate(tris)
    pts /= np.linalg.norm(pts, axis=1)[:, None]
    # merge the copies of the points on the icosahedron's edges and vertices
    key = np.round(pts * (8 * p), 0).astype(np.int64)      # grid spacing ≳ 1/(2P): exact merge
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    uniq = pts[first]
    tris = inverse.ravel()[tris]
    return radius * uniq, tris


def edges(triangles: np.ndarray) -> np.ndarray:
    """Unique undirected edges (E, 2), i < j, sorted."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def coordination(triangles: np.ndarray, n_points: int) -> np.ndarray:
    """Number of edges at each vertex."""
    return np.bincount(edges(triangles).ravel(), minlength=n_points)


def edge_lengths(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    e = edges(triangles)
    return np.linalg.norm(points[e[:, 1]] - points[e[:, 0]], axis=1)


def enclosed_volume(points: np.ndarray, triangles: np.ndarray) -> float:
    """Volume of the closed, outward-oriented polyhedron: Σ x0·(x1 × x2)/6."""
    x = points[triangles]
    return float(np.einsum("ij,ij->i", x[:, 0], np.cross(x[:, 1], x[:, 2])).sum() / 6)


def gnomonic_length_bound() -> float:
    """Upper bound of max/min edge length of the centrally projected (P, 0) lattice, any P.

    Central projection x ↦ x/|x| of the face plane (distance r from the
    centre) stretches a plane element at distance ρ by 1/ρ across the radial
    direction and by r/ρ² along it. Over a face ρ ∈ [r, R] (inradius,
    circumradius), so the stretches lie in [r/R², 1/r] and equal grid edges
    project to arcs whose lengths differ by at most (R/r)² (= 1.5835 for the
    icosahedron); chords are shorter than arcs, the longer ones more so.
    """
    v, faces = icosahedron()
    centre = v[faces[0]].mean(axis=0)
    return float((1.0 / np.linalg.norm(centre)) ** 2)


def triangular_network_moduli(spring_constant: float) -> dict:
    """(Y, ν) of a triangular network of harmonic springs, energy (k/2)(ℓ − ℓ0)² per bond.

    Linear strain ε gives each bond of direction n the length change ℓ0 n·εn, so
    the energy per area is Σ_bonds (k/2) ℓ0² (n·εn)² / (area per bond) with three
    bond directions at 0°, 60°, 120° and area √3ℓ0²/2 per three bonds. Matching
    the isotropic W = Y/(2(1−ν²))[(1−ν) tr ε² + ν (tr ε)²] on a dilation and a
    pure shear gives (Seung & Nelson 1988) ν = 1/3, Y = 2k/√3; computed here
    from the bond sums, not typed in.
    """
    k = spring_constant
    n = np.array([[math.cos(t), math.sin(t)] for t in (0.0, math.pi / 3, 2 * math.pi / 3)])
    area = math.sqrt(3) / 2             # per three bonds, ℓ0 = 1

    def density(eps):
        return sum(0.5 * k * (d @ eps @ d) ** 2 for d in n) / area

    w_dil = density(np.eye(2))                  # = Y/(1−ν)
    w_shear = density(np.diag([1.0, -1.0]))     # = Y/(1+ν)
    nu = (w_dil - w_shear) / (w_dil + w_shear)
    return {"young": w_dil * (1 - nu), "poisson": nu}


def weitzenboeck_factor(points: np.ndarray, triangles: np.ndarray) -> float:
    """Σ (a² + b² + c²) / (4√3 Σ A) over the triangles (≥ 1, = 1 iff all are equilateral).

    The ratio of a harmonic spring network's energy under a uniform dilation
    to the continuum's with Y = 2k/√3: each triangle carries half of its three
    bonds, (k/2) e² (a² + b² + c²)/2, against Y/(1−ν) e² A = √3 k e² A."""
    x = points[triangles]
    s = sum(np.sum((x[:, i] - x[:, (i + 1) % 3]) ** 2, axis=1) for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)
    return float(s.sum() / (4 * math.sqrt(3) * area.sum()))
