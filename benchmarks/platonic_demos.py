"""Run the five Platonic demos and write their tables into docs/results.md.

    .venv/bin/python benchmarks/platonic_demos.py --size small|demo|full [--demos cube,octahedron]
                                                   [KEY=VALUE ...]
    .venv/bin/python benchmarks/platonic_demos.py --render-only      # the tables from the kept runs

Each demo (``demos/NAME.py``, with ``--small`` or ``--demo`` for those sizes, and the
KEY=VALUE scene overrides given) runs in its own process with one BLAS thread, one after the
other; its ``summary.json`` gives the cells, points, jumps (p/p_c before → after, at V/V0),
the mean radial excess at the defects (> 0: the outward branch) and the fingerprint W_l at the
solid's lowest even l beside the ideal solid's (from geometry, fem_shells.shapes.platonic).
The wall time and the process's CPU time (user + system) are measured here. A demo that
stops early (exit status 3: a solver failure, its points kept) is a row that says so.

Every finished run is kept in docs/platonic_demos.json, with the commit and date it ran at,
in place of an earlier run of the same size, demo and overrides; after each run the table of
its size (TABLES) in docs/results.md is rewritten from the
kept runs, so runs of a few demos each add up to the tables; a run without overrides also
replaces the figures of it that docs/ shows (docs/DEMO_SIZE_loop.png, _states.png, where they
exist). Two invocations may run side by side (one per core): the read-modify-write of the rows
is locked.
"""
from __future__ import annotations

import argparse
import datetime
import fcntl
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from docs_section import head_commit, runs_stamp, write_table  # noqa: E402

DEMOS = ("icosahedron", "dodecahedron", "cube", "octahedron", "tetrahedron")
SIZES = {"small": ["--small"], "demo": ["--demo"], "full": []}
TABLES = {"small": "platonic-demos-small", "demo": "platonic-demos-demo", "full": "platonic-demos-full"}
ROWS = ROOT / "docs" / "platonic_demos.json"
LOCK = ROOT / "results" / "platonic_demos.lock"     # results/ is not tracked
DOC = ROOT / "docs" / "results.md"
SCRIPT = "benchmarks/platonic_demos.py"


