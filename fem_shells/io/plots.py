"""Pictures: pyvista renders of shapes and modes (off screen), matplotlib curves.

pyvista is imported lazily so that the rest of the package runs without it (and its import
costs seconds); matplotlib inside each plot, after selecting the Agg backend.  The plots take
the data they draw and import no analysis (tests/test_architecture.py).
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
    return _save_render(plotter, filename)


PHASE_COLOURS = {"spherical": "tab:blue", "polyhedral": "tab:green", "buckled": "tab:red"}
AXIS_NAMES = {"fvk": "γ = YR²/κ", "aspect_ratio": "h/R", "lattice_ratio": "R/a", "p_over_pc": "p/p_c",
              "volume_ratio": "V/V₀", "buckling_p_over_pc": "lowest buckling p/p_c"}


def _record_value(record: dict, key: str):
    return record.get("values", {}).get(key, record.get(key))


def phase_diagram(records, x: str, y: str | None, filename: str | Path, label: str | None = None,
                  title: str = "") -> Path:
    """Scatter of sweep points, x and y any varied key or outcome (``fvk``, ``aspect_ratio``,
    ``lattice_ratio``, ...), colour = class; failed or unclassified points grey crosses.

    ``label``: an outcome printed beside each point (e.g. ``buckling_l``). Log axes where
    all values are positive and span a decade or more.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2), constrained_layout=True)
    xs = [_record_value(r, x) for r in records]
    ys = [_record_value(r, y) if y else 0.0 for r in records]
    for cls, colour in PHASE_COLOURS.items():
        pts = [(a, b) for a, b, r in zip(xs, ys, records) if r.get("class") == cls and a is not None and b is not None]
        if pts:
            ax.scatter(*zip(*pts), s=90, c=colour, label=cls, edgecolors="k", zorder=3)
    other = [(a, b) for a, b, r in zip(xs, ys, records)
             if r.get("class") not in PHASE_COLOURS and a is not None and b is not None]
    if other:
        ax.scatter(*zip(*other), s=70, c="0.6", marker="X", label="failed / not classified", zorder=3)
    if label:
        for a, b, r in zip(xs, ys, records):
            if a is not None and b is not None and r.get(label) is not None:
                value = r[label]
                ax.annotate(f"{value:.3g}" if isinstance(value, float) else str(value), (a, b),
                            textcoords="offset points", xytext=(7, 7), fontsize=8)
    for axis, values, setter in ((x, xs, ax.set_xscale), (y, ys, ax.set_yscale)):
        numbers = [v for v in values if isinstance(v, (int, float))]
        if axis and numbers and min(numbers) > 0 and max(numbers) >= 10 * min(numbers):
            setter("log")
    ax.set_xlabel(AXIS_NAMES.get(x, x))
    if y:
        ax.set_ylabel(AXIS_NAMES.get(y, y))
    else:
        ax.set_yticks([])
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title + (f" (labels: {AXIS_NAMES.get(label, label)})" if label else ""), fontsize=9)
    return _save_figure(fig, filename, dpi=120)


def jump_arrow(jump: dict):
    """A cycle jump (analyses/cycle.py) as the ((V/V0, p) before, (V/V0, p) after) of its arrow."""
    return ((jump["volume_ratio_before"], jump["pressure"]),
            (jump["volume_ratio_after"], jump.get("pressure_after", jump["pressure"])))


