"""The stress-free sphere's dimple branch by the FEM, beside its axisymmetric reference.

    .venv/bin/python benchmarks/sphere_dimple.py --run 1e3:0.1 [--run 1e4:0.05 …] [--ranks N]
    .venv/bin/python benchmarks/sphere_dimple.py --render-only

Each ``--run GAMMA:SIZE`` is ``fem-shells run scenes/sphere_dimple.toml`` with
``shell.fvk = GAMMA``, ``mesh.size = SIZE`` and ``analysis.path.ds_max = 0.05`` (points
dense enough for the interpolation below; the scene's switch = "axisymmetric" follows the
dimple branch alone), in its own process with one BLAS thread (under
``mpirun -n N`` with ``--ranks N``): volume control from p = 0 to the first bifurcation (the
sphere's l-multiplet), the switch along the zonal ray with the dimple's axis held by phase
conditions, and the dimple branch to V/V0 = 0.8.  From its results.json: the bifurcation,
the fold of V, p/p_c at V/V0 = 0.9, 0.85 and 0.8 (the quadratic through the three nearest
points beyond the fold), the largest ``orbit_force`` (the force holding the axis, relative to
‖p dV‖), the points and the wall time; beside them the same numbers of the axisymmetric
equilibria of the same energy at the same γ (fem_shells.physics.axisymmetric, converged to
1e-7, no FEM code) and the relative differences.  Where at least three FEM points lie in the
Pogorelov window of benchmarks/axisymmetric_dimple.py (0.25 ≤ α ≤ 0.45, ΔV_dimple = πR³α⁴/2,
ΔV_dimple = V0 λ(p)³ − V), the exponent s of p ∝ ΔV_dimple^s fitted from the branch's points.

Every finished run is kept in docs/sphere_dimple.json (commit, date) in place of an earlier
run of the same γ, size and ranks; the table ``sphere-dimple-fem`` of docs/axisymmetric.md is
rewritten from the kept runs after each (two invocations may run side by side: that
read-modify-write is locked).
"""
from __future__ import annotations

import argparse
import datetime
import fcntl
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from axisymmetric_dimple import ALPHA_WINDOW, pogorelov_window  # noqa: E402
from docs_section import head_commit, runs_stamp, write_table  # noqa: E402
from workers import mpirun_prefix  # noqa: E402

from fem_shells.physics import axisymmetric as ax  # noqa: E402
from fem_shells.physics import theory  # noqa: E402

VOLUMES = (0.9, 0.85, 0.8)
ROWS = ROOT / "docs" / "sphere_dimple.json"
LOCK = ROOT / "results" / "sphere_dimple.lock"     # results/ is not tracked
DOC = ROOT / "docs" / "axisymmetric.md"
TABLE = "sphere-dimple-fem"
SCRIPT = "benchmarks/sphere_dimple.py"
SCENE = ROOT / "scenes" / "sphere_dimple.toml"
DS_MAX = 0.05


def quadratic_at(points, v):
    """p at V/V0 = v: the quadratic through the three (V/V0, p) points nearest v."""
    near = sorted(points, key=lambda q: abs(q[0] - v))[:3]
    return float(np.polyval(np.polyfit([q[0] for q in near], [q[1] for q in near], 2), v))


def run(gamma: float, size: float, ranks: int) -> dict:
    """One FEM run of the scene at (γ, h) on ``ranks`` processes, read from its results.json."""
    out = ROOT / "results" / "sphere_dimple" / f"g{gamma:g}_h{size:g}_n{ranks}"
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [str(Path(sys.executable).parent / "fem-shells"), "run", str(SCENE), "-o", str(out),
           "--set", f"shell.fvk={gamma:g}", "--set", f"mesh.size={size:g}",
           "--set", f"analysis.path.ds_max={DS_MAX:g}"]
    if ranks > 1:
        cmd = mpirun_prefix(ranks) + cmd
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    t0 = time.perf_counter()
    with (out.parent / f"{out.name}.log").open("w") as log:
        proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
    wall = time.perf_counter() - t0
    row = {"gamma": gamma, "size": size, "ranks": ranks, "commit": head_commit(),
           "date": datetime.date.today().isoformat(), "wall": wall, "status": proc.returncode}
    results = json.loads((out / "results.json").read_text()) if (out / "results.json").exists() else {}
    path = results.get("path")
    if not path:
        return row
    crit = path["critical_points"]
    bif = next((c for c in crit if c["type"] == "bifurcation"), None)
    folds = [c for c in crit if c["type"] == "fold" and c.get("negative_before", 0) > c.get("negative_after", 0)]
    branch = [p for p in path["points"] if p["branch"] == 1]
    row.update(dofs=results.get("mesh", {}).get("dofs"), points=len(path["points"]), branch_points=len(branch), stop=path.get("stop"),
               bifurcation=bif and {k: bif[k] for k in ("pressure_ratio", "volume_ratio", "l", "multiplicity")},
               switched=bool(bif and bif.get("switched")),
               fold={k: folds[0][k] for k in ("pressure_ratio", "volume_ratio")} if folds else None,
               orbit_force=max((p.get("orbit_force", 0.0) for p in branch), default=None),
               rising=sum(1 for a, b in zip(branch, branch[1:]) if b["pressure_ratio"] >= a["pressure_ratio"]))
    if folds:
        beyond = [(p["volume_ratio"], p["pressure_ratio"]) for p in branch
                  if p["pressure_ratio"] < folds[0]["pressure_ratio"]]
        row["at"] = {str(v): quadratic_at(beyond, v) for v in VOLUMES if min(q[0] for q in beyond) <= v}
    row["pogorelov"] = pogorelov_fit([(p["volume_ratio"], p["pressure_ratio"]) for p in branch], gamma)
    return row


