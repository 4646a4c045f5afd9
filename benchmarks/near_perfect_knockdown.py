"""What the near-perfect limit costs: mesh, dimple core and step for κ_d to 1 %.

    .venv/bin/python benchmarks/near_perfect_knockdown.py [-j 2] [--amplitudes 0.05,0.2,1]
        [--sizes 0.8,0.5,0.4,0.3] [--cores 1,2,4] [--ds-max 0.1,0.3]

A rerun into the same -o folder runs only the grid's new points (the sweep resumes) and
tabulates all of them.

``scenes/dimpled_knockdown.toml`` (γ = 10³, λ = 1.5) swept with ``fem-shells sweep`` over the
dimple's amplitude δ/h, the mesh size away from the dimple (``mesh.size``), the element size
in the dimple's core (``imperfection.0.mesh_size`` = β0/n for each n of ``--cores``,
β0 = λ γ^(−1/4) the dimple's angle) and the continuation's largest step
(``analysis.knockdown.ds_max``). Every run is set beside
``physics.axisymmetric.imperfect_knockdown`` (the same energy on states of revolution, no FEM
code, converged to 4e-6 p_c), and for each amplitude the cheapest run within 1 % of it is
named, and within 0.1 %. The section "The near-perfect limit: what 1 % costs" of
docs/imperfections.md gets the table: κ_d, its error, the critical point's type, dofs, steps
and wall time of every run.

As δ → 0 the dimple's fold approaches the perfect sphere's bifurcation and the mesh, graded
about one axis, becomes an imperfection of its own (at δ = 0 the FEM folds 2.6e-3 below p*):
the small amplitudes are where the numerical parameters decide the answer.
"""
import argparse
import json
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from docs_section import head_commit, write_section  # noqa: E402
from scene_sweep import run_scene_sweep  # noqa: E402

from fem_shells.physics.axisymmetric import imperfect_knockdown  # noqa: E402
from fem_shells.scene import load_scene  # noqa: E402

SCENE = ROOT / "scenes" / "dimpled_knockdown.toml"
TOLERANCES = (0.01, 0.001)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("-j", type=int, default=2)
    parser.add_argument("--amplitudes", default="0.05,0.2,1")
    parser.add_argument("--sizes", default="0.8,0.5,0.4,0.3")
    parser.add_argument("--cores", default="1,2,4", help="core element sizes β0/n: the n")
    parser.add_argument("--ds-max", default="0.1,0.3")
    parser.add_argument("-o", default=str(ROOT / "results" / "near_perfect_knockdown"))
    parser.add_argument("--md", default=str(ROOT / "docs" / "imperfections.md"))
    args = parser.parse_args()
    scene = load_scene(SCENE)
    gamma, width = scene.parameters().gamma, scene["imperfection"][0]["width"]
    beta0 = width * gamma ** -0.25
    cores = {f"{beta0 / int(n):.6g}": int(n) for n in args.cores.split(",")}
    rows, wall = run_scene_sweep(SCENE, [f"imperfection.0.amplitude={args.amplitudes}",
                                         f"mesh.size={args.sizes}",
                                         "imperfection.0.mesh_size=" + ",".join(cores),
                                         f"analysis.knockdown.ds_max={args.ds_max}"], args.o, args.j)
    references = {}
    for amp in {float(r["imperfection.0.amplitude"]) for r in rows}:
        t0 = time.perf_counter()
        references[amp] = (imperfect_knockdown(gamma, amp, width=width)["p"], time.perf_counter() - t0)
    table, best = [], {}
    for r in sorted(rows, key=lambda r: (float(r["imperfection.0.amplitude"]), -float(r["mesh.size"]),
                                         -float(r["imperfection.0.mesh_size"]),
                                         float(r["analysis.knockdown.ds_max"]))):
        amp, ref = float(r["imperfection.0.amplitude"]), references[float(r["imperfection.0.amplitude"])][0]
        core = cores[f"{float(r['imperfection.0.mesh_size']):.6g}"]
        head = (f"| {amp:g} | {float(r['mesh.size']):g} | β0/{core} | {float(r['analysis.knockdown.ds_max']):g} |")
        if r["status"] != "ok" or not r["knockdown"]:
            table.append(f"{head} {r['status']}: {r['reason'][:60]} | | | | | {float(r['elapsed_s']):.0f} |")
            continue
        res = json.loads((Path(args.o) / "points" / r["id"] / "results.json").read_text())
        error = float(r["knockdown"]) / ref - 1
        steps = len(res["knockdown"]["points"]) - 1
        wall_s = float(r["elapsed_s"])
        table.append(f"{head} {float(r['knockdown']):.5f} | {error:+.2e} | {r['knockdown_type']} | "
                     f"{res['mesh']['dofs']} | {steps} | {wall_s:.0f} |")
        for tol in TOLERANCES:
            if abs(error) <= tol and ((amp, tol) not in best or wall_s < best[amp, tol][0]):
                best[amp, tol] = (wall_s, head, error, res["mesh"]["dofs"])
    lines = ["## The near-perfect limit: what 1 % costs", "",
             f"Written by `benchmarks/near_perfect_knockdown.py --amplitudes {args.amplitudes} --sizes {args.sizes} "
             f"--cores {args.cores} --ds-max {args.ds_max} -j {args.j}` on {date.today()} (commit {head_commit()}): "
             f"{len(rows)} FEM runs ({wall:.0f} s wall for the points this invocation ran; a rerun into the same "
             "folder resumes the grid). `scenes/dimpled_knockdown.toml`: γ = {gamma:.4g}, "
             f"λ = {width:g} (β0 = {beta0:.4f} rad); mesh size away from the dimple, element size in its core "
             "(`imperfection.0.mesh_size`) and the path's largest step (`analysis.knockdown.ds_max`) varied; "
             "reference `physics.axisymmetric.imperfect_knockdown` "
             + ", ".join(f"{references[a][0]:.5f} at δ/h = {a:g} ({references[a][1]:.1f} s)" for a in sorted(references))
             + ".", "",
             "| δ/h | mesh | core | ds_max | FEM κ_d | FEM/ref − 1 | type | dofs | steps | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|", *table, "",
             "The cheapest run within each tolerance (δ/h, mesh, core, ds_max; wall time of the run in its "
             "worker, the workers sharing the 2 cores):", ""]
    for tol in TOLERANCES:
        for amp in sorted(references):
            if (amp, tol) in best:
                wall_s, head, error, dofs = best[amp, tol]
                lines.append(f"- {tol:.1%}, δ/h = {amp:g}: `{head.strip('| ').replace(' | ', ', ')}` — {dofs} dofs, "
                             f"{wall_s:.0f} s, error {error:+.1e}")
            else:
                lines.append(f"- {tol:.1%}, δ/h = {amp:g}: no run of this grid")
    lines.append("")
    write_section(Path(args.md), lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
