"""Knockdown curves of the dimpled sphere: the FEM beside the axisymmetric reference.

    .venv/bin/python benchmarks/fem_knockdown.py [-j 2] [--widths 1,1.5,2] [--amplitudes 0.2,0.5,1,2]
                                                  [--set mesh.size=0.2 ...]

Sweeps ``scenes/dimpled_knockdown.toml`` (γ = 10³, ``[analysis.knockdown]``) over the dimple's
width λ and amplitude δ/h with ``fem-shells sweep``, computes the same shells'
``physics.axisymmetric.imperfect_knockdown`` (the same energy on states of revolution, no FEM
code), and writes the section "Knockdown curves: the FEM against the reference" of
docs/imperfections.md: κ_d of both, their relative difference, the type of the FEM's critical
point and each run's wall time.
"""
import argparse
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


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("-j", type=int, default=2)
    parser.add_argument("--widths", default="1,1.5,2")
    parser.add_argument("--amplitudes", default="0.2,0.5,1,2")
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("-o", default=str(ROOT / "results" / "fem_knockdown"))
    parser.add_argument("--md", default=str(ROOT / "docs" / "imperfections.md"))
    args = parser.parse_args()
    rows, wall = run_scene_sweep(SCENE, [f"imperfection.0.width={args.widths}",
                                         f"imperfection.0.amplitude={args.amplitudes}"], args.o, args.j, args.set,
                                 plot="imperfection.0.amplitude,knockdown")
    rows.sort(key=lambda r: (float(r["imperfection.0.width"]), float(r["imperfection.0.amplitude"])))
    scene = load_scene(SCENE, args.set)
    gamma = scene.parameters().gamma
    commit = head_commit()
    lines = ["## Knockdown curves: the FEM against the reference", "",
             f"Written by `benchmarks/fem_knockdown.py --widths {args.widths} --amplitudes {args.amplitudes}"
             + "".join(f" --set {s}" for s in args.set) + f" -j {args.j}` on {date.today()} (commit {commit}): "
             f"{len(rows)} FEM runs in {wall:.0f} s wall. `scenes/dimpled_knockdown.toml`: γ = {gamma:.4g}, "
             f"mesh {scene['mesh']['size']} with the dimple's zone at β0/6; reference "
             "`physics.axisymmetric.imperfect_knockdown` (converged to 4e-6 p_c).", "",
             "| λ | δ/h | FEM κ_d | type | reference κ_d | FEM/ref − 1 | FEM wall (s) | reference (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lam, amp = float(r["imperfection.0.width"]), float(r["imperfection.0.amplitude"])
        t0 = time.perf_counter()
        ref = imperfect_knockdown(gamma, amp, width=lam)
        t_ref = time.perf_counter() - t0
        if r["status"] != "ok" or not r["knockdown"]:
            lines.append(f"| {lam:g} | {amp:g} | {r['status']} | | {ref['p']:.5f} | | | {t_ref:.1f} |")
            continue
        fem = float(r["knockdown"])
        lines.append(f"| {lam:g} | {amp:g} | {fem:.5f} | {r['knockdown_type']} | {ref['p']:.5f} | "
                     f"{fem / ref['p'] - 1:+.2e} | {float(r['elapsed_s']):.0f} | {t_ref:.1f} |")
    lines.append("")
    write_section(Path(args.md), lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
