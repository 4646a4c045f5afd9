"""Continuum and lattice at zero pressure: the (P, 0) shell against the FEM at a = ℓ(P).

    .venv/bin/python benchmarks/evolver/lattice_convergence.py                    # P = 8 16 32, γ = 20 … 5000
    .venv/bin/python benchmarks/evolver/lattice_convergence.py --only fem --P 16 --size 0.14 --core-fraction 0.33
    .venv/bin/python benchmarks/evolver/lattice_convergence.py --render-only

The scene (Lidmar, Mirny & Nelson's): twelve +1 disclinations at the vertices of an
icosahedron, a flat crystal (rest metric flat outside the cones, rest curvature zero:
b̄ = 0, H0 = 0), zero pressure, ν = 1/3. Both models are scaled to R = Y = 1 with R the
radius of the sphere of the rest area (4πR² = the area of the unstressed crystal), so
κ = 1/γ, γ = Y R²/κ, and the volume is reported as V/V_sphere, V_sphere = 4πR³/3.

* Lattice: Surface Evolver's (P, 0) shell (evolver_model: Green-strain ``linear_elastic``
  stretching on flat facets, ``star_perp_sq_mean_curvature`` bending κ_E ∫(H − H0)² dA,
  κ_E = 2κ, h_zero = 0), every facet's reference equilateral with the mean bond ℓ̄ of the
  lattice, scaled so that 20P²(√3/4)ℓ̄² = 4π; no volume constraint. At each γ it relaxes
  from the (P, 0) sphere by evolver_model's recipe (Newton, then saddle escapes until no
  negative Hessian eigenvalue is left: a certified local minimum).
* FEM: the same defects as rest-metric sources (``rest_conformal_factor``), core a = ℓ̄(P)
  in units of R, mesh size ``--size`` with elements ``--core-fraction``·a at the cores;
  ``bending_model`` "helfrich" (the lattice's energy, κ_E(H − H0)² on the current surface)
  and "koiter" (the project's default, in the rest metric). The rest metric is ramped in
  at the smallest γ (``ramp_rest_metric``, outward branch), then κ is continued in ln κ
  through the other γ (``solve_parameter_path``), each from the previous shape.

Observables, the same estimator on both: the asphericity A = Σ_{l=2}^{12} (2l+1) Q_l² and
Q_6, W_6 of the surface estimator (solid-angle weights; the lattice's flat facets, the
FEM's curved P2 surface), V/V_sphere, the elastic energy over κ; for the lattice also
LMN's vertex average A_v = var(R_i)/R̄² about the centroid. The cone height is the mean
radius at the twelve defects minus the mean radius (lattice: of the vertices; FEM:
``branch_indicator``), > 0 when the cones stand out.

Evolver runs in a background thread while the FEM runs in this one (two cores); every
finished point is added to docs/lattice.json and docs/lattice.md is rewritten from it.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(ROOT))

import evolver_model as em  # noqa: E402
from defects_crossover import sign_change, threshold_crossing  # noqa: E402
from docs_section import head_commit  # noqa: E402
import icosadeltahedron as ico  # noqa: E402
from fem_shells.shapes import classify  # noqa: E402
from fem_shells.shapes import spectroscopy as sp  # noqa: E402

DOCS = ROOT / "docs"
JSON = DOCS / "lattice.json"
GAMMAS = (20.0, 100.0, 316.0, 1000.0, 5000.0)
NU = 1 / 3
LMAX = 12
MODELS = ("helfrich", "koiter")
_lock = threading.Lock()


def unit_rest_lattice(p: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The (P, 0) sphere scaled so that its equilateral rest crystal (mean bond ℓ̄) has area 4π:
    (points, triangles, ℓ̄)."""
    x, tri = ico.caspar_klug(p)
    e = ico.edges(tri)
    bond = float(np.linalg.norm(x[e[:, 1]] - x[e[:, 0]], axis=1).mean())
    scale = math.sqrt(4 * math.pi / (20 * p * p * math.sqrt(3) / 4 * bond**2))
    return x * scale, tri, bond * scale


