"""MUMPS LU of the shell tangent on 1 and 2 ranks under its fill-reducing orderings.

    .venv/bin/python benchmarks/mumps_orderings.py [--size 0.08] [--gamma 1e3]

The driver runs the worker under ``mpirun -n 1`` and ``-n 2`` (one after the other, one
BLAS thread per rank) and writes the section "MUMPS orderings on 1 and 2 ranks" of
docs/benchmarks.md.  The worker assembles the tangent K of the stress-free sphere at
p = p_c/2 (P2 × HHJ1) and times, after a warm-up, best of 3, one MUMPS LU factorisation + solve for each
ordering (``-mat_mumps_icntl_7``: 7 = MUMPS's automatic choice, PETSc's default; 5 METIS;
4 PORD; 3 SCOTCH) and for ICNTL(13) = 1 (no ScaLAPACK on the root front).  A solve whose
KSP did not converge is reported as failed, not timed.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
from factorisation import factorisation_time  # noqa: E402
from workers import run_worker  # noqa: E402

VARIANTS = {"automatic (ICNTL(7) = 7, default)": {}, "METIS (ICNTL(7) = 5)": {"mat_mumps_icntl_7": 5},
            "PORD (ICNTL(7) = 4)": {"mat_mumps_icntl_7": 4}, "SCOTCH (ICNTL(7) = 3)": {"mat_mumps_icntl_7": 3},
            "default + ICNTL(13) = 1": {"mat_mumps_icntl_13": 1}}
REPEATS = 3


def worker(size: float, gamma: float, out: str) -> None:
    from mpi4py import MPI

    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.shell import ShellModel, ShellParameters

    comm = MPI.COMM_WORLD
    par = ShellParameters.from_gamma(gamma)
    model = ShellModel(sphere_mesh(1.0, size, 2, comm=comm), par)
    model.pressure.value = 0.5 * par.critical_pressure
    K = model.assemble_jacobian()
    factorisation_time(K)   # a warm-up first (the first one in a process is slower: allocation, page faults)
    rows = [{"variant": name, "ranks": comm.size, "dofs": K.getSize()[0],
             "seconds": factorisation_time(K, "lu", opts, REPEATS)} for name, opts in VARIANTS.items()]
    if comm.rank == 0:
        Path(out).write_text(json.dumps(rows))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=float, default=0.08)
    ap.add_argument("--gamma", type=float, default=1e3)
    ap.add_argument("--worker", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args()
    if args.worker:
        return worker(args.size, args.gamma, args.json)
    results = {r: run_worker(__file__, r, ["--size", str(args.size), "--gamma", str(args.gamma)]) for r in (1, 2)}
    serial_default = results[1][0]["seconds"]

    def cell(s):
        return "failed" if s is None else f"{s:.2f}"

    lines = ["## MUMPS orderings on 1 and 2 ranks", "",
             f"`benchmarks/mumps_orderings.py --size {args.size:g} --gamma {args.gamma:g}` "
             f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, load average "
             f"{os.getloadavg()[0]:.1f} at the end, one BLAS thread per rank). One MUMPS LU factorisation + "
             f"solve of the stress-free sphere's tangent at p_c/2, {results[1][0]['dofs']} dofs, best of "
             f"{REPEATS} after a warm-up factorisation. "
             "Speedup: against the serial default.", "",
             "| ordering | 1 rank [s] | 2 ranks [s] | 2 ranks / its own 1 rank | 2 ranks / serial default |",
             "|---|---|---|---|---|"]
    for one, two in zip(results[1], results[2]):
        s1, s2 = one["seconds"], two["seconds"]
        own = f"{s1 / s2:.2f}×" if s1 and s2 else "–"
        vs = f"{serial_default / s2:.2f}×" if serial_default and s2 else "–"
        lines.append(f"| {one['variant']} | {cell(s1)} | {cell(s2)} | {own} | {vs} |")
    two = [r["seconds"] for r in results[2] if r["seconds"]]
    ones = [r["seconds"] for r in results[1] if r["seconds"]]
    # an ordering counts as better only if its 2-rank gain over the default exceeds the spread of
    # the five serial times (factorisations of the same matrix, which differ by about as much
    # between repeated runs of one setting on this machine)
    spread, gain = max(ones) / min(ones), results[2][0]["seconds"] / min(two) if results[2][0]["seconds"] else 1.0
    verdict = ("no ordering or ScaLAPACK setting beats the 2-rank default by more than the serial settings "
               "differ from each other, so the options stay PETSc's defaults" if gain <= spread else
               f"the fastest 2-rank setting beats the default by {gain:.2f}×, more than the serial spread "
               f"({spread:.2f}×)")
    lines += ["", f"On 2 ranks every ordering takes {min(two):.2f}–{max(two):.2f} s, "
              f"{serial_default / max(two):.2f}–{serial_default / min(two):.2f}× the serial default, and the serial "
              f"times spread over {min(ones):.2f}–{max(ones):.2f} s: {verdict}.", ""]
    write_section(ROOT / "docs" / "benchmarks.md", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
