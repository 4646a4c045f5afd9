"""The stability landscape against the pressure: F(d), F_max and the energy barrier.

    .venv/bin/python benchmarks/probe_landscape.py [-j 2] [--ratios 0.3,0.4,0.5,0.55] [--set KEY=VALUE ...]

Sweeps ``scenes/probe_landscape.toml`` (a dented sphere probed at its dent, ``[analysis.probe]``)
over p0/p_c with ``fem-shells sweep``, and writes the section "The landscape against the
pressure" of docs/imperfections.md (per pressure: the initial stiffness, F_max and its d, where
the path ended, d*, the barrier ΔE and its trapezoid check, the mountain pass's negative count,
wall time) and docs/probe_landscape.png (F(d) at each pressure; F_max and ΔE against p0/p_c,
with the shell's knockdown from physics.axisymmetric.imperfect_knockdown, where both vanish).
"""
import argparse
import json
import sys
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from docs_section import head_commit, write_section  # noqa: E402
from scene_sweep import run_scene_sweep  # noqa: E402

from fem_shells.physics.axisymmetric import imperfect_knockdown  # noqa: E402
from fem_shells.scene import load_scene  # noqa: E402

SCENE = ROOT / "scenes" / "probe_landscape.toml"


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("-j", type=int, default=2)
    parser.add_argument("--ratios", default="0.3,0.4,0.5,0.55")
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("-o", default=str(ROOT / "results" / "probe_landscape"))
    parser.add_argument("--md", default=str(ROOT / "docs" / "imperfections.md"))
    parser.add_argument("--png", default=str(ROOT / "docs" / "probe_landscape.png"))
    args = parser.parse_args()
    rows, wall = run_scene_sweep(SCENE, [f"analysis.probe.pressure_ratio={args.ratios}"], args.o, args.j, args.set,
                                 plot="analysis.probe.pressure_ratio,probe_force_max")
    rows.sort(key=lambda r: float(r["analysis.probe.pressure_ratio"]))
    scene = load_scene(SCENE, args.set)
    imp = scene["imperfection"][0]
    ref = imperfect_knockdown(scene.parameters().gamma, imp["amplitude"], width=imp["width"])
    commit = head_commit()
    lines = ["## The landscape against the pressure", "",
             f"Written by `benchmarks/probe_landscape.py --ratios {args.ratios}"
             + "".join(f" --set {s}" for s in args.set) + f" -j {args.j}` on {date.today()} (commit {commit}): "
             f"{len(rows)} runs in {wall:.0f} s wall. `scenes/probe_landscape.toml`: γ = "
             f"{scene.parameters().gamma:.4g}, a dimple δ/h = {imp['amplitude']:g}, λ = {imp['width']:g} probed at its "
             f"centre; its knockdown (the axisymmetric reference) is {ref['p']:.5f} p_c, where F_max and ΔE vanish.",
             "", "| p0/p_c | stiffness | F_max | d at F_max | end | d* | ΔE | ΔE trapezoid | negative at d* | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    curves = []
    for r in rows:
        ratio = float(r["analysis.probe.pressure_ratio"])
        res = json.loads((Path(args.o) / "points" / r["id"] / "results.json").read_text()).get("probe")
        if r["status"] != "ok" or not res:
            lines.append(f"| {ratio:g} | {r['status']}: {r['reason'][:80]} | | | | | | | | |")
            continue
        curves.append((ratio, res))
        end = res["stop"]
        at = res.get("displacement_fold", {})
        d_star = res.get("displacement_at_zero", at.get("displacement", float("nan")))
        barrier = res.get("barrier", at.get("barrier", float("nan")))
        lines.append(f"| {ratio:g} | {res['stiffness']:.5g} | {res['force_max']:.5g} | {res['displacement_at_max']:.4g} | "
                     f"{end} | {d_star:.4g} | {barrier:.5g} | {res.get('barrier_trapezoid', float('nan')):.5g} | "
                     f"{res.get('negative_at_zero', '')} | {float(r['elapsed_s']):.0f} |")
    lines += ["", "![F(d) at each pressure; F_max and the barrier against p0/p_c](probe_landscape.png)", ""]
    write_section(Path(args.md), lines)
    _plot(curves, ref["p"], Path(args.png))
    print("\n".join(lines))


def _plot(curves, knockdown, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    for ratio, res in curves:
        pts = res["points"]
        a.plot([p["displacement"] for p in pts], [p["force"] for p in pts], ".-", label=f"p0 = {ratio:g} p_c")
    a.axhline(0, color="k", lw=0.5)
    a.set_xlabel("probe displacement d")
    a.set_ylabel("probe force F")
    a.legend(fontsize=8)
    ratios = [c[0] for c in curves]
    b.plot(ratios, [c[1]["force_max"] for c in curves], "o-", label="F_max")
    b.plot(ratios, [c[1].get("barrier", float("nan")) for c in curves], "s-", label="barrier ΔE")
    b.axvline(knockdown, color="k", ls="--", lw=1, label="knockdown")
    b.set_xlabel("p0/p_c")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main()