def shape_row(points: np.ndarray, cells: np.ndarray, volume: float, energy: float, gamma: float,
              cone_height: float) -> dict:
    """The observables of a shape (nodes, P1 or P2 cells) of the unit-rest-area scene."""
    s = sp.spectrum_of_mesh(points, cells, estimator="surface", lmax=LMAX)
    return {"A": classify.asphericity(s["Q"]), "Q6": float(s["Q"][6]), "W6": s["W"][6],
            "V": volume / (4 * math.pi / 3), "E": energy * gamma, "cone": cone_height}


def lattice_point(p: int, gamma: float, workdir: Path) -> dict:
    """Evolver's flat-rest (P, 0) shell at γ, zero pressure, relaxed from the sphere."""
    x, tri, bond = unit_rest_lattice(p)
    text = em.datafile(x, tri, young=1.0, kappa_e=2.0 / gamma, h_zero=0.0, poisson=NU, rest="flat",
                       fixed_volume=False)
    _, out, wall = em.run(text, em.deflation_commands([]), workdir, name=f"zero_P{p}_g{gamma:g}")
    st = em.parse_states(out, len(x))[0]
    y = st["points"]
    r = np.linalg.norm(y - y.mean(axis=0), axis=1)
    five = ico.coordination(tri, len(x)) == 5
    row = shape_row(y, tri, st["volume"], st["stretch"] + st["bend"], gamma, float(r[five].mean() - r.mean()))
    return {"model": "lattice", "P": p, "a": bond, "gamma": gamma, "dofs": 3 * len(x), "wall_s": wall,
            "A_vertex": float(np.var(r) / r.mean() ** 2), "saddle_steps": st["saddle_steps"],
            "negative_eigenvalues": st["negative_eigenvalues"], **row}


def fem_series(p: int, bending_model: str, gammas, size: float, core_fraction: float, ramp_steps: int,
               substeps: int, record, branch: str = "outward", ramp_gamma: float | None = None) -> None:
    """The FEM shell at a = ℓ̄(P) through ``gammas``: the rest metric ramped in at ``ramp_gamma``
    (default the smallest γ; nudged to ``branch``), then continued in ln κ up through the larger γ
    and, from the ramp's state again, down through the smaller ones; ``record(row)`` for every γ
    reached, a row with "failure" where a step fails (that direction stops there)."""
    from fem_shells.analyses import metric as am
    from fem_shells.analyses.defects import branch_indicator, ramp_rest_metric
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.defects import layout_disclinations
    from fem_shells.physics.shell import ShellModel, ShellParameters, model_shape_arrays
    from fem_shells.solvers.errors import SolverError
    from fem_shells.solvers.newton import solve_parameter_path

    a = unit_rest_lattice(p)[2]
    d = layout_disclinations("icosahedral")
    t0 = time.perf_counter()
    mesh = sphere_mesh(1.0, size, 2, refine_points=[x.position for x in d], core_size=core_fraction * a,
                       node_points=True)
    omega = am.rest_conformal_factor(mesh, d, a, 1.0, "fem")
    g0 = min(gammas) if ramp_gamma is None else ramp_gamma
    model = ShellModel(mesh, ShellParameters.from_gamma(g0, rest_curvature="flat", poisson=NU,
                                                        bending_model=bending_model), omega=omega)
    base = {"model": bending_model, "P": p, "a": a, "size": size, "core_fraction": core_fraction, "branch": branch,
            "ramp_gamma": g0, "dofs": model.space.dofmap.index_map.size_global * model.space.dofmap.index_map_bs}
    kappa = model.constants["bending"]

    def measure(g, newton, t):
        points, cells, u = model_shape_arrays(model)
        e = model.energies()
        cone = branch_indicator(model, d)
        if points is not None:
            record({**base, "gamma": g, "newton": newton, "wall_s": time.perf_counter() - t,
                    "wall_total_s": time.perf_counter() - t0,
                    **shape_row(points + u, cells, model.volume(), e["stretching"] + e["bending"], g, cone)})

    t = time.perf_counter()
    try:
        measure(g0, ramp_rest_metric(model, d, steps=ramp_steps, branch=branch).newton_iterations, t)
    except SolverError as e:
        record({**base, "gamma": g0, "failure": str(e)[:300]})
        return
    ramped = model.snapshot()
    for direction in (sorted(g for g in gammas if g > g0), sorted((g for g in gammas if g < g0), reverse=True)):
        model.restore(ramped)
        kappa.value = 1.0 / g0
        previous = g0
        for g in direction:
            t = time.perf_counter()
            k0, k1 = 1.0 / previous, 1.0 / g
            try:
                newton = solve_parameter_path(model, lambda s: setattr(kappa, "value", k0 ** (1 - s) * k1 ** s),
                                              steps=substeps).newton_iterations
            except SolverError as e:
                record({**base, "gamma": g, "failure": str(e)[:300]})
                break
            measure(g, newton, t)
            previous = g


