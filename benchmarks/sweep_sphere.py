"""A phase-diagram sweep that runs today: the stress-free sphere over γ and p/p_c.

    .venv/bin/python benchmarks/sweep_sphere.py [-j 2 | --mpi 2]

Runs ``fem-shells sweep scenes/sphere_sweep.toml`` over γ ∈ {10², 10^2.5, 10³} ×
p/p_c ∈ {0, 0.5, 0.9} (9 scene runs: Newton to p, then the lowest buckling
multiplet from there) locally with ``-j`` workers or under ``mpirun -n``, times it,
and writes docs/sweep_sphere.png (colour = class, label = l of the lowest buckling
level) and the table docs/sweep_sphere.md. Every point is a uniformly squeezed
sphere, so every point must come out ``spherical``; at p = 0 the lowest level's l
must follow l(l+1) ≈ √γ (l = 2-3, 3-4, 4-5 for γ = 100, 316, 1000).
"""
import argparse
import csv
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARY = ["--vary", "shell.fvk=logspace(2,3,3)", "--vary", "analysis.equilibrium.pressure_ratio=0,0.5,0.9"]


def main():
    parser = argparse.ArgumentParser()
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument("-j", type=int, default=2)
    engine.add_argument("--mpi", type=int, default=0)
    parser.add_argument("-o", default=str(ROOT / "results" / "sweep_sphere"))
    args = parser.parse_args()
    out = Path(args.o)
    shutil.rmtree(out, ignore_errors=True)
    cli = [str(ROOT / ".venv" / "bin" / "fem-shells"), "sweep", str(ROOT / "scenes" / "sphere_sweep.toml"),
           *VARY, "-o", str(out), "--plot", "fvk,p_over_pc,buckling_l"]
    if args.mpi:
        env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        cmd, engine = ["mpirun", "-n", str(args.mpi), *cli], f"mpirun -n {args.mpi}, groups of 1 rank"
    else:
        env, cmd, engine = os.environ, [*cli, "-j", str(args.j)], f"-j {args.j} local workers"
    start, load = time.perf_counter(), os.getloadavg()[0]
    subprocess.run(cmd, check=True, env=env, cwd=ROOT)
    wall, load = time.perf_counter() - start, (load + os.getloadavg()[0]) / 2
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    shutil.copy(out / "phase_diagram.png", ROOT / "docs" / "sweep_sphere.png")
    lines = ["# Sweep: the stress-free sphere over γ and p/p_c", "",
             "Written by `benchmarks/sweep_sphere.py` (see docs/sweeps.md). "
             f"{len(rows)} points, {engine}, {os.cpu_count()} cores: {wall:.0f} s wall "
             f"(load average {load:.0f} while it ran: other jobs shared the cores).", "",
             "| γ | p/p_c | V/V₀ | class | asphericity | lowest buckling l | its p/p_c | point time (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (float(r["fvk"]), float(r["p_over_pc"] or 0))):
        lines.append(f"| {float(r['fvk']):.4g} | {float(r['p_over_pc']):.2f} | {float(r['volume_ratio']):.6f} "
                     f"| {r['class']} | {float(r['asphericity']):.2g} | {r['buckling_l']} "
                     f"| {float(r['buckling_p_over_pc']):.4f} | {float(r['elapsed_s']):.0f} |")
    lines += ["", "![phase diagram](sweep_sphere.png)", ""]
    (ROOT / "docs" / "sweep_sphere.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
