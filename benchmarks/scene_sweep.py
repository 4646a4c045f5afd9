"""Run ``fem-shells sweep`` for a benchmark and read its table back (shared by the benchmark
scripts that study a scene over a grid of keys)."""
from __future__ import annotations

import csv
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_scene_sweep(scene: Path, varies: list[str], out, jobs: int = 1, sets=(), plot: str | None = None):
    """``fem-shells sweep SCENE --vary V ... --set S ... -o OUT -j JOBS [--plot PLOT]``, then its
    sweep.csv: returns (rows as dicts, wall time in s). A failing point does not stop it (its
    row says why)."""
    cli = [str(ROOT / ".venv" / "bin" / "fem-shells"), "sweep", str(scene), "-o", str(out), "-j", str(jobs)]
    for v in varies:
        cli += ["--vary", v]
    for s in sets:
        cli += ["--set", s]
    if plot:
        cli += ["--plot", plot]
    start = time.perf_counter()
    subprocess.run(cli, check=False, cwd=ROOT)
    wall = time.perf_counter() - start
    with open(Path(out) / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f)), wall


