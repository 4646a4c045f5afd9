"""Run a benchmark's worker under ``mpirun -n RANKS`` and read back what it wrote (shared by the
benchmark scripts that compare 1 and 2 ranks)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path


def run_worker(script: str, ranks: int, args: list[str]):
    """``mpirun -n ranks python script --worker --json PATH *args`` with one BLAS thread per rank
    (a threaded BLAS would let a 1-rank run use several cores); the JSON the worker wrote to PATH."""
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        path = f.name
    cmd = ["mpirun", "-n", str(ranks)] + (["--allow-run-as-root"] if os.geteuid() == 0 else [])
    cmd += [sys.executable, script, "--worker", "--json", path, *args]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1"))
    return json.loads(Path(path).read_text())
