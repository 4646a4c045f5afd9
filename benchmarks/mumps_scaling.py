"""MUMPS's numeric factorisation on 1 and 2 ranks, apart from the rest of a Newton iteration,
and what bounds its speedup on this machine.

    .venv/bin/python benchmarks/mumps_scaling.py [--sizes 0.08 0.05] [--rounds 2] [--repeats 3]

For each mesh size, the stress-free sphere's tangent at p_c/2 (P2 × HHJ1, γ = 10³) is
factorised once (symbolic analysis and numeric factorisation), then reassembled (same
nonzero pattern) and refactorised ``--repeats`` times: the numeric factorisation and one
solve, what a Newton iteration pays; the best of the repeats is kept. Both MUMPS LU and LDLᵀ
(ICNTL(13) = 1, the setting PETSc needs for the inertia on several ranks). Per rank: the
flops of the elimination (RINFO(3)) and the rate they ran at. The workers run under
``mpirun -n 1`` and ``-n 2`` alternately, ``--rounds`` times (a shared VM's speed drifts).

The machine probe, before the workers: a 1500² DGEMM six times (compute-bound) and a 200 MB
array copy ten times (memory-bound), each in one process alone and in two at once.

Writes the section "MUMPS on 1 and 2 ranks: the numeric factorisation" of docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
from workers import round_pairs, run_rounds  # noqa: E402
sys.path.insert(0, str(ROOT))

PROBE = """
import time, numpy as np
a = np.random.rand(1500, 1500); b = np.random.rand(1500, 1500)
x = np.random.rand(25_000_000); y = np.empty_like(x)
t = time.perf_counter()
for _ in range(6): a @ b
g = time.perf_counter() - t
t = time.perf_counter()
for _ in range(10): np.copyto(y, x)
m = time.perf_counter() - t
print(6 * 2 * 1500**3 / g / 1e9, 10 * 2 * x.nbytes / m / 1e9)
"""


def probe(processes: int):
    """[(DGEMM Gflop/s, copy GB/s)] of ``processes`` probes started at once, one BLAS thread each."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    runs = [subprocess.Popen([sys.executable, "-c", PROBE], stdout=subprocess.PIPE, text=True, env=env)
            for _ in range(processes)]
    return [tuple(float(v) for v in p.communicate()[0].split()) for p in runs]


def worker(args):
    from mpi4py import MPI
    from petsc4py import PETSc
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.shell import ShellModel, ShellParameters

    comm = MPI.COMM_WORLD
    par = ShellParameters.from_gamma(args.gamma)
    out = []
    for size in args.sizes:
        model = ShellModel(sphere_mesh(1.0, size, 2), par)
        model.pressure.value = 0.5 * par.critical_pressure
        K = model.assemble_jacobian()
        rec = {"size": size, "ranks": comm.size, "dofs": K.getSize()[0]}
        for name, kind, icntl in (("LU", "lu", {}), ("LDLᵀ", "cholesky", {13: 1})):
            ksp = PETSc.KSP().create(comm)
            ksp.setOperators(K)
            ksp.setType("preonly")
            pc = ksp.getPC()
            pc.setType(kind)
            pc.setFactorSolverType("mumps")
            pc.setFactorSetUpSolverType()
            for k, v in icntl.items():
                pc.getFactorMatrix().setMumpsIcntl(k, v)
            b, x = K.createVecs()
            b.set(1.0)
            ksp.solve(b, x)                       # symbolic analysis + the first numeric factorisation
            best, failed = np.inf, []
            for _ in range(args.repeats):
                model.assemble_jacobian(K)        # new values, same pattern: numeric only
                comm.Barrier()
                t = time.perf_counter()
                ksp.solve(b, x)
                dt = comm.allreduce(time.perf_counter() - t, op=MPI.MAX)
                if ksp.getConvergedReason() <= 0:  # a failed refactorisation: recorded, not timed
                    F = pc.getFactorMatrix()
                    failed.append([ksp.getConvergedReason(), F.getMumpsInfog(1), F.getMumpsInfog(2)])
                    continue
                best = min(best, dt)
            F = pc.getFactorMatrix()
            flops = comm.allgather(float(F.getMumpsRinfo(3)))
            rec[name] = {"time": best, "flops_per_rank": flops, "flops_total": float(F.getMumpsRinfog(3)),
                         "failed": failed}
            for o in (ksp, b, x):
                o.destroy()
        K.destroy()
        out.append(rec)
        if comm.rank == 0:
            print(json.dumps(rec), flush=True)
    if comm.rank == 0 and args.json:
        Path(args.json).write_text(json.dumps(out))


