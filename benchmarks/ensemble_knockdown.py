"""Ensembles of randomly dented shells: the knockdown's distribution and its fits.

    .venv/bin/python benchmarks/ensemble_knockdown.py [-n 64] [-j 2] [--set KEY=VALUE ...]

Runs ``fem-shells sweep scenes/random_imperfections.toml --vary imperfection.0.seed=0,…,N−1``
(each shell its own seeded draw of dimple sites and lognormal depths, its knockdown
p_max/p_c from ``[analysis.knockdown]``), fits the three-parameter Weibull, lognormal and
normal laws (``fem_shells.analyses.statistics.fit_knockdowns``: maximum likelihood, KS distance
and AIC), plots the histogram with the fitted densities into docs/ensemble_knockdown.png and
writes the section "Ensembles" of docs/imperfections.md (the sample's statistics, the fits,
the perfect sphere's exact first bifurcation beside them, wall times).
"""
import argparse
import sys
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from docs_section import head_commit, write_section  # noqa: E402
from scene_sweep import run_scene_sweep  # noqa: E402

from fem_shells.analyses.statistics import FAMILIES, fit_knockdowns  # noqa: E402
from fem_shells.physics.theory import uniform_bifurcation_levels  # noqa: E402
from fem_shells.scene import load_scene  # noqa: E402

SCENE = ROOT / "scenes" / "random_imperfections.toml"


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("-n", type=int, default=64)
    parser.add_argument("-j", type=int, default=2)
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("-o", default=str(ROOT / "results" / "ensemble_knockdown"))
    parser.add_argument("--md", default=str(ROOT / "docs" / "imperfections.md"))
    parser.add_argument("--png", default=str(ROOT / "docs" / "ensemble_knockdown.png"))
    args = parser.parse_args()
    seeds = ",".join(str(i) for i in range(args.n))
    rows, wall = run_scene_sweep(SCENE, [f"imperfection.0.seed={seeds}"], args.o, args.j, args.set,
                                 plot="imperfection.0.seed,knockdown")
    ok = [r for r in rows if r["status"] == "ok" and r["knockdown"]]
    kd = np.array([float(r["knockdown"]) for r in ok])
    scene = load_scene(SCENE, args.set)
    par = scene.parameters()
    (p_star, l_star, _), = uniform_bifurcation_levels(par.young, par.poisson, par.bending, par.radius)
    fits = fit_knockdowns(kd)
    commit = head_commit()
    imp = scene["imperfection"][0]
    lines = ["## Ensembles", "",
             f"Written by `benchmarks/ensemble_knockdown.py -n {args.n} -j {args.j}"
             + "".join(f" --set {s}" for s in args.set) + f"` on {date.today()} (commit {commit}): "
             f"{len(rows)} shells in {wall:.0f} s wall, {len(ok)} with a knockdown. Each is "
             f"`scenes/random_imperfections.toml` with its own seed: γ = {par.gamma:.4g}, {imp['count']} "
             f"Gaussian dimples of width λ = {imp['width']:g} at random sites, depths lognormal with median "
             f"δ/h = {imp['amplitude']:g} and σ = {imp['sigma']:g}, mesh {scene['mesh']['size']}. The perfect "
             f"sphere's exact first bifurcation is p*/p_c = {p_star / par.critical_pressure:.5f} (l = {l_star}): every "
             f"dented shell must buckle below it (largest κ_d here {kd.max():.5f}).", "",
             f"Sample: mean {kd.mean():.5f}, standard deviation {kd.std(ddof=1):.5f}, min {kd.min():.5f}, "
             f"median {np.median(kd):.5f}; critical points: "
             + ", ".join(f"{sum(r['knockdown_type'] == t for r in ok)} {t}" for t in ("fold", "bifurcation")) + ".",
             "", "| law | parameters | KS D | KS p (biased high) | AIC |", "|---|---|---|---|---|"]
    for f in fits:
        params = ", ".join(f"{k} = {v:.4g}" for k, v in f["params"].items())
        lines.append(f"| {f['family']} | {params} | {f['ks']:.4f} | {f['p_value']:.3f} | {f['aic']:.2f} |")
    best, second = sorted(fits, key=lambda f: f["aic"])[:2]
    rejected = [f["family"] for f in fits if f["p_value"] < 0.05]
    times = [float(r["elapsed_s"]) for r in ok]
    lines += ["", f"The lowest AIC is the {best['family']} law's, {second['aic'] - best['aic']:.1f} below the "
              f"{second['family']}'s; the KS test at 5 % rejects "
              + (", ".join(rejected) if rejected else "none of the three") + f" on {len(kd)} shells "
              "(its p-values are biased high: the parameters are fitted to the same sample).",
              "", f"Per shell: {np.mean(times):.0f} s mean, {max(times):.0f} s max ({args.j} worker(s) on the "
              "2-core machine).", "", "![knockdown histogram and fits](ensemble_knockdown.png)", ""]
    write_section(Path(args.md), lines)
    _plot(kd, fits, p_star / par.critical_pressure, Path(args.png))
    print("\n".join(lines))


def _plot(kd, fits, onset, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(kd, bins=max(5, len(kd) // 6), density=True, alpha=0.4, color="grey", label=f"{len(kd)} shells")
    x = np.linspace(kd.min() - 0.05, min(kd.max() + 0.05, 1.0), 400)
    for f in fits:
        dist = FAMILIES[f["family"]][0]
        ax.plot(x, dist.pdf(x, *f["params"].values()), label=f"{f['family']} (AIC {f['aic']:.1f})")
    ax.axvline(onset, color="k", ls="--", lw=1, label="perfect sphere p*/p_c")
    ax.set_xlabel("knockdown p_max/p_c")
    ax.set_ylabel("density")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main()
