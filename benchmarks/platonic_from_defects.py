"""Every Platonic shape from its defects: which defect set and branch gives which solid.

Flat rest curvature, p = 0, R = Y = 1, γ raised from 20 to ``--gamma`` (log κ
continuation from the ramped state at γ = 20). Cases:

* icosahedral / octahedral / tetrahedral layouts (12 × π/3, 6 × 2π/3, 4 × π),
  outward branch → icosahedron / octahedron / tetrahedron?
* the same 12 (6) defects on the inward branch → dodecahedron (cube)?
* the duals' own cone sets as custom sites: 20 × π/5 at the dodecahedron's
  vertices (q = 3/5), 8 × π/2 at the cube's (q = 3/2).

Judge: W_l of the lowest even l at which the ideal solid's Q_l is non-zero
(surface estimator, fem_shells.shapes.platonic.solid_spectrum), against each
of the five solids; the closest solid is reported, "within 10 %" marked.

Run:  .venv/bin/python benchmarks/platonic_from_defects.py [--size 0.15] [--gamma 5000] [--cases 0,3]
Each finished case is stored in docs/platonic_from_defects.json with the commit and date it
ran at (replacing an earlier row of the same case, size and γ), and docs/platonic_from_defects.md
(or --out) and the table "platonic-from-defects" of docs/results.md are rewritten from all
stored rows, so that runs of a few cases each add up to the table. (The rows of 2026-12-17,
from before commits were recorded, carry the commit that stored them, marked "stored".)
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from docs_section import head_commit, runs_stamp, write_table  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs"
SOLIDS = ("tetrahedron", "cube", "octahedron", "dodecahedron", "icosahedron")


class Site:
    def __init__(self, position, deficit):
        self.position, self.angle_deficit = tuple(position), deficit


def cone_set(solid):
    """Sites at the vertices of ``solid`` carrying 4π/n each."""
    from fem_shells.shapes.platonic import vertices

    v = np.asarray(vertices(solid), float)
    v /= np.linalg.norm(v, axis=1)[:, None]
    return [Site(p, 4 * math.pi / len(v)) for p in v]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=float, default=0.15)
    ap.add_argument("--gamma", type=float, default=5000.0)
    ap.add_argument("--cases", default="all", help="comma-separated case indices (0-6), in that order")
    ap.add_argument("--out", default=str(DOCS / "platonic_from_defects.md"), help="the table to (re)write")
    ap.add_argument("--render-only", action="store_true", help="rewrite the tables from the stored rows")
    args = ap.parse_args()
    if args.render_only:
        _write(args, json.loads(Path(args.out).with_suffix(".json").read_text()))
        return

    from fem_shells.analyses import metric as am
    from fem_shells.analyses.defects import ramp_rest_metric
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.defects import layout_disclinations
    from fem_shells.physics.shell import ShellModel, ShellParameters
    from fem_shells.shapes.platonic import solid_spectrum
    from fem_shells.shapes import classify
    from fem_shells.solvers.newton import solve_parameter_path
    from defects_crossover import surface_spectrum

    ideal = {s: solid_spectrum(s, "surface", lmax=12) for s in SOLIDS}
    cases = [("icosahedral", "outward", lambda: layout_disclinations("icosahedral"), "icosahedron"),
             ("octahedral", "outward", lambda: layout_disclinations("octahedral"), "octahedron"),
             ("tetrahedral", "outward", lambda: layout_disclinations("tetrahedral"), "tetrahedron"),
             ("icosahedral", "inward", lambda: layout_disclinations("icosahedral"), "dodecahedron"),
             ("octahedral", "inward", lambda: layout_disclinations("octahedral"), "cube"),
             ("20 × π/5 cones", "outward", lambda: cone_set("dodecahedron"), "dodecahedron"),
             ("8 × π/2 cones", "outward", lambda: cone_set("cube"), "cube")]
    order = [(c[0], c[1]) for c in cases]
    if args.cases != "all":
        cases = [cases[int(i)] for i in args.cases.split(",")]
    for name, branch, sites_of, target in cases:
        start = time.perf_counter()
        d = sites_of()
        x = np.array([s.position for s in d])
        cos = x @ x.T
        np.fill_diagonal(cos, -1)
        gap = float(np.arccos(cos.max()))
        core = min(0.1, gap / 3)
        mesh = sphere_mesh(1.0, args.size, 2, refine_points=[s.position for s in d], core_size=core / 2,
                           node_points=True)
        omega = am.rest_conformal_factor(mesh, d, core, 1.0, "fem")
        model = ShellModel(mesh, ShellParameters.from_gamma(20.0, rest_curvature="flat"), omega=omega)
        status = "ok"
        try:
            ramp_rest_metric(model, d, steps=4, branch=branch, seed_amplitude=0.02)
            kappa = model.constants["bending"]
            k0, k1 = 1 / 20.0, 1 / args.gamma
            solve_parameter_path(model, lambda t: setattr(kappa, "value", k0 ** (1 - t) * k1 ** t), steps=8)
        except Exception as err:   # noqa: BLE001 - a benchmark reports the failure and goes on
            status = f"failed: {str(err)[:80]}"
        from fem_shells.analyses.defects import branch_indicator
        side = branch_indicator(model, d)
        sp = surface_spectrum(model, lmax=12)[1]
        asph = classify.asphericity(sp["Q"])
        l = min(l for l in range(2, 13, 2) if ideal[target]["Q"][l] > 1e-3)
        w = sp["W"][l]
        dist = {s: abs(w - ideal[s]["W"][l]) / abs(ideal[s]["W"][l]) if w is not None and ideal[s]["W"][l] else math.inf
                for s in SOLIDS}
        closest = min(dist, key=dist.get)
        row = [name, branch, len(d), core, target, l, w, ideal[target]["W"][l], dist[target], closest,
               side, asph, time.perf_counter() - start, status, args.size, args.gamma, head_commit(),
               f"{datetime.date.today()}"]
        print(row, flush=True)
        store = Path(args.out).with_suffix(".json")
        rows = json.loads(store.read_text()) if store.exists() else []
        rows = [r for r in rows if r[:2] + r[14:16] != row[:2] + row[14:16]] + [row]
        rows.sort(key=lambda r: (r[14], r[15], order.index((r[0], r[1]))))
        store.write_text(json.dumps(rows, indent=1) + "\n")
        _write(args, rows)


def _write(args, rows):
    """docs/platonic_from_defects.md (or --out) and docs/results.md's table from ``rows``."""
    table = ["| defects | branch | n | core | h | γ | target | l | W_l | W_l target | rel. diff | closest | "
             "radial excess | asphericity | wall (s) | status |", "|" + "---|" * 16]
    for r in rows:
        w = "—" if r[6] is None else f"{r[6]:.4f}"
        table.append(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.3g} | {r[14]:g} | {r[15]:g} | {r[4]} | {r[5]} | {w} | "
                     f"{r[7]:.4f} | {r[8]:.3f}{' ✓' if r[8] < 0.1 else ''} | {r[9]} | {r[10]:+.4f} | {r[11]:.3e} | "
                     f"{r[12]:.0f} | {r[13]} |")
    runs = runs_stamp((r[16], r[17]) for r in rows)
    Path(args.out).write_text("\n".join(
        ["# Every Platonic shape from its defects", "",
         "Generated by `benchmarks/platonic_from_defects.py` (flat rest curvature, p = 0, γ = 20 → γ "
         "by log-κ continuation, mesh size h). W_l at the lowest even l of the target solid's spectrum "
         "(surface estimator); 'closest' is the solid whose W_l is nearest. Wall times are serial, with "
         f"other jobs on the machine beside them. Runs: {runs}.", "", *table]) + "\n")
    write_table(DOCS / "results.md", "platonic-from-defects", table, "benchmarks/platonic_from_defects.py", runs)


if __name__ == "__main__":
    main()
