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


def plot_path(points, critical, filename: str | Path, pressure_scale: float = 1.0, jumps=()) -> Path:
    """P–V curve (p/p_s against V/V0; stable points solid, unstable dashed, by branch), critical
    points marked by type, the cycle's ``jumps`` [(p, V_before, V_after)] as arrows, and the Q_l
    along the path (second panel) when the points carry them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ql = sorted({int(k[1:]) for p in points for k in p if k.startswith("Q") and k[1:].isdigit()})
    fig, axes = plt.subplots(1, 2 if ql else 1, figsize=(11 if ql else 6, 4.5), squeeze=False)
    ax = axes[0, 0]
    v = np.array([p["volume_ratio"] for p in points])
    pr = np.array([p["pressure"] for p in points]) / pressure_scale
    stable = np.array([bool(p["stable"]) for p in points])
    branch = np.array([p.get("branch", 0) for p in points])
    for b in np.unique(branch):
        idx = np.flatnonzero(branch == b)
        for i, j in zip(idx[:-1], idx[1:]):
            both = stable[i] and stable[j]
            ax.plot(v[[i, j]], pr[[i, j]], "-" if both else "--", color="C0" if both else "C3", lw=1.5)
    ax.plot(v[stable], pr[stable], ".", color="C0", label="stable")
    ax.plot(v[~stable], pr[~stable], ".", color="C3", label="unstable")
    for c in critical:
        ax.plot(c["volume_ratio"], c["pressure"] / pressure_scale, "o" if c["type"] == "fold" else "s",
                mfc="none", color="k", ms=8)
        ax.annotate(f"{c['type']} l={c.get('l')}", (c["volume_ratio"], c["pressure"] / pressure_scale),
                    textcoords="offset points", xytext=(5, 5), fontsize=8)
    for p, v0, v1 in jumps:
        ax.annotate("", (v1, p / pressure_scale), (v0, p / pressure_scale), arrowprops={"arrowstyle": "->"})
    ax.set_xlabel("V/V0")
    ax.set_ylabel("p / p_c")
    ax.legend(fontsize=8)
    if ql:
        ax2 = axes[0, 1]
        s = np.array([p["arclength"] for p in points])
        for l in ql:
            if l >= 2:
                ax2.semilogy(s, [max(p[f"Q{l}"], 1e-12) for p in points], label=f"Q{l}",
                             color=plt.cm.viridis((l - 2) / max(max(ql) - 2, 1)))
        ax2.set_xlabel("arc length")
        ax2.set_ylabel("Q_l")
        ax2.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    filename = Path(filename)
    fig.savefig(filename, dpi=110)
    plt.close(fig)
    return filename