def table(results, probes, args, t_total):
    import dolfinx
    from petsc4py import PETSc

    (g1, m1), = probes[1]
    g2 = [g for g, _ in probes[2]]
    m2 = [m for _, m in probes[2]]
    lines = ["## MUMPS on 1 and 2 ranks: the numeric factorisation", "",
             f"`benchmarks/mumps_scaling.py --sizes {' '.join(f'{s:g}' for s in args.sizes)} --rounds "
             f"{args.rounds} --repeats {args.repeats}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{os.cpu_count()} cores, one BLAS thread per rank; dolfinx {dolfinx.__version__}, PETSc "
             f"{'.'.join(map(str, PETSc.Sys.getVersion()))} + MUMPS, OpenMPI; total {t_total:.0f} s). The "
             "stress-free sphere's tangent at p_c/2 (γ = 10³, P2 × HHJ1), reassembled and refactorised "
             f"numerically (the symbolic analysis kept), best of {args.repeats}, with one solve: what a "
             "Newton iteration pays for its factorisation. Rounds alternate 1 and 2 ranks.", "",
             f"Machine probe (one BLAS thread): DGEMM {g1:.1f} Gflop/s alone, "
             f"{' and '.join(f'{g:.1f}' for g in g2)} with two at once; array copy {m1:.1f} GB/s alone, "
             f"{' and '.join(f'{m:.1f}' for m in m2)} GB/s with two at once.", "",
             "| h | dofs | factorisation | 1 rank [s] | 2 ranks [s] | speedup per round | median speedup "
             "| Gflop: 1 rank; per rank on 2 | Gflop/s: 1 rank; per rank on 2 |",
             "|---|---|---|---|---|---|---|---|---|"]
    summary = []
    for s in args.sizes:
        pairs = round_pairs(results, s)
        for name in ("LU", "LDLᵀ"):
            t1 = [a[name]["time"] for a, _ in pairs]
            t2 = [b[name]["time"] for _, b in pairs]
            sp = [x / y for x, y in zip(t1, t2)]
            fl1 = pairs[0][0][name]["flops_per_rank"][0] / 1e9
            fl2 = [f / 1e9 for f in pairs[0][1][name]["flops_per_rank"]]
            rate1 = fl1 / min(t1)
            rate2 = [f / min(t2) for f in fl2]
            lines.append(f"| {s:g} | {pairs[0][0]['dofs']} | {name} | {', '.join(f'{t:.2f}' for t in t1)} "
                         f"| {', '.join(f'{t:.2f}' for t in t2)} | {', '.join(f'{x:.2f}' for x in sp)} "
                         f"| {np.median(sp):.2f}× | {fl1:.1f}; {', '.join(f'{f:.1f}' for f in fl2)} "
                         f"| {rate1:.1f}; {', '.join(f'{r:.1f}' for r in rate2)} |")
            summary.append((s, name, rate1, rate2, fl2))
    failures = [(r["size"], r["ranks"], r["round"], name, f) for r in results for name in ("LU", "LDLᵀ")
                for f in r[name].get("failed", [])]
    runs = len(results) * 2 * args.repeats
    lines += ["", f"Failed refactorisations (KSP reason, MUMPS INFOG(1), INFOG(2)): {len(failures)} of {runs}"
              + (": " + "; ".join(f"h = {s:g}, {n} rank(s), round {k}, {name}: {f}" for s, n, k, name, f in failures)
                 if failures else "") + "."]
    big = [x for x in summary if x[0] == min(args.sizes)]
    lines += ["", "What bounds the speedup. The flops are split evenly between the two ranks ("
              + "; ".join(f"{name}, h = {s:g}: {' / '.join(f'{f:.0f}' for f in fl2)} Gflop"
                          for s, name, _, _, fl2 in big)
              + "), but each rank runs them slower than one rank alone runs all of them ("
              + "; ".join(f"{name}, h = {s:g}: {r1:.1f} Gflop/s alone, {', '.join(f'{r:.1f}' for r in r2)} per rank"
                          for s, name, r1, r2, _ in big)
              + f"). Two processes at once slow the probe's DGEMM from {g1:.1f} to {min(g2):.1f} Gflop/s "
              f"and its copy from {m1:.1f} to {min(m2):.1f} GB/s per process: the ranks share the memory "
              "bandwidth and, on this VM, some of the compute. The rest of the loss is the "
              "factorisation's own parallelism: the fronts near the root of the elimination tree, the "
              "largest, are factorised by a master and a slave rank that wait on each other, and their "
              "contribution blocks are sent between the ranks.", ""]
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.08, 0.05])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--gamma", type=float, default=1e3)
    ap.add_argument("--worker", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    t0 = time.perf_counter()
    probes = {1: probe(1), 2: probe(2)}
    results = run_rounds(__file__, (1, 2), args.rounds,
                         lambda r, k: ["--gamma", str(args.gamma), "--repeats", str(args.repeats),
                                       "--sizes", *map(str, args.sizes)])
    lines = table(results, probes, args, time.perf_counter() - t0)
    print("\n".join(lines))
    write_section(ROOT / "docs" / "benchmarks.md", lines)


if __name__ == "__main__":
    main()