def load() -> dict:
    return json.loads(JSON.read_text()) if JSON.exists() else {"runs": [], "rows": []}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--P", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--gamma", type=float, nargs="+", default=list(GAMMAS))
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    ap.add_argument("--only", choices=["lattice", "fem"], help="run only one side")
    ap.add_argument("--size", type=float, default=0.2, help="FEM mesh size (units of R)")
    ap.add_argument("--core-fraction", type=float, default=0.5, help="FEM core elements / a")
    ap.add_argument("--ramp-steps", type=int, default=4)
    ap.add_argument("--branch", default="outward", choices=["outward", "none"],
                    help="the ramp's nudge at the defects")
    ap.add_argument("--ramp-gamma", type=float, help="the γ of the ramp (default the smallest)")
    ap.add_argument("--substeps", type=int, default=3, help="continuation steps between two γ")
    ap.add_argument("--workdir", type=Path, default=ROOT / "results" / "lattice")
    ap.add_argument("--render-only", action="store_true")
    args = ap.parse_args(argv)
    data = load()
    if not args.render_only:
        gammas = sorted(args.gamma)
        run = {"command": " ".join(sys.argv[1:]) or "(defaults)",
               "date": f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M}",
               "machine": f"{platform.node()} ({platform.machine()}, {os.cpu_count()} cores), "
                          f"load average {os.getloadavg()[0]:.1f} at the start", "commit": head_commit()}
        data["runs"].append(run)

        def record(row):
            with _lock:
                key = _key(row)
                data["rows"] = [r for r in data["rows"] if _key(r) != key] + [{**row, "run": len(data["runs"])}]
                JSON.write_text(json.dumps(data, indent=1, default=float))
                render(data)
            print(f"  {row['model']:8s} P = {row['P']:2d} γ = {row['gamma']:6g}: "
                  + (f"FAILED {row['failure']}" if "failure" in row else
                     f"A {row['A']:.3e} V {row['V']:.5f} E/κ {row['E']:.4g} ({row['wall_s']:.1f} s)"), flush=True)

        with ThreadPoolExecutor(max_workers=1) as pool:
            jobs = [pool.submit(lambda p=p, g=g: record(lattice_point(p, g, args.workdir)))
                    for p in args.P for g in gammas] if args.only != "fem" else []
            if args.only != "lattice":
                for p in args.P:
                    for m in args.models:
                        fem_series(p, m, gammas, args.size, args.core_fraction, args.ramp_steps,
                                   args.substeps, record, args.branch, args.ramp_gamma)
            for j in jobs:
                j.result()
    render(data)


def _key(r) -> tuple:
    return (r["model"], r["P"], r["gamma"], r.get("size"), r.get("core_fraction"))


def _fmt(v, f):
    return "—" if v is None else format(v, f)


