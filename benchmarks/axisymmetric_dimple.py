"""The complete sphere's axisymmetric dimple branch at γ = 10³, 10⁴, 10⁵ (no FEM).

    PYTHONPATH=. .venv/bin/python benchmarks/axisymmetric_dimple.py [--out table.md]

Traces the branch from the first zonal bifurcation of the uniform branch to V/V0 = 0.8 with
fem_shells.physics.axisymmetric, checks each level against theory's exact det H_l = 0, solves
the points at V/V0 = 0.95, 0.9, 0.85, 0.8 exactly (volume control), re-solves V/V0 = 0.9 on
the bisected mesh (discretisation error), fits p ∝ ΔV^s over 0.25 ≤ α ≤ 0.45 (α the dimple's
half-angle from ΔV = πR³α⁴/2) and compares with Pogorelov (docs/axisymmetric.md).  Prints
the markdown table that docs/axisymmetric.md quotes and writes it to ``--out`` (the tables of docs/axisymmetric.md).  One process,
~30 s.
"""
import argparse
import math
import time

import numpy as np

from fem_shells.physics import axisymmetric as ax
from fem_shells.physics import theory

NU = 1 / 3
GAMMAS = (1e3, 1e4, 1e5)
VOLUMES = (0.95, 0.9, 0.85, 0.8)
ALPHA_WINDOW = (0.25, 0.45)


def pogorelov_window(dv) -> np.ndarray:
    """The mask of a branch's points in the window 0.25 ≤ α ≤ 0.45 (ALPHA_WINDOW), α =
    (2ΔV/π)^{1/4} the dimple's half-angle, ΔV = ΔV_dimple/R³ (points with ΔV ≤ 0 are outside)."""
    alpha = (2 * np.clip(np.asarray(dv, float), 0, None) / math.pi) ** 0.25
    return (alpha >= ALPHA_WINDOW[0]) & (alpha <= ALPHA_WINDOW[1])


def ridge_constant():
    """J* of the nonlinear Pogorelov ridge (docs/axisymmetric.md): min ½∫f'² + ⅛∫g², g' = 1 − f²,
    f(∓∞) = ±1, g(±∞) = 0, from its Euler–Lagrange system on [0, 30] (f odd, g odd)."""
    from scipy.integrate import solve_bvp

    def rhs(x, y):
        f, fp, g, mu = y
        return np.vstack([fp, 2 * mu * f, 1 - f**2, g / 4])

    x = np.linspace(0, 30.0, 2000)
    sol = solve_bvp(rhs, lambda a, b: np.array([a[0], a[2], b[0] + 1, b[2]]), x,
                    np.vstack([-np.tanh(x), -1 / np.cosh(x) ** 2, 0 * x, 0 * x]), tol=1e-10, max_nodes=200000)
    xs = np.linspace(0, 30.0, 300001)
    f, fp, g, _ = sol.sol(xs)
    return 2 * np.trapz(0.5 * fp**2 + g**2 / 8, xs), float(f.min())


def hermite_values(shell, q, theta):
    """(w, w', v, v') of the state q at the angles theta (the element's cubic Hermite)."""
    U = shell.full(q)
    t = shell.nodes
    e = np.clip(np.searchsorted(t, theta, side="right") - 1, 0, shell.ne - 1)
    h = t[e + 1] - t[e]
    x = (theta - t[e]) / h
    H = [1 - 3 * x**2 + 2 * x**3, h * (x - 2 * x**2 + x**3), 3 * x**2 - 2 * x**3, h * (-x**2 + x**3)]
    D = [(-6 * x + 6 * x**2) / h, 1 - 4 * x + 3 * x**2, (6 * x - 6 * x**2) / h, -2 * x + 3 * x**2]
    out = []
    for off in (0, 2):
        a, sa, b, sb = U[4 * e + off], U[4 * e + off + 1], U[4 * e + 4 + off], U[4 * e + 5 + off]
        out += [H[0] * a + H[1] * sa + H[2] * b + H[3] * sb, D[0] * a + D[1] * sa + D[2] * b + D[3] * sb]
    return out


