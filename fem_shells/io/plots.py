"""Pictures: pyvista renders of shapes and modes (off screen), matplotlib curves.

pyvista is imported lazily so that the rest of the package runs without it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fem_shells import compat


def _grid(u):
    """pyvista grid of u's Lagrange space with point data "u" (values, 3 per point)."""
    import pyvista

    topology, cell_types, x = compat.vtk_mesh(u.function_space)
    grid = pyvista.UnstructuredGrid(topology, cell_types, x)
    grid.point_data["u"] = u.x.array.real.reshape(-1, 3)[: len(x)]
    return grid


def render_modes(panels, filename: str | Path, amplitude: float = 0.15, title: str = "") -> Path:
    """One panel per (caption, u): the sphere displaced by amplitude·R·u/max|u|, coloured by u·N.

    u is a P2 vector Function on the reference sphere; N = x/|x|.
    """
    import pyvista

    pyvista.OFF_SCREEN = True
    n = len(panels)
    plotter = pyvista.Plotter(shape=(1, n), off_screen=True, window_size=(420 * n, 460), border=False)
    for k, (caption, u) in enumerate(panels):
        grid = _grid(u)
        x = grid.points
        radius = np.linalg.norm(x, axis=1).max()
        U = grid.point_data["u"]
        U = U / np.abs(U).max()
        normal = x / np.linalg.norm(x, axis=1)[:, None]
        grid.point_data["u.N"] = np.einsum("ij,ij->i", U, normal)
        grid.points = x + amplitude * radius * U
        plotter.subplot(0, k)
        surface = grid.extract_surface(algorithm="dataset_surface", nonlinear_subdivision=2)
        plotter.add_mesh(surface, scalars="u.N", cmap="coolwarm", clim=(-1, 1), show_scalar_bar=False,
                         smooth_shading=True)
        plotter.add_text(caption, font_size=11, position="upper_edge")
        plotter.view_isometric()
    if title:
        plotter.subplot(0, 0)
        plotter.add_text(title, font_size=9, position="lower_left")
    filename = Path(filename)
    filename.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(filename))
    plotter.close()
    return filename
