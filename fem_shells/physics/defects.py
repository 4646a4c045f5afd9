"""Disclination layouts on the sphere: positions (unit vectors) and charges.

A disclination of charge q (coordination z = 6 − q) is a cone point of angle
deficit s = qπ/3. Euler's formula on a closed genus-0 shell fixes Σq = 12
(Σs = 4π, Gauss–Bonnet). Each Platonic layout puts 12/n charges on the n
vertices of a Platonic solid whose vertex charge is an integer.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EULER_TOTAL_CHARGE = 12.0


@dataclass(frozen=True)
class Disclination:
    """A point defect: ``position`` a unit vector, ``charge`` q = 6 − z."""

    position: tuple[float, float, float]
    charge: float

    @property
    def angle_deficit(self) -> float:
        """s = qπ/3 (radians)."""
        return self.charge * np.pi / 3


def _icosahedron_vertices() -> np.ndarray:
    g = (1 + 5**0.5) / 2
    v = [(0, s1, s2 * g) for s1 in (-1, 1) for s2 in (-1, 1)]
    v = v + [(a[1], a[2], a[0]) for a in v] + [(a[2], a[0], a[1]) for a in v]
    return np.array(v, float)


def _octahedron_vertices() -> np.ndarray:
    return np.vstack([np.eye(3), -np.eye(3)])


def _tetrahedron_vertices() -> np.ndarray:
    return np.array([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)], float)


PLATONIC_LAYOUTS = {
    "icosahedral": (_icosahedron_vertices, 1.0),
    "octahedral": (_octahedron_vertices, 2.0),
    "tetrahedral": (_tetrahedron_vertices, 3.0),
}
LAYOUTS = ("none",) + tuple(PLATONIC_LAYOUTS) + ("custom",)


def layout_disclinations(layout: str, sites=()) -> list[Disclination]:
    """Disclinations of a named ``layout``; ``sites`` are used for "custom"."""
    if layout == "none":
        return []
    if layout == "custom":
        return [Disclination(tuple(np.asarray(s["position"], float) / np.linalg.norm(s["position"])),
                             float(s["charge"])) for s in sites]
    vertices, charge = PLATONIC_LAYOUTS[layout]
    v = vertices()
    v /= np.linalg.norm(v, axis=1)[:, None]
    return [Disclination(tuple(p), charge) for p in v]


def min_geodesic_distance(disclinations, radius: float = 1.0) -> float:
    """Smallest great-circle distance between two defects on a sphere of ``radius``."""
    x = np.array([d.position for d in disclinations])
    if len(x) < 2:
        return np.inf
    cos = np.clip(x @ x.T, -1.0, 1.0)
    np.fill_diagonal(cos, -1.0)
    return radius * float(np.arccos(cos.max()))
