"""Run a benchmark's worker under ``mpirun -n RANKS`` and read back what it wrote (shared by the
benchmark scripts that compare 1 and 2 ranks)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path


def mpirun_prefix(ranks: int) -> list[str]:
    """``mpirun -n ranks``, with --allow-run-as-root when run as root (as here)."""
    return ["mpirun", "-n", str(ranks)] + (["--allow-run-as-root"] if os.geteuid() == 0 else [])


def run_worker(script: str, ranks: int, args: list[str]):
    """``mpirun -n ranks python script --worker --json PATH *args`` with one BLAS thread per rank
    (a threaded BLAS would let a 1-rank run use several cores); the JSON the worker wrote to PATH."""
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        path = f.name
    cmd = mpirun_prefix(ranks) + [sys.executable, script, "--worker", "--json", path, *args]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1"))
    return json.loads(Path(path).read_text())


def run_rounds(script: str, ranks, rounds: int, worker_args):
    """The records of ``script``'s workers over ``rounds`` rounds, each round running the worker
    under every count of ``ranks`` in turn (1, 2, 1, 2, ...: a shared machine's speed drifts
    between minutes, so a round's runs are compared with each other, not with another round's).
    ``worker_args(ranks, round)`` gives the worker's arguments; each record gets its "round"
    (1, 2, ...)."""
    results = []
    for k in range(1, rounds + 1):
        for r in ranks:
            recs = run_worker(script, r, worker_args(r, k))
            for rec in recs:
                rec["round"] = k
            results += recs
    return results


def round_pairs(results, size, ranks: int = 2) -> list:
    """[(1-rank record, ``ranks``-rank record)] at mesh ``size``, one pair per round that ran
    both (records without a "round" are round 1)."""
    by = {(r["size"], r["ranks"], r.get("round", 1)): r for r in results}
    rounds = sorted({r.get("round", 1) for r in results})
    return [(by[(size, 1, k)], by[(size, ranks, k)]) for k in rounds
            if (size, 1, k) in by and (size, ranks, k) in by]
