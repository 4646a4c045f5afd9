"""Knockdown from topology: p_max/p_c of the Platonic crystalline shells against γ.

    .venv/bin/python benchmarks/platonic_knockdown.py [-j 2] [--fvk 2,4,5] [--ratios 5,10]

Sweeps ``scenes/platonic_knockdown.toml`` (``[analysis.knockdown]`` after the rest-metric
ramp) over γ = logspace(a, b, n), the icosahedral, octahedral and tetrahedral layouts and two
values of R/a (the core a = R/ratio, mesh "auto" with core elements a/2), and writes the
section "Knockdown from topology" of docs/imperfections.md: κ_d = p_max/p_c with its type
and l, the stress-free sphere's exact onset (theory.uniform_bifurcation_levels: the first
bifurcation of the uniform branch) beside it, the exponent α of a fit κ_d ∝ γ^α per layout
and ratio, and the wall times.
"""
import argparse
import math
import shutil
import sys
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from docs_section import head_commit, write_section  # noqa: E402
from scene_sweep import run_scene_sweep  # noqa: E402

from fem_shells.physics.theory import uniform_bifurcation_levels  # noqa: E402

LAYOUTS = ("icosahedral", "octahedral", "tetrahedral")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("-j", type=int, default=2)
    parser.add_argument("--fvk", default="2,4,5", help="logspace(a, b, n) of γ")
    parser.add_argument("--ratios", default="5,10", help="values of R/a")
    parser.add_argument("-o", default=str(ROOT / "results" / "platonic_knockdown"))
    parser.add_argument("--md", default=str(ROOT / "docs" / "imperfections.md"))
    args = parser.parse_args()
    out = Path(args.o)
    ratios = [float(r) for r in args.ratios.split(",")]
    cores = ",".join(repr(1.0 / r) for r in ratios)
    rows, wall = run_scene_sweep(ROOT / "scenes" / "platonic_knockdown.toml",
                                 [f"shell.fvk=logspace({args.fvk})", f"defects.layout={','.join(LAYOUTS)}",
                                  f"defects.core={cores}"], out, args.j, plot="fvk,knockdown")
    commit = head_commit()
    gammas = sorted({float(r["fvk"]) for r in rows})
    sphere = {g: uniform_bifurcation_levels(1e4, 1 / 3, 1e4 / g)[0] for g in gammas}
    pc = {g: 4 * math.sqrt(1e4 * 1e4 / g) for g in gammas}
    lines = ["## Knockdown from topology", "",
             f"Written by `benchmarks/platonic_knockdown.py --fvk {args.fvk} --ratios {args.ratios}` on {date.today()} "
             f"(commit {commit}), `-j {args.j}`: {len(rows)} runs in {wall:.0f} s wall. The crystalline shell of "
             "`scenes/platonic_knockdown.toml` (flat rest metric with the layout's cone points, the sphere's rest "
             "curvature, Y = 10⁴, R = 1, ν = 1/3, mesh \"auto\", core elements a/2) loaded by a growing "
             "pressure from its ramped rest state: κ_d = p_max/p_c of the first critical point, its type and "
             "l; beside it the stress-free sphere's exact first bifurcation p*/p_c (l) of the same energy.", "",
             "| γ | sphere p*/p_c (l) | " + " | ".join(f"{lay[:4]}. R/a = {r:g}" for lay in LAYOUTS for r in ratios) + " |",
             "|---|---|" + "---|" * (len(LAYOUTS) * len(ratios))]
    table = {}
    for r in rows:
        key = (float(r["fvk"]), r["defects.layout"], round(1.0 / float(r["defects.core"]), 6))
        table[key] = r
    for g in gammas:
        p_star, l_star, _ = sphere[g]
        cells = []
        for lay in LAYOUTS:
            for ratio in ratios:
                r = table.get((g, lay, round(ratio, 6)))
                if r is None or r["status"] != "ok" or not r["knockdown"]:
                    cells.append(f"{r['status'] if r else 'missing'}")
                else:
                    cells.append(f"{float(r['knockdown']):.4f} {r['knockdown_type'][:4]}. l = {r['knockdown_l']} "
                                 f"({float(r['elapsed_s']):.0f} s)")
        lines.append(f"| {g:.4g} | {p_star / pc[g]:.4f} ({l_star}) | " + " | ".join(cells) + " |")
    lines += ["", "Power-law fits κ_d ∝ γ^α over the γ of the table (least squares in log–log), and the largest "
              "relative misfit of the fit:", "", "| layout | R/a | α | largest misfit |", "|---|---|---|---|"]
    for lay in LAYOUTS:
        for ratio in ratios:
            pts = [(g, float(table[(g, lay, round(ratio, 6))]["knockdown"])) for g in gammas
                   if (g, lay, round(ratio, 6)) in table and table[(g, lay, round(ratio, 6))]["knockdown"]]
            if len(pts) < 3:
                continue
            x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            alpha, c = np.polyfit(x, y, 1)
            misfit = np.max(np.abs(np.exp(c + alpha * x) / np.exp(y) - 1))
            lines.append(f"| {lay} | {ratio:g} | {alpha:.3f} | {misfit:.1%} |")
    write_section(Path(args.md), lines)
    shutil.copy(out / "phase_diagram.png", ROOT / "docs" / "platonic_knockdown.png")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
