"""Our bordered arc-length corrector and PETSc's SNESNEWTONAL on the same shell path, in one run.

    .venv-current/bin/python benchmarks/path_correctors.py [--write]   # PETSc >= 3.22 only

The stress-free sphere of ``scenes/sphere_path.toml`` (γ = 10³, P2 × HHJ1, h = 0.3)
traced from p = 0 up its uniform branch past the first bifurcation, once per corrector
(``analysis.path.corrector``, each run a separate ``fem-shells run`` in a subprocess, one
thread; the JIT cache is warmed first). Both runs locate critical points with the bordered
corrector (SNESNEWTONAL has none of its own); what differs is how each step is corrected.
Table: points, critical points (type, p/p_c, l), Newton iterations (SNES counts:
SNESNEWTONAL's include its predictor), path wall time. ``--write`` puts it into
docs/benchmarks.md (section "Arc-length correctors on the shell").
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
SCENE = ROOT / "scenes" / "sphere_path.toml"
CORRECTORS = ("bordered", "newtonal")


def run(corrector: str, out: Path, extra=()) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    exe = Path(sys.executable).parent / "fem-shells"
    t = time.perf_counter()
    proc = subprocess.run([str(exe), "run", str(SCENE), "-o", str(out), "--set", f"analysis.path.corrector={corrector}",
                           "--set", "output.xdmf=false", *extra], capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t
    if proc.returncode:
        raise SystemExit(f"{corrector}: exit {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    res = json.loads((out / "results.json").read_text())
    return {"wall": wall, "path_time": res["timings"].get("path"), "path": res["path"]}


def main():
    from fem_shells import compat

    if not compat.HAS_SNES_NEWTONAL:
        raise SystemExit(f"PETSc {compat.petsc_version()} has no SNESNEWTONAL (needs >= 3.22): use .venv-current")
    with tempfile.TemporaryDirectory() as tmp:
        run("bordered", Path(tmp) / "warm", ["--set", "analysis.path.max_steps=1"])   # JIT cache
        rows = {c: run(c, Path(tmp) / c) for c in CORRECTORS}
    lines = ["## Arc-length correctors on the shell", "",
             f"`benchmarks/path_correctors.py` ({compat.STACK}, PETSc {compat.petsc_version()}): "
             "`scenes/sphere_path.toml` (γ = 10³, P2 × HHJ1, h = 0.3, ds = ds_max = 0.15, 8 steps) "
             "with each corrector, serial, one thread, both in one run (2-core machine shared with other "
             "jobs: times are indicative, their ratio is the comparison).", "",
             "| corrector | points | critical points (type, p/p_c, l) | Newton its (total) | its per step "
             "| final p/p_c, V/V0 | path wall [s] |", "|---|---|---|---|---|---|---|"]
    for c, r in rows.items():
        pts, crit = r["path"]["points"], r["path"]["critical_points"]
        its = [p["newton_iterations"] for p in pts[1:]]
        cs = "; ".join(f"{e['type']}, {e['pressure_ratio']:.5f}, {e['l']}" for e in crit) or "none"
        last = pts[-1]
        lines.append(f"| {c} | {len(pts)} | {cs} | {sum(its)} | {', '.join(map(str, its))} | "
                     f"{last['pressure_ratio']:.5f}, {last['volume_ratio']:.6f} | {r['path_time'] or r['wall']:.1f} |")
    a, b = (rows[c]["path"]["critical_points"] for c in CORRECTORS)
    if a and b:
        d = abs(a[0]["pressure_ratio"] - b[0]["pressure_ratio"])
        lines += ["", f"First critical point: |Δ(p/p_c)| = {d:.1e} between the two runs."]
    lines.append("")
    section = "\n".join(lines)
    print(section)
    if "--write" in sys.argv:
        write_section(ROOT / "docs" / "benchmarks.md", lines)


if __name__ == "__main__":
    main()
