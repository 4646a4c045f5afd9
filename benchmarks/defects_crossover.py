"""The buckling transition of the icosahedral shell (Lidmar, Mirny & Nelson, PRE 68, 051910 (2003)).

Twelve +1 disclinations, flat rest curvature (b̄ = 0), zero pressure, R = Y = 1,
γ = Y R²/κ with Y the 2D Young modulus (LMN's definition). The rest metric is
ramped in at the smallest γ, then γ is increased step by step (κ changed in
place, each step followed in log κ by ``solve_parameter_path`` from the
previous shape). At each γ: the asphericity A = ⟨(r − r̄)²⟩_Ω/r̄² (solid-angle
average, ``classify.asphericity``: LMN's ⟨(R_i − R̄)²⟩/R̄² with the lattice's
equal-area vertices replaced by equal solid angles) and its node average
(mesh-weighted, shown for comparison), Q_6, W_6 (surface estimator), the class
of ``shapes.classify``, the branch indicator, energies, wall time.

A is not monotone: at small γ the thick shell sinks its defects slightly
(branch indicator < 0, W_6 of the dodecahedron's sign) and A falls with γ
until the cones start to buckle outward. Reported crossover γ:

* γ_A: where A crosses A* = SPHERICAL_FRACTION × A(icosahedron) = 2.0e-4, the
  classifier's spherical/polyhedral boundary (ln A interpolated linearly in
  ln γ between the two points that bracket it, above the minimum of A);
* γ×: a fit of A(γ) = A∞ (γ/γ×)^n / (1 + (γ/γ×)^n) to ln A over the points from
  the minimum of A on (power law below γ×, saturation A∞ above: γ× is where
  A = A∞/2), least squares on a grid of γ×, n with A∞ linear; needs 4 points;
* the γ of the steepest d ln A/d ln γ (midpoint of the steepest interval);
* γ_0, the onset: where the branch indicator (radial displacement at the
  defects minus its mean) changes sign from inward to outward, linear in ln γ
  between the bracketing points — the cones start to stand out. With I_h
  symmetry the l = 6 part of the shape is the one invariant harmonic, so
  W_6 = ±0.16975 throughout and its sign flips there too (+ below: the
  dodecahedron's sign, − above: the icosahedron's).

Why the smallest γ is 20 and not 10: the uniform state φ = λX of a shell with
flat rest curvature at p = 0 (λ² = 1 − 2(1−ν²)/γ) is itself unstable for γ
below γ_u ≈ 7.7 (l = 3; ``uniform_flat_threshold``, from the continuum's
harmonic energy, theory.harmonic_energy_matrix), and at γ = 10 it is too close
to that threshold for Newton on a coarse mesh (h = 0.3: stalls at t = 0, before
any metric is ramped in).

Run:  .venv/bin/python benchmarks/defects_crossover.py [--size 0.3] [--core 0.15] [--core-size a/2] [--points 10]
Writes docs/defects_crossover_<tag>.md and .json (rewritten after every γ) and a .png;
``--summary`` combines every docs/defects_crossover_*.json into docs/defects_crossover.png
and prints the table of γ×.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

DOCS = Path(__file__).resolve().parents[1] / "docs"


def uniform_flat_threshold(poisson=1.0 / 3.0, lmax=60):
    """γ below which φ = λX (flat rest curvature, p = 0) has a negative harmonic energy
    at some 2 ≤ l ≤ lmax (bisection in ln γ), and that l."""
    from fem_shells.physics import theory as th

    def worst(g):
        k = 1.0 / g
        lam = th.uniform_equilibrium_stretch(0.0, 1.0, poisson, k, 1.0, "flat")
        ev = [np.linalg.eigvalsh(th.harmonic_energy_matrix(l, 1.0, poisson, k, lam, 0.0, 1.0, "flat")).min()
              / (k * (l * (l + 1)) ** 2) for l in range(2, lmax + 1)]
        return min(ev), 2 + int(np.argmin(ev))
    lo, hi = 3.0, 20.0
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if worst(mid)[0] < 0 else (lo, mid)
    return hi, worst(lo)[1]


def surface_spectrum(model, lmax=12):
    """(deformed nodes φ, spectrum dict with "Q" and "W" by the surface estimator) of the
    model's shape, on rank 0; None on the other ranks."""
    from fem_shells.physics.shell import model_shape_arrays
    from fem_shells.shapes.spectroscopy import spectrum_of_mesh

    points, cells, u = model_shape_arrays(model)
    if points is None:
        return None
    return points + u, spectrum_of_mesh(points, cells, u, lmax=lmax, estimator="surface")