def plot_path(points, critical, filename: str | Path, pressure_scale: float = 1.0, jumps=()) -> Path:
    """P–V curve (p/p_s against V/V0; stable points solid, unstable dashed, by branch), critical
    points marked by type, the cycle's ``jumps`` [((V, p) before, (V, p) after)] as arrows, and the Q_l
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
    for (v0, p0), (v1, p1) in jumps:
        ax.annotate("", (v1, p1 / pressure_scale), (v0, p0 / pressure_scale), arrowprops={"arrowstyle": "->"})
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


def render_states(panels, filename: str | Path, title: str = "", window=(360, 380)) -> Path:
    """A grid of the deformed shell at numbered states: one row per scalar, one column per state.

    panels: list of (caption, u, {label: cell values}) with u the P2 displacement Function and
    the cell values (e.g. the stretching and bending energy densities) over its mesh's local
    cells; each row is coloured on a log scale shared by its states (ridges and vertices,
    where the energy concentrates, light up).
    """
    import pyvista
    from vtkmodules.vtkCommonCore import vtkLogger

    pyvista.OFF_SCREEN = True
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)   # "bad X server connection": off screen is meant
    labels = list(panels[0][2])
    ncol, nrow = len(panels), len(labels)
    plotter = pyvista.Plotter(shape=(nrow, ncol), off_screen=True,
                              window_size=(window[0] * ncol, window[1] * nrow), border=False)
    for r, label in enumerate(labels):
        values = np.concatenate([np.asarray(p[2][label], float) for p in panels])
        positive = values[values > 0]
        hi = float(np.log10(positive.max())) if len(positive) else 0.0
        lo = max(float(np.log10(np.percentile(positive, 5))) if len(positive) else -1.0, hi - 4.0)
        for k, (caption, u, scalars) in enumerate(panels):
            grid = _grid(u)
            grid.points = grid.points + grid.point_data["u"]
            grid.cell_data[label] = np.log10(np.maximum(np.asarray(scalars[label], float), 10.0**lo))
            plotter.subplot(r, k)
            plotter.add_mesh(grid.extract_surface(algorithm="dataset_surface", nonlinear_subdivision=2),
                             scalars=label, cmap="inferno", clim=(lo, hi), smooth_shading=False,
                             show_scalar_bar=False)
            scale = f"{label}, log10 {lo:.1f} to {hi:.1f}" if k == 0 else label
            plotter.add_text(f"{caption}\n{scale}" if r == 0 else scale, font_size=8, position="upper_edge")
            plotter.view_isometric()
    if title:
        plotter.subplot(nrow - 1, 0)
        plotter.add_text(title, font_size=8, position="lower_left")
    return _save_render(plotter, filename)


def plot_loop(points, numbered, filename: str | Path, pressure_scale: float, jumps=(), ls=(2, 4, 6, 8, 10, 12),
              title: str = "") -> Path:
    """Three panels along a loop: P–V (stable solid, unstable dashed, jumps as arrows, the
    numbered states circled), Q_l (every l in the range of ``ls``, odd l dotted) and |W_l|
    (the even ``ls``) against the point index (numbered states marked).

    points: loop records with "pressure", "volume_ratio", "stable", "Q", "W" (lists from l = 0);
    numbered: indices into points; jumps: ((V, p) before, (V, p) after)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axq, axw) = plt.subplots(1, 3, figsize=(15, 4.4))
    v = np.array([p["volume_ratio"] for p in points])
    pr = np.array([p["pressure"] for p in points]) / pressure_scale
    stable = np.array([bool(p["stable"]) for p in points])
    leg = np.array([p.get("leg", 0) for p in points])
    for i in range(len(points) - 1):
        if leg[i] != leg[i + 1] or abs(v[i + 1] - v[i]) > 0.05 and not (stable[i] and stable[i + 1]):
            continue
        both = stable[i] and stable[i + 1]
        ax.plot(v[[i, i + 1]], pr[[i, i + 1]], "-" if both else "--", color="C0" if both else "C3", lw=1.5)
    ax.plot(v[stable], pr[stable], ".", color="C0", ms=4, label="stable")
    ax.plot(v[~stable], pr[~stable], ".", color="C3", ms=4, label="unstable")
    for (v0, p0), (v1, p1) in jumps:
        ax.annotate("", (v1, p1 / pressure_scale), (v0, p0 / pressure_scale),
                    arrowprops={"arrowstyle": "->", "ls": ":", "color": "k"})
    for n, i in enumerate(numbered, 1):
        ax.plot(v[i], pr[i], "o", mfc="none", mec="k", ms=11)
        ax.annotate(str(n), (v[i], pr[i]), textcoords="offset points", xytext=(6, 6), fontsize=10)
    ax.set_xlabel("V/V0")
    ax.set_ylabel("p / p_c")
    ax.legend(fontsize=8)
    idx = np.arange(len(points))
    colour = lambda l: plt.cm.viridis((l - min(ls)) / max(max(ls) - min(ls), 1))  # noqa: E731
    for l in range(min(ls), max(ls) + 1):        # every l for Q (odd l: the tetrahedron's Q_3)
        q = [p["Q"][l] if l < len(p["Q"]) else np.nan for p in points]
        axq.semilogy(idx, np.maximum(q, 1e-8), label=f"Q{l}", color=colour(l), ls="-" if l % 2 == 0 else ":")
    for l in ls:                                 # W_l of odd l vanishes identically
        w = [abs(p["W"][l]) if l < len(p["W"]) and p["W"][l] is not None else np.nan for p in points]
        axw.plot(idx, w, label=f"|W{l}|", color=colour(l))
    for ax2 in (axq, axw):
        for n, i in enumerate(numbered, 1):
            ax2.axvline(i, color="0.8", lw=0.8, zorder=0)
            ax2.annotate(str(n), (i, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -12),
                         textcoords="offset points", fontsize=8)
        ax2.set_xlabel("point along the loop")
        ax2.legend(fontsize=7, ncol=2)
    axq.set_ylabel("Q_l")
    axw.set_ylabel("|W_l| (undefined where Q_l vanishes)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save_figure(fig, filename, dpi=100)


def plot_landau(picture: dict, points, filename: str | Path, curves=None, jumps=(), title: str = "") -> Path:
    """Four panels of a loop's Landau picture (:func:`fem_shells.analyses.landau.landau_picture`):
    the amplitudes A_l of the solid's l-modes against p/p_c and against the elastic energy
    (loading solid, unloading dashed, no line across a jump); the dominant mode's traced p(A)
    on the loading branch up to its first jump with the fitted cubic and quartic expansions
    (``curves``: :func:`fem_shells.analyses.landau.expansion_curves`; fitted points filled,
    predicted folds starred, branch maximum circled); the
    symmetry-breaking amplitude S of the modes outside the solid's set, and the dominant A_l,
    along the loop (onset of mode coupling marked)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    A, p = np.array(picture["amplitudes"]), np.array(picture["pressure"])
    leg = np.array([pt.get("leg", 0) for pt in points])
    energy = np.array([pt["total_energy"] for pt in points])
    d = picture["dominant_l"]
    cuts = sorted({j["index_after"] for j in jumps if j["index_after"] < len(points)}   # a landing not reached: no cut
                  | {i for i in range(1, len(points)) if leg[i] != leg[i - 1]})
    segments = np.split(np.arange(len(points)), cuts)
    fig, ((ax, axe), (axf, axs)) = plt.subplots(2, 2, figsize=(11, 8.5))
    for k, l in enumerate(picture["allowed_l"][:6]):
        for n, seg in enumerate(segments):
            ls = "-" if leg[seg[0]] == 0 else "--"
            label = f"A{l}" if n == 0 else None
            ax.plot(p[seg], A[seg, l], ls, color=f"C{k}", label=label, lw=1.2)
            axe.plot(energy[seg], A[seg, l], ls, color=f"C{k}", label=label, lw=1.2)
    ax.set_xlabel("p / p_c")
    axe.set_xlabel("elastic energy (stretching + bending)")
    for a_ in (ax, axe):
        a_.set_ylabel("A_l = |a_l| / a_00 (loading solid, unloading dashed)")
        a_.legend(fontsize=8)
    load, fitted = picture["loading"], picture["fitted"]
    axf.plot(A[load, d], p[load], "o", mfc="none", color="0.4", ms=5, label="traced, loading branch")
    axf.plot(A[fitted, d], p[fitted], "o", color="0.4", ms=5, label="fitted")
    for k, name in enumerate(("cubic", "quartic")):
        fit = picture[name]
        if fit is None or name not in (curves or {}):
            continue
        curve = curves[name]
        axf.plot(curve["amplitude"], curve["pressure"], color=f"C{k + 1}",
                 label=f"{name} expansion (rms {fit['rms']:.1e})")
        if fit["fold"]:
            axf.plot(fit["fold"]["amplitude"], fit["fold"]["pressure"], "*", ms=13, color=f"C{k + 1}")
    bm = picture["branch_maximum"]
    axf.plot(bm["amplitude"], bm["pressure"], "o", mfc="none", mec="k", ms=13, label="branch maximum")
    axf.set_ylim(min(0.0, p[load].min()) - 0.05, 1.25 * max(p[load].max(), 0.1))
    axf.set_xlabel(f"A_{d}")
    axf.set_ylabel("p / p_c")
    axf.legend(fontsize=8)
    idx = np.arange(len(points))
    axs.semilogy(idx, np.maximum(picture["symmetry_breaking"], 1e-10), label="S (l ≥ 2 outside the solid's set)")
    axs.semilogy(idx, A[:, d], label=f"A_{d}")
    onset = picture["symmetry_breaking_onset"]
    if onset:
        axs.axvline(onset["index"], color="0.6", ls=":", label=f"onset of mode coupling, p/p_c = {onset['pressure']:.3f}")
    axs.set_xlabel("point along the loop")
    axs.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save_figure(fig, filename, dpi=100)


def _save_render(plotter, filename) -> Path:
    """Screenshot ``plotter`` to ``filename`` (its folder made) and close it."""
    filename = Path(filename)
    filename.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(filename))
    plotter.close()
    return filename


def _save_figure(fig, filename, dpi: int) -> Path:
    """Save the matplotlib ``fig`` to ``filename`` (its folder made) and close it."""
    import matplotlib.pyplot as plt

    filename = Path(filename)
    filename.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(filename, dpi=dpi)
    plt.close(fig)
    return filename