def run_demo(demo: str, size: str, sets: list[str]) -> dict:
    """One run of ``demos/DEMO.py`` at ``size`` with the overrides ``sets``: its summary's
    numbers, the wall and CPU time, the exit status."""
    out = ROOT / "results" / "platonic_demos" / size / "_".join([demo, *sets]).replace("/", "-")
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").unlink(missing_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", FEM_SHELLS_DEMO_OUT=str(out))
    env.pop("FEM_SHELLS_DEMO_SMALL", None)
    cpu0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    with (out / "demo.log").open("w") as log:
        proc = subprocess.run([sys.executable, str(ROOT / "demos" / f"{demo}.py"), *SIZES[size], *sets],
                              stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    wall, cpu1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    row = {"demo": demo, "size": size, "sets": sets, "commit": head_commit(),
           "date": f"{datetime.date.today()}", "exit": proc.returncode, "wall_s": wall,
           "cpu_s": (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)}
    summary = out / "summary.json"
    for picture in ("loop", "states"):
        shown = ROOT / "docs" / f"{demo}_{size}_{picture}.png"
        if not sets and shown.exists() and (out / f"{picture}.png").exists():
            shutil.copyfile(out / f"{picture}.png", shown)
    if summary.exists():
        s = json.loads(summary.read_text())
        row.update(cells=s["cells"], points=s["points"], jumps=s["jumps"], fingerprint=s["fingerprint"],
                   radial_excess=s["branch_radial_excess"], failure=s["failure"], final=s["final"])
    else:
        row["error"] = (out / "demo.log").read_text()[-400:]
    return row


def _jumps(row: dict, leg: str) -> str:
    """The jumps of one leg ("loading", "unloading"): type (l), V/V0: p/p_c before → after."""
    cells = []
    for j in row.get("jumps", []):
        if j["leg"] == leg:
            kind = f"{j['type']} (l = {j['l']})" if j.get("l") else j["type"]
            cells.append(f"{kind} {j['volume_ratio_before']:.4f}: {j['pressure_ratio']:.4f} → "
                         f"{j['pressure_after_ratio']:.4f}")
    return "; ".join(cells) or "none"


def _outcome(row: dict) -> str:
    """How the run ended: the whole loop, stopped early (the solver's failure), or failed."""
    if row["exit"] == 0:
        return "whole loop, exit 0"
    if "failure" in row and row["failure"]:
        return f"stopped early (exit {row['exit']}): {row['failure']}"
    last = (row.get("error") or "").strip().splitlines()
    return f"failed (exit {row['exit']}){': ' + last[-1] if last else ''}"


def table(rows: list[dict], size: str) -> list[str]:
    """The markdown table of the kept runs of ``size``, in the order of DEMOS."""
    mine = sorted((r for r in rows if r["size"] == size), key=lambda r: (DEMOS.index(r["demo"]), r["sets"]))
    lines = ["| demo | scene changes | cells | points | wall / CPU (s) | loading jumps: V/V0: p/p_c before → after "
             "| unloading jumps | radial excess at the defects (R) | fingerprint: W_l (ideal; ratio) | outcome |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in mine:
        fp = r.get("fingerprint")
        finger = "—" if not fp or fp["W"] is None else \
            f"W_{fp['l']} = {fp['W']:+.6f} ({fp['ideal']:+.6f}; {fp['ratio']:.6f})"
        lines.append(f"| {r['demo']} | {' '.join(r['sets']) or '–'} | {r.get('cells', '—')} | {r.get('points', '—')} "
                     f"| {r['wall_s']:.0f} / {r['cpu_s']:.0f} | {_jumps(r, 'loading')} | {_jumps(r, 'unloading')} "
                     f"| {r['radial_excess']:+.4f} | {finger} | {_outcome(r)} |" if "cells" in r else
                     f"| {r['demo']} | {' '.join(r['sets']) or '–'} | — | — | {r['wall_s']:.0f} / {r['cpu_s']:.0f} "
                     f"| — | — | — | — | {_outcome(r)} |")
    return lines


def keep(row: dict) -> None:
    """Replace the kept run of the same size, demo and overrides by ``row``; rewrite the table
    of its size from all kept runs (under a lock: another invocation may be writing)."""
    LOCK.parent.mkdir(exist_ok=True)
    with open(LOCK, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        rows = json.loads(ROWS.read_text()) if ROWS.exists() else []
        rows = [r for r in rows if (r["size"], r["demo"], r["sets"]) != (row["size"], row["demo"], row["sets"])]
        rows.append(row)
        ROWS.write_text(json.dumps(rows, indent=1) + "\n")
        write_tables(rows, [row["size"]])


def write_tables(rows: list[dict], sizes) -> None:
    """Rewrite the tables of ``sizes`` in docs/results.md from the kept ``rows``."""
    for size in sizes:
        mine = [r for r in rows if r["size"] == size]
        write_table(DOC, TABLES[size], table(rows, size), SCRIPT, runs_stamp((r["commit"], r["date"]) for r in mine))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", choices=list(SIZES))
    ap.add_argument("--render-only", action="store_true", help="rewrite the three tables from the kept runs")
    ap.add_argument("--demos", help="comma-separated, from " + ", ".join(DEMOS) + " (default: all; "
                    "all but the tetrahedron for --size demo)")
    ap.add_argument("sets", nargs="*", metavar="KEY=VALUE", help="scene overrides for every demo run")
    args = ap.parse_args(argv)
    if args.render_only:
        write_tables(json.loads(ROWS.read_text()), list(SIZES))
        return 0
    if args.size is None:
        ap.error("--size is required (or --render-only)")
    demos = [d for d in (args.demos or ",".join(DEMOS[:-1] if args.size == "demo" else DEMOS)).split(",") if d]
    unknown = [d for d in demos if d not in DEMOS]
    if unknown:
        ap.error(f"--demos: unknown {', '.join(unknown)}; choose from {', '.join(DEMOS)}")
    if args.size == "demo" and "tetrahedron" in demos:
        ap.error("--size demo: demos/tetrahedron.py has no --demo size (it would run full size); "
                 "leave it out of --demos")
    bad = [s for s in args.sets if "=" not in s]
    if bad:
        ap.error(f"overrides must be KEY=VALUE, got {' '.join(bad)}")
    for demo in demos:
        print(f"{time.strftime('%H:%M:%S')} {demo} ({args.size}{', ' + ' '.join(args.sets) if args.sets else ''}) ...",
              flush=True)
        row = run_demo(demo, args.size, args.sets)
        keep(row)
        print(f"{time.strftime('%H:%M:%S')} {demo}: {_outcome(row)}, {row['wall_s']:.0f} s wall, "
              f"{row['cpu_s']:.0f} s CPU", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
