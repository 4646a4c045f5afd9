"""The five Platonic solids from geometry, their radial functions and a_lm.

Vertices from the golden ratio τ = (1+√5)/2 (unit circumradius, centred on
the origin), faces from the convex hull (triangulated; coplanar triangles
are not merged, which does not change r(Ω)). The surface r(Ω) is the
ray–plane distance r(Ω) = min_{faces, n·Ω>0} d/(n·Ω).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from fem_shells.shapes import spectroscopy as sp

SOLIDS = ("tetrahedron", "cube", "octahedron", "dodecahedron", "icosahedron")
TAU = (1 + np.sqrt(5)) / 2
SURFACE_ORDER = 16
SURFACE_SPLIT = 4
"""Each hull triangle is cut into SURFACE_SPLIT² flat sub-triangles, each
with a SURFACE_ORDER² point Duffy rule (convergence: docs/spectroscopy.md)."""


def _cyclic(v):
    """The three cyclic permutations of each row of v."""
    v = np.asarray(v, dtype=float)
    return np.concatenate([v, v[:, [1, 2, 0]], v[:, [2, 0, 1]]])


def _signs(*vals):
    """All sign combinations of the non-zero entries of vals."""
    out = [[]]
    for x in vals:
        out = [o + [s * x] for o in out for s in ((1, -1) if x else (1,))]
    return np.array(out, dtype=float)


def vertices(name: str) -> np.ndarray:
    """Vertices of the solid, unit circumradius, centroid at the origin."""
    if name == "tetrahedron":
        v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    elif name == "cube":
        v = _signs(1, 1, 1)
    elif name == "octahedron":
        v = np.concatenate([np.eye(3), -np.eye(3)])
    elif name == "icosahedron":
        v = _cyclic(_signs(0, 1, TAU))
    elif name == "dodecahedron":
        v = np.concatenate([_signs(1, 1, 1), _cyclic(_signs(0, 1 / TAU, TAU))])
    else:
        raise ValueError(f"unknown solid {name!r}; choose from {SOLIDS}")
    return v / np.linalg.norm(v, axis=1)[:, None]


def solid(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of the hull, triangles oriented outwards."""
    v = vertices(name)
    hull = ConvexHull(v)
    tri = hull.simplices.copy()
    n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    flip = np.einsum("ij,ij->i", n, v[tri[:, 0]]) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return v, tri


def split_triangles(v: np.ndarray, tri: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Cut each triangle (flat) into s² congruent sub-triangles.

    Returns (points, triangles); shared points are duplicated, which does not
    matter for integration."""
    i, j = np.meshgrid(np.arange(s + 1), np.arange(s + 1), indexing="ij")
    keep = i + j <= s
    bary = np.stack([s - i[keep] - j[keep], i[keep], j[keep]], axis=1) / s
    index = -np.ones((s + 1, s + 1), dtype=int)
    index[i[keep], j[keep]] = np.arange(keep.sum())
    sub = [(index[a, b], index[a + 1, b], index[a, b + 1])
           for a in range(s) for b in range(s - a)]
    sub += [(index[a + 1, b], index[a + 1, b + 1], index[a, b + 1])
            for a in range(s) for b in range(s - a - 1)]
    sub = np.array(sub)
    pts = np.einsum("pk,tkd->tpd", bary, v[tri]).reshape(-1, 3)
    tris = (np.arange(len(tri))[:, None, None] * len(bary) + sub[None]).reshape(-1, 3)
    return pts, tris


def face_planes(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Unique face planes n·x = d (|n| = 1, d > 0) of the solid."""
    eq = np.unique(np.round(ConvexHull(vertices(name)).equations, 12), axis=0)
    return eq[:, :3], -eq[:, 3]


def radial_function(name: str, dirs: np.ndarray) -> np.ndarray:
    """r(Ω) = min over planes with n·Ω > 0 of d/(n·Ω), for (N,3) directions."""
    n, d = face_planes(name)
    dirs = np.asarray(dirs, dtype=float)
    dirs = dirs / np.linalg.norm(dirs, axis=1)[:, None]
    c = dirs @ n.T
    with np.errstate(divide="ignore"):
        t = np.where(c > 0, d[None, :] / c, np.inf)
    return t.min(axis=1)


def solid_alm(name: str, estimator: str = "surface", lmax: int = 12,
              order: int = SURFACE_ORDER, split: int = SURFACE_SPLIT) -> list[np.ndarray]:
    """a_lm of the solid: ``vertex`` = Σ over its vertices (unit radii);
    ``surface`` = ∫ r(Ω) Y*_lm dΩ, computed exactly face by face as
    ∫_face d |x|⁻² Y*(x̂) dA (since r dΩ = |x| d dA/|x|³), each hull
    triangle cut into ``split``² pieces with an ``order``² point Duffy rule."""
    v, tri = solid(name)
    if estimator == "vertex":
        return sp.alm_vertex(v, lmax)
    if estimator == "surface":
        pts, sub = split_triangles(v, tri, split)
        return sp.alm_surface(None, sub, pts, lmax=lmax, quadrature=order,
                              weights="solid_angle")
    raise ValueError(f"estimator must be one of {sp.ESTIMATORS}, got {estimator!r}")


def solid_spectrum(name: str, estimator: str = "surface", lmax: int = 12) -> dict:
    """Q_l and W_l of the ideal solid ``name`` (``estimator``: its surface r(Ω) or its vertices)."""
    return sp.spectrum(solid_alm(name, estimator, lmax))


def icosphere(level: int, p2: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere mesh: the icosahedron 4-split ``level`` times, new nodes
    (edge midpoints) projected onto the sphere; ``p2`` adds projected edge
    midpoints as 6-node triangles (VTK edge order (0,1), (1,2), (2,0))."""
    pts, tri = solid("icosahedron")
    v = list(pts)

    def midpoints(f):
        cache = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = v[a] + v[b]
                v.append(m / np.linalg.norm(m))
                cache[key] = len(v) - 1
            return cache[key]
        return np.array([[mid(a, b), mid(b, c), mid(c, a)] for a, b, c in f])

    for _ in range(level):
        m = midpoints(tri)
        tri = np.concatenate([np.stack([tri[:, 0], m[:, 0], m[:, 2]], 1),
                              np.stack([tri[:, 1], m[:, 1], m[:, 0]], 1),
                              np.stack([tri[:, 2], m[:, 2], m[:, 1]], 1), m])
    if p2:
        tri = np.concatenate([tri, midpoints(tri)], axis=1)
    return np.array(v), tri