def shape_measures(model, lmax=12):
    from fem_shells.shapes import classify

    shape = surface_spectrum(model, lmax)
    if shape is None:
        return None
    phi, sp = shape
    r = np.linalg.norm(phi - phi.mean(axis=0), axis=1)
    cls = classify.classify(sp["Q"], sp["W"], lmax)
    return {"A": classify.asphericity(sp["Q"]), "A_nodes": float(np.mean((r - r.mean()) ** 2) / r.mean() ** 2),
            "Q6": float(sp["Q"][6]), "W6": sp["W"][6], "class": cls["class"] + (f" ({cls['solid']})" if cls["solid"] else "")}


def steepest(gammas, asph):
    """γ of the steepest d ln A/d ln γ (midpoint of the steepest interval) and that slope."""
    lg, la = np.log(gammas), np.log(asph)
    slope = np.diff(la) / np.diff(lg)
    i = int(np.argmax(slope))
    return float(np.exp(0.5 * (lg[i] + lg[i + 1]))), float(slope[i])


def threshold_crossing(gammas, asph, level=None):
    """γ where A first crosses ``level`` (default 0.1 A(icosahedron)) above the minimum of A,
    ln A linear in ln γ between the bracketing points; None when it does not cross."""
    from fem_shells.shapes import classify

    level = level or classify.SPHERICAL_FRACTION * classify.reference("icosahedron").asphericity
    g, a = np.asarray(gammas, float), np.asarray(asph, float)
    i0 = int(np.argmin(a))
    for i in range(i0, len(a) - 1):
        if a[i] < level <= a[i + 1]:
            t = math.log(level / a[i]) / math.log(a[i + 1] / a[i])
            return float(g[i] * (g[i + 1] / g[i]) ** t)
    return None


def sign_change(gammas, values):
    """γ of the first − → + change of ``values``, linear in ln γ; None if there is none."""
    for i in range(len(values) - 1):
        if values[i] < 0 <= values[i + 1]:
            t = values[i] / (values[i] - values[i + 1])
            return float(gammas[i] * (gammas[i + 1] / gammas[i]) ** t)
    return None


def rising(gammas, asph):
    """The points from the minimum of A on."""
    i0 = int(np.argmin(asph))
    return np.asarray(gammas, float)[i0:], np.asarray(asph, float)[i0:]


def crossover_fit(gammas, asph):
    """Least-squares fit of ln A = ln A∞ + ln(x^n/(1+x^n)), x = γ/γ×: returns (γ×, n, A∞, rms of ln)."""
    lg, la = np.log(np.asarray(gammas, float)), np.log(np.asarray(asph, float))
    best = None
    for lgc in np.linspace(lg.min() - 1.0, lg.max() + 1.0, 801):
        for n in np.linspace(0.2, 6.0, 117):
            shape = n * (lg - lgc) - np.logaddexp(0.0, n * (lg - lgc))
            c = float(np.mean(la - shape))
            rms = float(np.sqrt(np.mean((la - shape - c) ** 2)))
            if best is None or rms < best[3]:
                best = (float(np.exp(lgc)), float(n), float(np.exp(c)), rms)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=float, default=0.3)
    ap.add_argument("--core", type=float, default=0.15)
    ap.add_argument("--core-size", type=float, default=None,
                    help="element size at the cores (default core/2; the cores hold most of the cells)")
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument("--gmin", type=float, default=20.0)
    ap.add_argument("--gmax", type=float, default=1e5)
    ap.add_argument("--ramp-steps", type=int, default=4)
    ap.add_argument("--substeps", type=int, default=2)
    ap.add_argument("--summary", action="store_true")
    ap.add_argument("--sweep", help="with --summary: a sweep.csv of scenes/icosahedral_phase.toml to overlay "
                    "(each point ramped at its own γ)")
    args = ap.parse_args()
    if args.summary:
        return summary(args.sweep)

    from fem_shells.analyses import metric as am
    from fem_shells.analyses.defects import branch_indicator, ramp_rest_metric
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.defects import layout_disclinations
    from fem_shells.physics.shell import ShellModel, ShellParameters
    from fem_shells.shapes.platonic import solid_spectrum
    from fem_shells.solvers.errors import SolverError
    from fem_shells.solvers.newton import solve_parameter_path

    d = layout_disclinations("icosahedral")
    core_size = args.core / 2 if args.core_size is None else args.core_size
    mesh = sphere_mesh(1.0, args.size, 2, refine_points=[x.position for x in d], core_size=core_size,
                       node_points=True)
    omega = am.rest_conformal_factor(mesh, d, args.core, 1.0, "fem")
    gammas = np.geomspace(args.gmin, args.gmax, args.points)
    model = ShellModel(mesh, ShellParameters.from_gamma(gammas[0], rest_curvature="flat"), omega=omega)
    info = {"size": args.size, "core": args.core, "core_size": core_size, "cells": mesh.comm.allreduce(mesh.topology.index_map(2).size_local),
            "ideal_W6": solid_spectrum("icosahedron", "surface", lmax=10)["W"][6], "failure": None}
    tag = f"h{args.size:g}_a{args.core:g}" + ("" if args.core_size is None else f"_c{core_size:g}")
    rows = []
    start = time.perf_counter()
    ramp = ramp_rest_metric(model, d, steps=args.ramp_steps, branch="outward")
    info["ramp"] = {"steps": len(ramp.steps), "newton_iterations": ramp.newton_iterations}
    kappa = model.constants["bending"]
    for i, g in enumerate(gammas):
        its = 0
        if i > 0:
            k0, k1 = 1.0 / gammas[i - 1], 1.0 / g
            try:
                res = solve_parameter_path(model, lambda t: setattr(kappa, "value", k0 ** (1 - t) * k1 ** t),
                                           steps=args.substeps)
            except SolverError as e:
                info["failure"] = f"γ step {gammas[i - 1]:.4g} → {g:.4g}: {str(e)[:200]}"
                _write(tag, info, rows)
                print("FAILED:", info["failure"], flush=True)
                return
            its = res.newton_iterations
        m = shape_measures(model)
        if m is None:
            continue
        e = model.energies()
        rows.append({"gamma": float(g), **m, "branch": branch_indicator(model, d), "stretching": e["stretching"],
                     "bending": e["bending"], "newton": its, "wall": time.perf_counter() - start})
        _write(tag, info, rows)
        print(f"γ = {g:.4g}: A {m['A']:.3e} (nodes {m['A_nodes']:.3e}), Q6 {m['Q6']:.4f}, W6 {m['W6']}, "
              f"{m['class']}, {time.perf_counter() - start:.0f} s", flush=True)