def render(data: dict) -> None:
    """docs/lattice.md from the rows of docs/lattice.json."""
    rows = [r for r in data["rows"] if "failure" not in r]
    lattice = {(r["P"], r["gamma"]): r for r in rows if r["model"] == "lattice"}
    fem_keys = sorted({(r["size"], r["core_fraction"]) for r in rows if r["model"] != "lattice"})
    main_key = (0.2, 0.5) if (0.2, 0.5) in fem_keys else (fem_keys[0] if fem_keys else None)
    out = ["# Continuum and lattice at zero pressure", "",
           "Generated by `benchmarks/evolver/lattice_convergence.py` (its docstring has the scene, "
           "the two models and the estimators); raw data `docs/lattice.json`. Runs:", ""]
    out += [f"{i + 1}. `{r['command']}` on {r['date']} UTC, commit {r['commit']}, {r['machine']}."
            for i, r in enumerate(data["runs"])]
    out += ["", "Flat crystal with twelve +1 disclinations, p = 0, ν = 1/3, R = Y = 1 (R: the sphere of "
            "the rest area), κ = 1/γ. Lattice: Surface Evolver's (P, 0) shell, κ_E = 2κ, certified local "
            "minimum; FEM at core a = ℓ̄(P). A, Q_6, W_6: surface estimator (solid angle, l ≤ 12) on "
            "both; A_v: the lattice's vertex variance (LMN's); cone: mean radius at the defects minus "
            "the mean radius; E/κ: elastic energy over κ; wall: the lattice's relaxation from the "
            "sphere, the FEM's ramp (first γ) or continuation step.", ""]
    out += ["## The three models, point by point", "",
            "| γ | P | a | model | dofs | A | A_v | Q_6 | W_6 | V/V_sphere | E/κ | cone | wall [s] |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    order = {"lattice": 0, "helfrich": 1, "koiter": 2}
    for r in sorted(rows, key=lambda r: (r["gamma"], r["P"], order[r["model"]], r.get("size", 0))):
        name = r["model"] if r["model"] == "lattice" else (
            f"FEM {r['model']}" + ("" if (r["size"], r["core_fraction"]) == main_key
                                   else f" (h {r['size']:g}, core el. {r['core_fraction']:g} a)"))
        w6 = _fmt(r["W6"], "+.4f")
        out.append(f"| {r['gamma']:g} | {r['P']} | {r['a']:.4f} | {name} | {r['dofs']} | {r['A']:.3e} "
                   f"| {_fmt(r.get('A_vertex'), '.3e')} | {r['Q6']:.4f} | {w6} | {r['V']:.5f} | {r['E']:.4g} "
                   f"| {r['cone']:+.4f} | {r['wall_s']:.1f} |")
    failures = [r for r in data["rows"] if "failure" in r]
    if failures:
        out += ["", "Stopped series:", ""]
        out += [f"- FEM {r['model']}, P = {r['P']}, h = {r['size']:g} (ramp at γ = {r.get('ramp_gamma', 20):g}): "
                f"at γ = {r['gamma']:g}: {r['failure']}" for r in failures]
    if main_key:
        out += ["", f"## FEM minus lattice (FEM at h = {main_key[0]:g}, core elements {main_key[1]:g} a)", "",
                "Relative differences of A and E/κ, absolute of V/V_sphere, at the same γ and a = ℓ̄(P); "
                "rate: −d ln|Δ|/d ln P over P = 8 → 32 (least squares), to set beside the lattice's own "
                "bending error, which falls at rate 2 (docs/evolver.md, calibration).", "",
                "| γ | model | quantity | P = 8 | P = 16 | P = 32 | rate |", "|---|---|---|---|---|---|---|"]
        fem = {(r["model"], r["P"], r["gamma"]): r for r in rows
               if r["model"] != "lattice" and (r["size"], r["core_fraction"]) == main_key}
        ps = sorted({r["P"] for r in rows})
        for g in sorted({r["gamma"] for r in rows}):
            for m in MODELS:
                for q, rel in (("A", True), ("V", False), ("E", True)):
                    vals = {}
                    for p in ps:
                        if (m, p, g) in fem and (p, g) in lattice:
                            f, lv = fem[(m, p, g)][q], lattice[(p, g)][q]
                            vals[p] = f / lv - 1 if rel else f - lv
                    if not vals:
                        continue
                    rate = "—"
                    good = [p for p in vals if abs(vals[p]) > 0]
                    if len(good) >= 2:
                        rate = f"{-np.polyfit(np.log(good), np.log([abs(vals[p]) for p in good]), 1)[0]:.2f}"
                    cells = " | ".join(("—" if p not in vals else (f"{100 * vals[p]:+.2f} %" if rel else f"{vals[p]:+.5f}"))
                                       for p in (8, 16, 32))
                    label = {"A": "A", "V": "V/V_sphere", "E": "E/κ"}[q]
                    out.append(f"| {g:g} | {m} | {label} | {cells} | {rate} |")
    out += _mesh_check(rows, main_key, fem_keys)
    out += _crossover(rows, main_key)
    (DOCS / "lattice.md").write_text("\n".join(out) + "\n")


def _mesh_check(rows, main_key, fem_keys) -> list[str]:
    """The FEM's own discretisation error: each finer FEM series against the main one, the largest
    change over the γ of each model and P."""
    out = []
    for key in (k for k in fem_keys if k != main_key):
        out += ["", f"## The FEM's own error: h = {key[0]:g}, core elements {key[1]:g} a against the main mesh", "",
                "Largest change over the five γ (A, E/κ relative; V/V_sphere absolute); to set beside the FEM-minus-"
                "lattice differences above.", "", "| model | P | max ΔA/A | max ΔV | max ΔE/E |", "|---|---|---|---|---|"]
        for m in MODELS:
            for p in (8, 16, 32):
                pairs = [(a, b) for a in rows for b in rows if a["model"] == b["model"] == m and a["P"] == b["P"] == p
                         and a["gamma"] == b["gamma"] and (a["size"], a["core_fraction"]) == main_key
                         and (b["size"], b["core_fraction"]) == key]
                if pairs:
                    out.append(f"| {m} | {p} | {max(abs(b['A'] / a['A'] - 1) for a, b in pairs):.2e} "
                               f"| {max(abs(b['V'] - a['V']) for a, b in pairs):.1e} "
                               f"| {max(abs(b['E'] / a['E'] - 1) for a, b in pairs):.2e} |")
    return out


def _crossover(rows, main_key) -> list[str]:
    """The crossover γ of each model and P (docs/defects_crossover.md's definitions): γ_A where A
    crosses A* = 0.1 A(icosahedron), ln A linear in ln γ between the bracketing points, and γ_0
    where the cone height turns from inward to outward."""
    level = classify.SPHERICAL_FRACTION * classify.reference("icosahedron").asphericity
    out = ["", f"## The crossover: γ_A (A = A* = {level:.1e}) and γ_0 (cones turn outward)", "",
           "From the five γ above (so γ_A is interpolated over a factor 3–5 in γ); definitions as in "
           "docs/defects_crossover.md.", "", "| model | P = 8: γ_A, γ_0 | P = 16: γ_A, γ_0 | P = 32: γ_A, γ_0 |",
           "|---|---|---|---|"]
    for m in ("lattice", *MODELS):
        cells = []
        for p in (8, 16, 32):
            pts = sorted((r["gamma"], r["A"], r["cone"]) for r in rows if r["model"] == m and r["P"] == p
                         and (m == "lattice" or (r["size"], r["core_fraction"]) == main_key))
            if len(pts) < 2:
                cells.append("—")
                continue
            g = [x[0] for x in pts]
            ga, g0 = threshold_crossing(g, [x[1] for x in pts], level), sign_change(g, [x[2] for x in pts])
            cells.append(f"{_fmt(ga, '.3g')}, {_fmt(g0, '.3g') if g0 else ('< ' + format(g[0], 'g') if pts[0][2] > 0 else '—')}")
        out.append(f"| {m if m == 'lattice' else 'FEM ' + m} | " + " | ".join(cells) + " |")
    return out


if __name__ == "__main__":
    main()