def pogorelov_fit(points, gamma):
    """s of p ∝ ΔV_dimple^s over the α window from the FEM's (V/V0, p/p_c) points (R = 1,
    ν = 1/3, κ = 1/γ: ΔV_dimple = V0 λ(p)³ − V with λ(p) the uniform branch's stretch), or None
    with fewer than three points in the window."""
    nu, kappa = 1 / 3, 1 / gamma
    pc = 4 * math.sqrt(kappa)
    v0 = 4 * math.pi / 3
    dv = np.array([v0 * theory.uniform_equilibrium_stretch(p * pc, 1.0, nu, kappa) ** 3 - v * v0 for v, p in points])
    p = np.array([q[1] for q in points])
    sel = pogorelov_window(dv)
    if sel.sum() < 3:
        return None
    s, _ = np.polyfit(np.log(dv[sel]), np.log(p[sel]), 1)
    return {"s": float(s), "points": int(sel.sum())}


def reference(gamma):
    """The axisymmetric branch's fold of V and p/p_c at VOLUMES, and its fitted s over the window."""
    br = ax.dimple_branch(gamma, 1 / 3, until_volume_ratio=0.8)
    (fold,) = [f for f in br.folds if f["kind"] == "volume"]
    dv, p = br.dimple_volume[1:], br.p[1:]
    sel = pogorelov_window(dv)
    s = float(np.polyfit(np.log(dv[sel]), np.log(p[sel]), 1)[0])
    return {"fold": (fold["p"], fold["volume_ratio"]), "at": {str(v): ax.point_at_volume(br, v)["p"] for v in VOLUMES},
            "s": s}


def table(rows) -> list[str]:
    refs = {g: reference(g) for g in sorted({r["gamma"] for r in rows})}
    lines = ["| γ | mesh h/R (dofs), ranks | points (on the branch) | wall time | bifurcation p/p_c (l, multiplicity) | "
             "switched, pressure falling | fold of V: p/p_c, V/V0 (reference) | p/p_c at V/V0 = 0.9 | 0.85 | 0.8 "
             "(rel. diff. to the reference) | max orbit force | Pogorelov s: FEM (reference) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["gamma"], -r["size"], r["ranks"])):
        ref = refs[r["gamma"]]
        if "bifurcation" not in r:
            lines.append(f"| {r['gamma']:.0e} | {r['size']:g}, {r['ranks']} | — | {r['wall']:.0f} s | "
                         f"failed (exit {r['status']}) | | | | | | | |")
            continue
        b, f = r["bifurcation"], r.get("fold")
        fold = (f"{f['pressure_ratio']:.5f}, {f['volume_ratio']:.5f} ({ref['fold'][0]:.5f}, {ref['fold'][1]:.5f})"
                if f else "—")
        at = [f"{r['at'][str(v)]:.5f} ({r['at'][str(v)] / ref['at'][str(v)] - 1:+.2%})" if str(v) in r.get("at", {})
              else "—" for v in VOLUMES]
        falling = "yes" if r["rising"] == 0 else f"no ({r['rising']} rises)"
        pog = r.get("pogorelov")
        s = f"{pog['s']:.3f} ({ref['s']:.3f}), {pog['points']} points" if pog else f"— ({ref['s']:.3f})"
        lines.append(f"| {r['gamma']:.0e} | {r['size']:g} ({r['dofs']}), {r['ranks']} | {r['points']} "
                     f"({r['branch_points']}) | {r['wall']:.0f} s | {b['pressure_ratio']:.5f} ({b['l']}, "
                     f"{b['multiplicity']}) | {'yes' if r['switched'] else 'no'}, {falling} | {fold} | {' | '.join(at)} | {r['orbit_force']:.1e} | {s} |")
    lines += ["", f"Scene scenes/sphere_dimple.toml with analysis.path.ds_max = {DS_MAX:g}, switch = \"axisymmetric\"; p at a volume: the "
              "quadratic through the three nearest points beyond the fold; the reference: "
              "fem_shells.physics.axisymmetric at the same γ (ν = 1/3); s fitted over "
              f"{ALPHA_WINDOW[0]} ≤ α ≤ {ALPHA_WINDOW[1]}."]
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="append", default=[], metavar="GAMMA:SIZE", help="one FEM run (repeatable)")
    ap.add_argument("--ranks", type=int, default=1, help="MPI processes per run")
    ap.add_argument("--render-only", action="store_true", help="rewrite the table from the kept runs")
    args = ap.parse_args()
    for spec in args.run:
        gamma, size = (float(x) for x in spec.split(":"))
        row = run(gamma, size, args.ranks)
        print(json.dumps(row), flush=True)
        LOCK.parent.mkdir(parents=True, exist_ok=True)
        with LOCK.open("w") as lock:          # two runs side by side: read, replace and write the rows locked
            fcntl.flock(lock, fcntl.LOCK_EX)
            rows = json.loads(ROWS.read_text()) if ROWS.exists() else []
            rows = [r for r in rows if (r["gamma"], r["size"], r["ranks"]) != (gamma, size, args.ranks)] + [row]
            ROWS.write_text(json.dumps(rows, indent=1) + "\n")
            write_table(DOC, TABLE, table(rows), SCRIPT, runs_stamp((r["commit"], r["date"]) for r in rows))
    if args.render_only and ROWS.exists():
        rows = json.loads(ROWS.read_text())
        write_table(DOC, TABLE, table(rows), SCRIPT, runs_stamp((r["commit"], r["date"]) for r in rows))


if __name__ == "__main__":
    main()
