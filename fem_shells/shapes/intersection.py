"""Self-intersection of a triangulated surface (numpy only).

The shell model has no contact: once the deformed surface passes through itself the
computed state is not physical. ``self_intersections(points, triangles)`` returns the
pairs of triangles (sharing no vertex) that intersect:

1. candidate pairs from a uniform grid of bounding volumes (cell = the largest
   triangle bounding-box edge, so a triangle touches at most 2×2×2 cells), then
   axis-aligned bounding-box overlap;
2. exact test: two triangles intersect iff an edge of one crosses the other
   (segment–triangle test of Möller & Trumbore, vectorised over the pairs); coplanar
   touching pairs are not reported (measure zero for a deformed shell).

``p1_triangles(cells, degree)`` splits P2 triangles (gmsh node order: vertices, then
edge midpoints 01, 12, 20) into their four P1 sub-triangles.
"""
from __future__ import annotations

import numpy as np

#: P2 triangle (v0, v1, v2, m01, m12, m20) -> four P1 sub-triangles
_P2_SPLIT = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])


def p1_triangles(cells: np.ndarray, degree: int) -> np.ndarray:
    """(m, 3) vertex triangles of a P1 mesh, or the 4m sub-triangles of a P2 mesh."""
    cells = np.asarray(cells)
    if degree == 1:
        return cells[:, :3]
    return cells[:, _P2_SPLIT].reshape(-1, 3)


def _candidate_pairs(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Pairs (i < j) of boxes [lo, hi] sharing a grid cell of the bounding-volume grid."""
    size = float(np.max(hi - lo)) or 1.0
    first = np.floor(lo / size).astype(np.int64)
    last = np.floor(hi / size).astype(np.int64)
    tris, keys = [], []
    for offset in np.ndindex(2, 2, 2):
        cell = first + np.array(offset)
        ok = np.all(cell <= last, axis=1)
        tris.append(np.nonzero(ok)[0])
        keys.append(cell[ok])
    tris = np.concatenate(tris)
    keys = np.concatenate(keys)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    code = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]   # one integer per grid cell
    order = np.argsort(code, kind="stable")
    tris, code = tris[order], code[order]
    pairs = []
    k = 1
    while k < len(code):   # members k apart in the sorted list share a cell: pair them
        same = code[k:] == code[:-k]
        if not same.any():
            break
        pairs.append(np.stack([tris[:-k][same], tris[k:][same]], axis=1))
        k += 1
    if not pairs:
        return np.empty((0, 2), dtype=np.int64)
    pairs = np.sort(np.concatenate(pairs), axis=1)
    n = len(lo)
    code = np.unique(pairs[:, 0] * n + pairs[:, 1])
    return np.stack([code // n, code % n], axis=1)


def _segments_cross(p, q, a, b, c, eps):
    """Whether segments p→q cross triangles (a, b, c) (arrays of shape (n, 3))."""
    d = q - p
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    scale = np.linalg.norm(d, axis=1) * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    ok = np.abs(det) > eps * scale
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p - a
    u = inv * np.einsum("ij,ij->i", s, h)
    qv = np.cross(s, e1)
    v = inv * np.einsum("ij,ij->i", d, qv)
    t = inv * np.einsum("ij,ij->i", e2, qv)
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def self_intersections(points: np.ndarray, triangles: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """(k, 2) indices of triangle pairs, sharing no vertex, that intersect."""
    points = np.asarray(points, dtype=float)
    triangles = np.asarray(triangles)
    corners = points[triangles]                      # (m, 3, 3)
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    pairs = _candidate_pairs(lo, hi)
    if len(pairs) == 0:
        return pairs
    i, j = pairs[:, 0], pairs[:, 1]
    shared = (triangles[i][:, :, None] == triangles[j][:, None, :]).any(axis=(1, 2))
    overlap = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    keep = ~shared & overlap
    i, j = i[keep], j[keep]
    hit = np.zeros(len(i), dtype=bool)
    for one, other in ((i, j), (j, i)):
        a, b, c = (corners[other][:, k] for k in range(3))
        for k0, k1 in ((0, 1), (1, 2), (2, 0)):
            hit |= _segments_cross(corners[one][:, k0], corners[one][:, k1], a, b, c, eps)
    return np.stack([i[hit], j[hit]], axis=1)
