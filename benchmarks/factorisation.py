"""The benchmarks' unit of cost: one MUMPS factorisation of a matrix, timed (shared by
eigensolve.py and mumps_orderings.py)."""
from __future__ import annotations

import itertools
import time

_PREFIXES = itertools.count()


def factorisation_time(K, kind: str = "lu", options: dict | None = None, repeats: int = 3):
    """Best of ``repeats`` wall times [s] of one MUMPS factorisation of K (``kind`` "lu" or
    "cholesky", i.e. LDLᵀ) with its first solve, a fresh KSP (so the symbolic analysis too)
    each time, ``options`` (e.g. {"mat_mumps_icntl_7": 5}) under a fresh prefix.  On several
    ranks each repeat is the slowest rank's time, after a barrier.  None when no repeat's
    solve converged."""
    from mpi4py import MPI
    from petsc4py import PETSc

    comm = K.getComm().tompi4py()
    best = None
    for _ in range(repeats):
        prefix = f"bench_factor{next(_PREFIXES)}_"
        db = PETSc.Options()
        for k, v in (options or {}).items():
            db[prefix + k] = v
        ksp = PETSc.KSP().create(K.getComm())
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(K)
        ksp.setType("preonly")
        ksp.getPC().setType(kind)
        ksp.getPC().setFactorSolverType("mumps")
        ksp.setFromOptions()
        b, x = K.createVecs()
        b.set(1.0)
        comm.barrier()
        t = time.perf_counter()
        ksp.solve(b, x)
        dt = comm.allreduce(time.perf_counter() - t, op=MPI.MAX)
        if ksp.getConvergedReason() > 0:
            best = dt if best is None else min(best, dt)
        for o in (ksp, b, x):
            o.destroy()
        for k in options or {}:
            db.delValue(prefix + k)
    return best
