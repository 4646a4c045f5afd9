"""Where a Newton iteration and a continuation step spend their time, on 1, 2, … MPI ranks.

    .venv/bin/python benchmarks/newton_iteration.py [--sizes 0.15 0.08] [--ranks 1 2] [--gamma 1e3] [--rounds 1]
    .venv/bin/python benchmarks/newton_iteration.py --sizes 0.05 0.03 --ranks 1 2 4 8 16   # strong scaling

The driver runs the worker under ``mpirun -n r`` for each r of ``--ranks`` (one after
the other, in this run; ``--rounds`` times, alternating, since the speed of a shared VM
drifts between minutes: each round's 2-rank run is compared with its own 1-rank run) and writes the section "Newton iteration, continuation step,
MPI" of docs/benchmarks.md.  The worker, for each mesh size (stress-free sphere, P2
geometry, P2 × HHJ1, quadrature 4):

* Newton (pressure control) from the equilibrium at 0.4 p_c to 0.5 p_c, every call
  timed: Jacobian assembly, residual assembly (with the line search's), dV assembly,
  the MUMPS LU factorisation + solve; the rest of the iteration is Python overhead
  (norms, copies, the convergence test); then the same solve again with MUMPS LDLᵀ
  (``-pc_type cholesky``) as its linear solver, its wall time only;
* memory: MUMPS INFOG(22) (MB used by the factorisation, all ranks) and the peak RSS
  of every rank, per dof;
* pseudo-arclength continuation (``ArcLengthContinuation``, the path tracer's
  solver) from 0.5 p_c: start + 3 steps, wall per step and factorisations per step
  (refactorisations of the bordering and the separate LDLᵀ of the inertia), with an LU
  bordering (Newton corrector, and the chord corrector ``snes_lag_jacobian -2``; PETSc:
  build once, then never again; after the first solve the factor of the last point's
  tangent serves every corrector iteration) and with the default LDLᵀ bordering, whose
  factor gives the inertia too;
* CPU time (process time, the maximum over ranks) next to every wall time: on a machine
  shared with other jobs the wall-clock speedup of 2 ranks measures the scheduler, the
  CPU-time ratio what the ranks had to do (OpenMPI busy-waits, so waiting counts as CPU:
  the CPU ratio is a lower bound of the speedup an idle 2-core machine would give);
* serial only: Jacobian assembly time at quadrature degrees 2, 4, 6.

The section ends with the strong-scaling table of the Newton solve: per size and rank count,
dofs per rank, time per Newton iteration, per LU factorisation (with its solve) and per
Jacobian assembly, speedup over 1 rank and parallel efficiency.  Two cores settle no speedup
claim (docs/benchmarks.md); ``--ranks 1 2 4 8 16`` on a larger machine gives the table with
one command.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
from workers import round_pairs, run_rounds  # noqa: E402
sys.path.insert(0, str(ROOT))


class Timer:
    """Accumulates wall time and call counts of wrapped callables."""

    def __init__(self):
        self.t, self.n = {}, {}

    def wrap(self, name, fn):
        def inner(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.t[name] = self.t.get(name, 0.0) + time.perf_counter() - t
                self.n[name] = self.n.get(name, 0) + 1
        return inner


def worker(args):
    from mpi4py import MPI
    from fem_shells.analyses.path import ShellPathProblem
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.shell import ShellModel, ShellParameters
    from fem_shells.solvers.continuation import ArcLengthContinuation
    from fem_shells.solvers.errors import SolverError
    from fem_shells.solvers.newton import NewtonSolver, solve_equilibrium
    from fem_shells import compat

    comm = MPI.COMM_WORLD
    par = ShellParameters.from_gamma(args.gamma)
    pc = par.critical_pressure
    out = []
    for size in args.sizes:
        rec = {"size": size, "ranks": comm.size}
        t = time.perf_counter()
        mesh = sphere_mesh(1.0, size, 2)
        model = ShellModel(mesh, par)
        rec["setup"] = comm.allreduce(time.perf_counter() - t, op=MPI.MAX)
        rec["dofs"] = model.space.dofmap.index_map.size_global * model.space.dofmap.index_map_bs
        try:
            solve_equilibrium(model, pressure=0.4 * pc, steps=2)
        except SolverError as e:   # reported in the section; the other sizes still run
            rec["failed"] = str(e)
            out.append(rec)
            if comm.rank == 0:
                print(json.dumps(rec), flush=True)
            continue
        x0 = compat.petsc_vec(model.state).copy()

        # -- one instrumented Newton solve ----------------------------------
        tm = Timer()
        orig = {k: getattr(model, k) for k in ("assemble_jacobian", "assemble_residual", "assemble_dvolume")}
        for k, fn in orig.items():
            setattr(model, k, tm.wrap(k, fn))
        ns = NewtonSolver(model)
        ns.lin.solve = tm.wrap("factor_solve", ns.lin.solve)
        tm.t.clear()
        tm.n.clear()
        comm.Barrier()
        t, c = time.perf_counter(), time.process_time()
        its, _ = ns.solve(pressure=0.5 * pc)
        total = time.perf_counter() - t
        cpu = comm.allreduce(time.process_time() - c, op=MPI.MAX)
        F = ns.lin.ksp.getPC().getFactorMatrix()
        rec["newton"] = {"iterations": its, "total": total, "cpu_max_rank": cpu, **{f"t_{k}": v for k, v in tm.t.items()},
                         **{f"n_{k}": v for k, v in tm.n.items()}}
        rec["mumps_mb_total"] = int(F.getMumpsInfog(22))
        rec["mumps_mb_max_rank"] = int(F.getMumpsInfog(21))
        rec["factor_entries"] = int(F.getMumpsInfog(29))
        ns.destroy()
        for k, fn in orig.items():
            setattr(model, k, fn)
        # the times as seen by rank 0 are what the run waits for; take the max over ranks
        for k, v in list(rec["newton"].items()):
            if k.startswith("t_") or k == "total":
                rec["newton"][k] = comm.allreduce(v, op=MPI.MAX)

        x1 = compat.petsc_vec(model.state).copy()

        # -- the same Newton solve with MUMPS LDLᵀ (-pc_type cholesky) as its linear solver --
        x0.copy(compat.petsc_vec(model.state))
        model.state.x.scatter_forward()
        model.pressure.value = 0.4 * pc
        ns = NewtonSolver(model, {"pc_type": "cholesky"})
        comm.Barrier()
        t = time.perf_counter()
        its_ldlt, _ = ns.solve(pressure=0.5 * pc)
        rec["newton_ldlt"] = {"iterations": its_ldlt, "total": comm.allreduce(time.perf_counter() - t, op=MPI.MAX)}
        ns.destroy()

        # -- continuation steps ------------------------------------------------
        rec["path"] = {}
        variants = {} if size not in args.path_sizes else None
        variants = {"Newton": {"pc_type": "lu"}, "chord (lag -2)": {"snes_lag_jacobian": "-2", "pc_type": "lu"},
                    "Newton, LDLᵀ bordering": {}} if variants is None else variants
        for name, opts in variants.items():
            x1.copy(compat.petsc_vec(model.state))
            model.state.x.scatter_forward()
            model.pressure.value = 0.5 * pc
            prefix = f"bench_path_{abs(hash(name)) % 10**6}_"
            cont = ArcLengthContinuation(ShellPathProblem(model), pressure_scale=pc, ds=0.05, ds_max=0.05,
                                         ds_min=1e-4, petsc_options=opts, prefix=prefix)
            ct = Timer()
            fac, inert = cont._factor, cont._ldlt_inertia

            def counted_factor(fac=fac, cont=cont):
                if cont._J_fresh:
                    ct.n["lu"] = ct.n.get("lu", 0) + 1
                return fac()

            def counted_inertia(inert=inert, cont=cont):   # a separate LDLᵀ only when the bordering is LU
                if cont.lin.inertia() is None:
                    ct.n["ldlt"] = ct.n.get("ldlt", 0) + 1
                return inert()
            cont._factor = counted_factor
            cont._ldlt_inertia = counted_inertia
            cont.start(direction=+1.0)
            ct.n.clear()
            steps, its_list = 2, []
            comm.Barrier()
            t, c = time.perf_counter(), time.process_time()
            try:
                for _ in range(steps):
                    pt = cont.step()
                    its_list.append(pt.newton_iterations)
                ok = True
            except Exception as e:   # noqa: BLE001  (a failed variant is reported, not fatal)
                ok = str(e)[:120]
            dt = comm.allreduce(time.perf_counter() - t, op=MPI.MAX)
            dc = comm.allreduce(time.process_time() - c, op=MPI.MAX)
            n = max(len(its_list), 1)
            rec["path"][name] = {"ok": ok, "steps": len(its_list), "wall_per_step": dt / n, "cpu_per_step": dc / n,
                                 "iterations": its_list, "lu_per_step": ct.n.get("lu", 0) / n,
                                 "ldlt_per_step": ct.n.get("ldlt", 0) / n,
                                 "p_end": float(model.pressure.value) / pc}
            cont.destroy()
        x0.destroy()
        x1.destroy()

        # -- assembly vs quadrature degree (serial) ------------------------------
        if comm.size == 1 and args.quadrature:
            rec["quadrature"] = {}
            for q in (2, 4, 6):
                mq = ShellModel(mesh, par, quadrature_degree=q)
                A = mq.assemble_jacobian()
                best = np.inf
                for _ in range(3):
                    t = time.perf_counter()
                    mq.assemble_jacobian(A)
                    best = min(best, time.perf_counter() - t)
                rec["quadrature"][q] = best
                A.destroy()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # MB (Linux: kB)
        rec["rss_mb_total"] = comm.allreduce(rss, op=MPI.SUM)
        out.append(rec)
        if comm.rank == 0:
            print(json.dumps(rec), flush=True)
    if comm.rank == 0 and args.json:
        Path(args.json).write_text(json.dumps(out))


def table(results, args, t_total, versions):
    lines = ["## Newton iteration, continuation step, MPI", "",
             f"`benchmarks/newton_iteration.py --sizes {' '.join(f'{s:g}' for s in args.sizes)} --ranks "
             f"{' '.join(map(str, args.ranks))} --path-sizes {' '.join(f'{s:g}' for s in args.path_sizes)} "
             f"--gamma {args.gamma:g}" + (f" --rounds {args.rounds}" if args.rounds > 1 else "") + f"` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{platform.node()} {platform.machine()}, {os.cpu_count()} cores, load average {versions['load']}, "
             "one BLAS thread per rank (OPENBLAS_NUM_THREADS = OMP_NUM_THREADS = 1, so 1 rank is 1 core); "
             "compare ratios within one run; "
             f"{versions['stack']}" + ("" if args.from_json else f"; total {t_total:.0f} s") + f"). Stress-free sphere γ = {args.gamma:g}, P2 geometry, "
             "P2 × HHJ1, quadrature 4, MUMPS LU. Newton: pressure control 0.4 → 0.5 p_c from an equilibrium; "
             "times are the maximum over ranks; share = fraction of the Newton solve's wall time."
             + (" The workers ran by hand (`--worker --json`, the 1- and 2-rank runs partly at the same time) "
                "and this section was rendered with `--from-json`." if args.from_json else ""), "",
             "| h | ranks | round | dofs | iterations | per iteration [s] | J assembly | residual assembly (calls) | "
             "dV assembly | LU factor + solve | Python overhead | assembly + overhead share | CPU per iteration [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    def per_iteration(r, key="total", solve="newton"):
        """Seconds per Newton iteration of record r's ``solve`` ("newton": LU, "newton_ldlt")."""
        return r[solve][key] / max(r[solve]["iterations"], 1)

    failed = [r for r in results if "failed" in r]
    results = sorted((r for r in results if "failed" not in r), key=lambda r: (-r["size"], r["ranks"], r.get("round", 1)))
    for r in results:
        nw = r["newton"]
        tot = nw["total"]
        tj, tr, tv, tf = (nw.get(k, 0.0) for k in ("t_assemble_jacobian", "t_assemble_residual",
                                                     "t_assemble_dvolume", "t_factor_solve"))
        over = tot - tj - tr - tv - tf
        its = max(nw["iterations"], 1)
        lines.append(f"| {r['size']:g} | {r['ranks']} | {r.get('round', 1)} | {r['dofs']} | {nw['iterations']} | {tot / its:.2f} | "
                     f"{tj / tot:.1%} | {tr / tot:.1%} ({nw.get('n_assemble_residual', 0)}) | {tv / tot:.1%} | "
                     f"{tf / tot:.1%} | {over / tot:.1%} | {(tot - tf) / tot:.1%} | {nw['cpu_max_rank'] / its:.2f} |")
    ldlt = [r for r in results if "newton_ldlt" in r]
    if ldlt:
        lines += ["", "The same Newton solve with MUMPS LDLᵀ as its linear solver (`-pc_type cholesky`), from the same "
                  "state, right after the LU one:", "",
                  "| h | ranks | round | dofs | iterations | per iteration [s] | LDLᵀ / LU per iteration |", "|---|---|---|---|---|---|---|"]
        for r in ldlt:
            per = per_iteration(r, solve="newton_ldlt")
            lines.append(f"| {r['size']:g} | {r['ranks']} | {r.get('round', 1)} | {r['dofs']} | "
                         f"{r['newton_ldlt']['iterations']} | {per:.2f} | {per / per_iteration(r):.2f} |")
    lines += ["", "Continuation (pseudo-arclength, pressure control, from 0.5 p_c, Δs = 0.05, 2 steps): wall per "
              "step, corrector iterations, factorisations per step (of the bordering, LU or LDLᵀ as named; the "
              "separate LDLᵀ of the inertia at each accepted point, needed only with an LU bordering).", "",
              "| h | ranks | round | corrector | wall per step [s] | CPU per step [s] | iterations per step | bordering "
              "factorisations per step | separate LDLᵀ per step | p/p_c after the steps | status |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        for name, v in r["path"].items():
            lines.append(f"| {r['size']:g} | {r['ranks']} | {r.get('round', 1)} | {name} | {v['wall_per_step']:.2f} | {v['cpu_per_step']:.2f} | "
                         f"{', '.join(map(str, v['iterations']))} | {v['lu_per_step']:.2f} | "
                         f"{v['ldlt_per_step']:.2f} | {v['p_end']:.4f} | "
                         f"{'ok' if v['ok'] is True else v['ok']} |")
    path_sizes = ", ".join(f"{s:g}" for s in args.path_sizes)
    lines += ["", "Memory (MUMPS INFOG(22): MB used by the Newton solve's LU factorisation summed over ranks; "
              "RSS: peak resident memory summed over ranks, of the whole worker process, including the "
              f"Python stack, the mesh generation and, at the path sizes (h = {path_sizes}), the three "
              "continuation variants run after the Newton solve).", "", "| h | ranks | dofs | factor entries | MUMPS MB | MUMPS kB/dof | RSS MB | RSS kB/dof |",
              "|---|---|---|---|---|---|---|---|"]
    for r in (r for r in results if r.get("round", 1) == 1):
        lines.append(f"| {r['size']:g} | {r['ranks']} | {r['dofs']} | {r['factor_entries']} | {r['mumps_mb_total']} | "
                     f"{1024 * r['mumps_mb_total'] / r['dofs']:.1f} | {r['rss_mb_total']:.0f} | "
                     f"{1024 * r['rss_mb_total'] / r['dofs']:.1f} |")
    # speedups: same size and round, ranks 2 vs 1; per round, then the median over the rounds
    sp = []
    for s in args.sizes:
        pairs = round_pairs(results, s)
        if not pairs:
            continue
        measures = {"Newton iteration": [per_iteration(a, "total") / per_iteration(b, "total") for a, b in pairs],
                    "its CPU": [per_iteration(a, "cpu_max_rank") / per_iteration(b, "cpu_max_rank") for a, b in pairs],
                    "its LU factor + solve": [a["newton"]["t_factor_solve"] / b["newton"]["t_factor_solve"]
                                              for a, b in pairs],
                    "its J assembly": [a["newton"]["t_assemble_jacobian"] / b["newton"]["t_assemble_jacobian"]
                                       for a, b in pairs]}
        if all("newton_ldlt" in a and "newton_ldlt" in b for a, b in pairs):
            measures["Newton iteration with LDLᵀ"] = [per_iteration(a, solve="newton_ldlt") / per_iteration(b, solve="newton_ldlt")
                                                     for a, b in pairs]
        for name in ("Newton", "Newton, LDLᵀ bordering"):
            if all(name in a["path"] and name in b["path"] for a, b in pairs):
                label = "continuation step (LU bordering)" if name == "Newton" else \
                    "continuation step (LDLᵀ bordering, the default)"
                measures[label] = [a["path"][name]["wall_per_step"] / b["path"][name]["wall_per_step"]
                                   for a, b in pairs]
        parts = []
        for name, v in measures.items():
            rng = f" (rounds: {', '.join(f'{x:.2f}' for x in v)})" if len(v) > 1 else ""
            parts.append(f"{name} {np.median(v):.2f}×{rng}")
        sp.append(f"h = {s:g} ({pairs[0][0]['dofs']} dofs): " + ", ".join(parts))
    if sp:
        lines += ["", "Speedup 2 ranks / 1 rank, wall time, the median over the rounds: " + "; ".join(sp) + "."]
    lines += strong_scaling(results, args.sizes)
    for r in failed:
        lines += ["", f"Failed (not in the tables): h = {r['size']:g}, {r['ranks']} rank(s), round {r.get('round', 1)}, "
                  f"{r['dofs']} dofs, the equilibrium at 0.4 p_c: {r['failed']}"]
    qs = [r for r in results if "quadrature" in r]
    if qs:
        lines += ["", "Jacobian assembly time against the quadrature degree (serial, best of 3): " + "; ".join(
            f"h = {r['size']:g}: " + ", ".join(f"q = {q}: {t:.2f} s" for q, t in r["quadrature"].items())
            for r in qs) + "."]
    # memory extrapolation from the serial runs: MUMPS MB ∝ dofs^a
    ser = sorted((r for r in results if r["ranks"] == 1), key=lambda r: r["dofs"])
    if len(ser) >= 2:
        n0, n1 = ser[0]["dofs"], ser[-1]["dofs"]
        m0, m1 = ser[0]["mumps_mb_total"], ser[-1]["mumps_mb_total"]
        r0, r1 = ser[0]["rss_mb_total"], ser[-1]["rss_mb_total"]
        a = np.log(m1 / m0) / np.log(n1 / n0)
        base = r0 - m0 * (r1 - r0) / max(m1 - m0, 1e-9) if m1 > m0 else 0.0
        # RSS = base + c·MUMPS, MUMPS = m1 (n/n1)^a: the n where RSS = 24 GB
        c = (r1 - r0) / max(m1 - m0, 1e-9)
        target = 24 * 1024.0
        n_max = n1 * ((target - base) / (c * m1)) ** (1.0 / a) if c > 0 else float("nan")
        lines += ["", f"Memory growth (serial, {n0} → {n1} dofs): MUMPS MB ∝ dofs^{a:.2f}; peak RSS = "
                  f"{base:.0f} MB + {c:.2f} × MUMPS MB. Extrapolated, 24 GB of RSS is reached at ≈ {n_max:.2g} dofs"
                  + (" for a worker that traces a path (every serial size here ran the continuation too)."
                     if all(r["size"] in args.path_sizes for r in ser) else
                     " (a mix of workers with and without the continuation: a rough figure).")]
    return lines


def strong_scaling(results, sizes) -> list[str]:
    """The strong-scaling table of the Newton solve: per mesh size and rank count, dofs per rank,
    wall time per Newton iteration, per LU factorisation (+ its solve; one per iteration) and per
    Jacobian assembly (medians over the rounds), and the speedup over 1 rank with its parallel
    efficiency (speedup / ranks; per round against that round's 1-rank run, the median)."""
    lines = ["", "Strong scaling of the Newton solve (`--ranks 1 2 4 8 16` on a larger machine; medians over "
             "the rounds):", "",
             "| h | dofs | ranks | dofs per rank | per iteration [s] | LU factor + solve [s] | J assembly [s] | "
             "speedup | efficiency |", "|---|---|---|---|---|---|---|---|---|"]
    for s in sizes:
        for n in sorted({r["ranks"] for r in results if r["size"] == s}):
            rows = [r for r in results if r["size"] == s and r["ranks"] == n]
            its = [max(r["newton"]["iterations"], 1) for r in rows]
            per = [r["newton"]["total"] / i for r, i in zip(rows, its)]
            fac = [r["newton"]["t_factor_solve"] / i for r, i in zip(rows, its)]
            asm = [r["newton"]["t_assemble_jacobian"] / i for r, i in zip(rows, its)]
            pairs = round_pairs(results, s, n) if n > 1 else []
            speed = [(a["newton"]["total"] / max(a["newton"]["iterations"], 1))
                     / (b["newton"]["total"] / max(b["newton"]["iterations"], 1)) for a, b in pairs]
            sp_cell = f"{np.median(speed):.2f}" if speed else ("1" if n == 1 else "—")
            eff_cell = f"{np.median(speed) / n:.0%}" if speed else ("100%" if n == 1 else "—")
            lines.append(f"| {s:g} | {rows[0]['dofs']} | {n} | {rows[0]['dofs'] // n} | {np.median(per):.2f} | "
                         f"{np.median(fac):.2f} | {np.median(asm):.3f} | {sp_cell} | {eff_cell} |")
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.15, 0.08])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--path-sizes", type=float, nargs="+", default=[0.15],
                    help="mesh sizes at which the continuation steps are timed")
    ap.add_argument("--gamma", type=float, default=1e3)
    ap.add_argument("--rounds", type=int, default=1,
                    help="run the ranks' workers this many times, alternating (1, 2, 1, 2, ...)")
    ap.add_argument("--worker", action="store_true")
    ap.add_argument("--quadrature", action="store_true", help="also time the Jacobian assembly at q = 2, 4, 6 (serial run)")
    ap.add_argument("--json")
    ap.add_argument("--from-json", nargs="+", help="render the section from workers' JSON files")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    t0 = time.perf_counter()
    results = []
    load = os.getloadavg()[0]
    for f in args.from_json or []:     # workers run by hand (e.g. side by side on a shared machine)
        results += json.loads(Path(f).read_text())
    if not args.from_json:
        results += run_rounds(__file__, args.ranks, args.rounds,
                              lambda r, k: ["--gamma", str(args.gamma), "--sizes", *map(str, args.sizes),
                                            "--path-sizes", *map(str, args.path_sizes)]
                              + (["--quadrature"] if r == 1 and k == 1 and args.quadrature else []))
    import dolfinx
    from petsc4py import PETSc
    versions = {"stack": f"dolfinx {dolfinx.__version__}, PETSc {'.'.join(map(str, PETSc.Sys.getVersion()))} + MUMPS, "
                         "OpenMPI", "load": f"{load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end"}
    if args.from_json:
        versions["load"] = f"{load:.1f} when rendered"
    lines = table(results, args, time.perf_counter() - t0, versions)
    print("\n".join(lines))
    if not args.no_write:
        Path(ROOT / "docs" / "newton_iteration.json").write_text(json.dumps(results, indent=1))
        write_section(ROOT / "docs" / "benchmarks.md", lines)


if __name__ == "__main__":
    main()