def _write(tag, info, rows):
    (DOCS / f"defects_crossover_{tag}.json").write_text(json.dumps({"info": info, "rows": rows}, indent=1))
    if not rows:
        return
    lines = [f"# Icosahedral buckling transition: mesh size {info['size']:g}, core a = {info['core']:g} R, "
             f"core elements {info.get('core_size', info['core'] / 2):g} R ({info['cells']} cells)", "",
             "Generated by `benchmarks/defects_crossover.py` (see docs/defects_crossover.md). Flat rest "
             "curvature, p = 0, R = Y = 1, ν = 1/3; metric ramp at "
             f"γ = {rows[0]['gamma']:g}: {info['ramp']['steps']} steps, {info['ramp']['newton_iterations']} "
             "Newton iterations; then γ stepped in log κ from the previous shape. Wall times on a shared, "
             "heavily loaded machine.", "",
             f"Icosahedron (surface estimator): W_6 = {info['ideal_W6']:.5f}.", "",
             "| γ | A | A (nodes) | Q_6 | W_6 | class | branch | stretching | bending | Newton | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        w6 = "—" if r["W6"] is None else f"{r['W6']:.4f}"
        lines.append(f"| {r['gamma']:.4g} | {r['A']:.3e} | {r['A_nodes']:.3e} | {r['Q6']:.4f} | {w6} | {r['class']} "
                     f"| {r['branch']:+.3g} | {r['stretching']:.4e} | {r['bending']:.4e} | {r['newton']} "
                     f"| {r['wall']:.0f} |")
    if len(rows) > 1:
        g = np.array([r["gamma"] for r in rows])
        a = np.array([r["A"] for r in rows])
        gs, slope = steepest(g, a)
        ga = threshold_crossing(g, a)
        lines += ["", f"A crosses A* = 2.0e-4 at γ_A = {'—' if ga is None else format(ga, '.3g')}; steepest "
                  f"d ln A/d ln γ = {slope:.2f} at γ ≈ {gs:.3g}."]
        gr, ar = rising(g, a)
        if len(gr) >= 4:
            gc, n, ainf, rms = crossover_fit(gr, ar)
            lines += ["", f"Fit A = A∞ x^n/(1+x^n), x = γ/γ× (γ ≥ {gr[0]:.3g}): γ× = {gc:.3g}, n = {n:.2f}, "
                      f"A∞ = {ainf:.3e} (rms of ln A {rms:.2f})."]
        lines += ["", "Lidmar–Mirny–Nelson: γ ≈ 154."]
    if info.get("failure"):
        lines += ["", f"Stopped: {info['failure']}"]
    (DOCS / f"defects_crossover_{tag}.md").write_text("\n".join(lines) + "\n")


def summary(sweep_csv=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = []
    for f in sorted(DOCS.glob("defects_crossover_h*.json")):
        data = json.loads(f.read_text())
        if len(data["rows"]) > 1:
            runs.append(data)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    print("| mesh size h | core a | core elements | R/a | cells | γ done | γ_0 (onset) | γ_A (A = 2e-4) | γ× (fit) | n | A∞ "
          "| steepest at γ |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    fmt = lambda v, f=".3g": "—" if v is None else format(v, f)  # noqa: E731
    for data in runs:
        info, rows = data["info"], data["rows"]
        g = np.array([r["gamma"] for r in rows])
        a = np.array([r["A"] for r in rows])
        gr, ar = rising(g, a)
        gc, n, ainf, _ = crossover_fit(gr, ar) if len(gr) >= 4 else (None, None, None, None)
        gs, _ = steepest(g, a)
        ga = threshold_crossing(g, a)
        g0 = sign_change(g, [r["branch"] for r in rows])
        label = f"h = {info['size']:g}, a = {info['core']:g}, core elements {info.get('core_size', info['core'] / 2):g}"
        line = ax[0].loglog(g, a, "o-", label=f"{label}: γ_A = {fmt(ga)}")[0]
        if gc:
            gg = np.geomspace(gr.min(), gr.max(), 200)
            ax[0].loglog(gg, ainf * (gg / gc) ** n / (1 + (gg / gc) ** n), ":", color=line.get_color())
        ax[1].semilogx(g, [r["Q6"] for r in rows], "o-", label=label)
        done = f"{g.min():.3g}–{g.max():.3g} ({len(g)})" + (" stopped" if info.get("failure") else "")
        print(f"| {info['size']:g} | {info['core']:g} | {info.get('core_size', info['core'] / 2):g} | {1 / info['core']:.3g} | {info['cells']} | {done} "
              f"| {fmt(g0)} | {fmt(ga)} | {fmt(gc)} | {fmt(n, '.2f')} | {fmt(ainf, '.2e')} | {gs:.3g} |")
    if sweep_csv:
        import csv
        with open(sweep_csv) as f:
            points = [r for r in csv.DictReader(f) if r["status"] == "ok" and r["asphericity"]]
        print()
        print("| sweep: core a | R/a | γ | A | class | branch indicator | γ_0 | γ_A | γ× (fit: n, A∞) |")
        print("|---|---|---|---|---|---|---|---|---|")
        folder = Path(sweep_csv).parent / "points"

        def branch(r):
            res = json.loads((folder / r["id"] / "results.json").read_text())
            return res["defects"]["branch"]["radial_excess"]
        for core in sorted({float(r["defects.core"]) for r in points}):
            pts = sorted((float(r["fvk"]), float(r["asphericity"]), r["class"] + (f" ({r['solid']})" if r["solid"] else ""),
                          branch(r)) for r in points if float(r["defects.core"]) == core)
            g, a = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
            ga = threshold_crossing(g, a) if len(g) > 1 else None
            g0 = sign_change(g, [p[3] for p in pts])
            gr, ar = rising(g, a)
            fit = "—"
            if len(gr) >= 4:
                gc, n, ainf, _ = crossover_fit(gr, ar)
                fit = f"{gc:.3g} ({n:.2f}, {ainf:.2e})"
            ax[0].loglog(g, a, "s--", mfc="none", label=f"sweep, a = {core:g} (own ramp): γ_A = {fmt(ga)}")
            for gi, ai, c, b in pts:
                print(f"| {core:g} | {1 / core:.3g} | {gi:.4g} | {ai:.3e} | {c} | {b:+.4f} | {fmt(g0)} | {fmt(ga)} "
                      f"| {fit} |")
    from fem_shells.shapes import classify
    a_ico = classify.reference("icosahedron").asphericity
    ax[0].axhline(a_ico, color="k", lw=0.8, label="icosahedron")
    ax[0].axhline(classify.SPHERICAL_FRACTION * a_ico, color="k", lw=0.8, ls=":", label="A* (classifier)")
    ax[0].axvline(154, color="gray", ls="--", label="LMN γ ≈ 154")
    ax[0].set_xlabel("γ = YR²/κ")
    ax[0].set_ylabel("asphericity A")
    ax[0].legend(fontsize=7)
    ax[1].axvline(154, color="gray", ls="--")
    ax[1].set_xlabel("γ = YR²/κ")
    ax[1].set_ylabel("Q_6")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(DOCS / "defects_crossover.png", dpi=110)


if __name__ == "__main__":
    main()