def refined_point(br, volume_ratio):
    """The point at ``volume_ratio`` re-solved on the mesh with every element bisected."""
    shell = br.shell
    pt = ax.point_at_volume(br, volume_ratio)
    t = shell.nodes
    fine_nodes = np.sort(np.concatenate([t, 0.5 * (t[1:] + t[:-1])]))
    fine = ax.AxisymmetricShell(fine_nodes, shell.Y, shell.nu, shell.k, shell.R)
    w, w1, v, v1 = hermite_values(shell, pt["state"], fine_nodes)
    U = np.zeros(fine.ndof)
    U[0::4], U[1::4], U[2::4], U[3::4] = w, w1, v, v1
    q, P, _ = ax.solve_volume(fine, U[fine.free], pt["p"], volume_ratio * fine.V0)
    return pt["p"], P


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None)
    ap.add_argument("--plot", default=None, help="log-log plot of p γ^(1/4)/p_c against ΔV_dimple/R³ (png)")
    args = ap.parse_args()
    J, fmin = ridge_constant()
    C_nl = ax.POGORELOV_C * math.sqrt(2) * J
    rows, fits, curves = [], [], []
    for g in GAMMAS:
        t0 = time.perf_counter()
        br = ax.dimple_branch(g, NU, until_volume_ratio=0.8)
        wall = time.perf_counter() - t0
        pc = 4 * math.sqrt(1 / g)
        l = br.bifurcation["l"]
        exact = theory.uniform_bifurcation_pressure(l, 1.0, NU, 1 / g) / pc
        exact_min = theory.uniform_bifurcation_levels(1.0, NU, 1 / g)[0]
        pts = {v: ax.point_at_volume(br, v) for v in VOLUMES if v < br.volume_ratio.max()}
        p_coarse, p_fine = refined_point(br, 0.9)
        vf = [f for f in br.folds if f["kind"] == "volume"]
        dv, p = br.dimple_volume[1:], br.p[1:]
        curves.append((g, dv, p))
        sel = pogorelov_window(dv)
        s, lnC = np.polyfit(np.log(dv[sel]), np.log(p[sel]), 1)
        C_fixed = np.exp(np.mean(np.log(p[sel] * g**0.25 * dv[sel] ** 0.25)))   # exponent held at −1/4
        local = np.gradient(np.log(p), np.log(dv))
        rows.append(dict(g=g, n=len(br.nodes) - 1, pts=len(br.p), wall=wall, l=l, pb=br.bifurcation["p"],
                         exact=exact, lmin=exact_min[1], vfold=vf[0] if vf else None, at=pts,
                         refine=(p_coarse, p_fine), stop=br.stop_reason, end=(br.p[-1], br.volume_ratio[-1])))
        fits.append(dict(g=g, s=s, C=math.exp(lnC) * g**0.25, C_fixed=C_fixed, npts=int(sel.sum()),
                         dv=(dv[sel].min(), dv[sel].max()), local=(local[sel].min(), local[sel].max())))
        print(f"γ = {g:.0e}: {len(br.p)} points, {wall:.1f} s, {br.stop_reason}", flush=True)
    lines = ["| γ | elements | points | wall time | bifurcation p/p_c (l) | exact det H_l = 0 | rel. diff | "
             "fold of V: p/p_c, V/V0 | p/p_c at V/V0 = 0.95 | 0.9 | 0.85 | 0.8 | 0.9 on bisected mesh |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        at = [f"{r['at'][v]['p']:.5f}" if v in r["at"] else "(above the fold)" for v in VOLUMES]
        vf = f"{r['vfold']['p']:.4f}, {r['vfold']['volume_ratio']:.5f}" if r["vfold"] else "—"
        lines.append(f"| {r['g']:.0e} | {r['n']} | {r['pts']} | {r['wall']:.1f} s | {r['pb']:.6f} ({r['l']}) | "
                     f"{r['exact']:.6f} (lowest: l = {r['lmin']}) | {r['pb'] / r['exact'] - 1:.1e} | {vf} | "
                     + " | ".join(at) + f" | {r['refine'][1]:.5f} ({r['refine'][1] / r['refine'][0] - 1:+.1e}) |")
    lines += ["", f"Power law p/p_c = C γ^(−1/4) (ΔV/R³)^s fitted over {ALPHA_WINDOW[0]} ≤ α ≤ {ALPHA_WINDOW[1]} "
              f"(ΔV = πR³α⁴/2); Pogorelov: s = −1/4, C = {ax.POGORELOV_C:.4f} (linear rim layer), "
              f"C = {C_nl:.4f} (nonlinear ridge, J* = {J:.5f}, slope overshoot f_min = {fmin:.4f})", "",
              "| γ | points in window | ΔV/R³ window | fitted s | local s range | C (fitted s) | C (s = −1/4) | "
              "C/C_linear | C/C_ridge |", "|---|---|---|---|---|---|---|---|---|"]
    for f in fits:
        lines.append(f"| {f['g']:.0e} | {f['npts']} | {f['dv'][0]:.2e} – {f['dv'][1]:.2e} | {f['s']:.4f} | "
                     f"{f['local'][0]:.3f} … {f['local'][1]:.3f} | {f['C']:.4f} | {f['C_fixed']:.4f} | "
                     f"{f['C_fixed'] / ax.POGORELOV_C:.3f} | {f['C_fixed'] / C_nl:.3f} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    if args.plot:
        plot_pogorelov(curves, C_nl, args.plot)


def plot_pogorelov(curves, C_ridge, path):
    """p γ^(1/4)/p_c against ΔV_dimple/R³ on log-log axes, each γ's branch beyond its fold of V,
    with Pogorelov's lines C (ΔV/R³)^(−1/4) for the linear rim layer and the nonlinear ridge."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax_ = plt.subplots(figsize=(6, 4.2))
    for g, dv, p in curves:
        keep = dv > 0
        ax_.loglog(dv[keep], p[keep] * g**0.25, label=f"γ = {g:.0e}")
    x = np.logspace(-3, np.log10(max(c[1].max() for c in curves)), 50)
    ax_.loglog(x, C_ridge * x**-0.25, "k--", label=f"Pogorelov, nonlinear ridge (C = {C_ridge:.3f})")
    ax_.loglog(x, ax.POGORELOV_C * x**-0.25, "k:", label=f"linear rim layer (C = {ax.POGORELOV_C:.3f})")
    ax_.set_xlabel("ΔV_dimple / R³")
    ax_.set_ylabel("p γ^(1/4) / p_c")
    ax_.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
