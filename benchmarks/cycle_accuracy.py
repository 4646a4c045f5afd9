"""Accuracy costs time, for paths: the icosahedral deflation loop's jumps against mesh, core and step.

    .venv/bin/python benchmarks/cycle_accuracy.py [--settings 0 1 2] [--jobs 2]

The paper's icosahedral shell (``scenes/icosahedral_deflation.toml``: γ = 376 in our
convention, core a = 0.0934, rest sphere, volume control to V/V0 = 0.75 and back) is run
with ``fem-shells run`` at each setting of SETTINGS (global mesh size h, element size at the
cores, arc step ds = p_step/p_c), each in its own process with one thread, ``--jobs`` at a
time (each then has a core of the 2-core machine). For each: dofs, points, the wall time
of the run, and both jumps (snap on deflation, pop-back on reinflation: V/V0 and p/p_c
before and after). The finest setting run is the reference; the table gives each jump
pressure's relative difference from it and names the cheapest setting within 1 % and within
0.1 % of it (a difference from the finest mesh, not an error against an exact loop: there is
none). Results land in docs/cycle_accuracy.json as each run ends, with the commit and date
it ran at (a rerun skips the settings done, unless ``--rerun``); after every run the section
"Accuracy against time: the icosahedral loop" of docs/benchmarks.md and the table
"icosahedral-loop-accuracy" of docs/results.md are rewritten.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
from docs_section import head_commit, runs_stamp, write_section, write_table  # noqa: E402  (benchmarks/ is the script folder)
from fem_shells.scene import load_scene  # noqa: E402

SCENE = ROOT / "scenes" / "icosahedral_deflation.toml"
RESULTS = ROOT / "docs" / "cycle_accuracy.json"
#: (mesh size h, core element size, arc step ds), coarse to fine
SETTINGS = [(0.4, 0.12, 0.1), (0.4, 0.12, 0.05), (0.3, 0.09, 0.1), (0.3, 0.09, 0.05),
            (0.25, 0.07, 0.05), (0.2, 0.06, 0.05)]


def tag(setting) -> str:
    h, c, ds = setting
    return f"h{h:g}_c{c:g}_ds{ds:g}"


def run(setting) -> dict:
    """One ``fem-shells run`` of the scene at ``setting``; its jumps, size and wall time."""
    h, c, ds = setting
    out = ROOT / "results" / "cycle_accuracy" / tag(setting)
    exe = Path(sys.executable).parent / "fem-shells"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    p_c = load_scene(SCENE).derived()["p_c_classical"]   # the arc step is ds = analysis.cycle.p_step / p_c
    sets = [f"mesh.size={h:g}", f"mesh.core_size={c:g}", f"analysis.cycle.p_step={ds * p_c:.6g}", "output.xdmf=false"]
    t = time.perf_counter()
    proc = subprocess.run([str(exe), "run", str(SCENE), "-o", str(out)] + [a for s in sets for a in ("--set", s)],
                          capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t
    record = {"h": h, "core_size": c, "ds": ds, "wall_s": wall, "exit": proc.returncode,
              "commit": head_commit(), "date": f"{datetime.date.today()}"}
    if proc.returncode:
        record["error"] = proc.stderr.strip()[-500:]
        return record
    res = json.loads((out / "results.json").read_text())
    record.update(dofs=res["mesh"]["dofs"], cells=res["mesh"]["cells"], jumps={})
    for j in res["cycle"]["jumps"]:   # the first jump of each leg
        record["jumps"].setdefault("snap" if j["leg"] == 0 else "pop-back",
                                   {"V": j["volume_ratio_before"], "p_before": j["pressure_ratio"],
                                    "p_after": j["pressure_after_ratio"]})
    with (out / "cycle.csv").open() as f:
        record["points"] = sum(1 for _ in f) - 1
    return record


def section(records) -> list[str]:
    """docs/benchmarks.md's section: a heading, what was run, :func:`table`."""
    return ["## Accuracy against time: the icosahedral loop", "",
            "`benchmarks/cycle_accuracy.py`: `scenes/icosahedral_deflation.toml` (the paper's shell, γ = 376, "
            "core a = 0.0934, volume control to V/V0 = 0.75 and back) at each mesh size h, core element "
            "size and arc step ds, one `fem-shells run` each, one thread, two runs at a time on the 2-core "
            "machine (other jobs beside them: the wall times are indicative). Differences are relative to "
            "the finest setting run (last row), not errors against an exact loop.", "",
            *table(records), "", f"Runs: {runs_of(records)}.", ""]


def runs_of(records) -> str:
    """The commits and dates the runs were made at ("not recorded" for runs from before)."""
    return runs_stamp((r.get("commit", "not recorded"), r.get("date", "not recorded")) for r in records)


def table(records) -> list[str]:
    """The table of the runs, the failed ones and the cheapest setting within 1 % and 0.1 %."""
    ok = sorted((r for r in records if r.get("exit") == 0), key=lambda r: (r["dofs"], -r["ds"]))
    lines = ["| h | core elements | ds | dofs | points | wall [s] | snap V/V0 | snap p/p_c before → after | "
             "pop-back V/V0 | pop-back p/p_c before → after | Δ snap p | Δ pop-back p |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    if not ok:
        return lines + ["", "No run has finished."]
    ref = ok[-1]

    def diff(r, name):
        a, b = r["jumps"].get(name), ref["jumps"].get(name)
        return None if a is None or b is None else abs(a["p_before"] / b["p_before"] - 1)

    def jump(r, name):
        j = r["jumps"].get(name)
        return ("—", "—") if j is None else (f"{j['V']:.5f}", f"{j['p_before']:.5f} → {j['p_after']:.5f}")

    for r in ok:
        s, p = jump(r, "snap"), jump(r, "pop-back")
        ds_, dp_ = diff(r, "snap"), diff(r, "pop-back")
        lines.append(f"| {r['h']:g} | {r['core_size']:g} | {r['ds']:g} | {r['dofs']} | {r['points']} | {r['wall_s']:.0f}{' *' if r.get('note') else ''} | "
                     f"{s[0]} | {s[1]} | {p[0]} | {p[1]} | {'—' if ds_ is None else f'{ds_:.1e}'} | "
                     f"{'—' if dp_ is None else f'{dp_:.1e}'} |")
    lines += [f"\n\\* h = {r['h']:g}, core {r['core_size']:g}, ds = {r['ds']:g}: {r['note']}" for r in ok if r.get("note")]
    failed = [r for r in records if r.get("exit")]
    if failed:
        lines += ["", "Failed: " + "; ".join(f"h = {r['h']:g}, core {r['core_size']:g}, ds = {r['ds']:g}: exit {r['exit']}"
                                          for r in failed) + "."]
    notes = []
    for name in ("snap", "pop-back"):
        for level in (1e-2, 1e-3):
            within = [r for r in ok[:-1] if (diff(r, name) is not None and diff(r, name) <= level)]
            best = min(within, key=lambda r: r["wall_s"]) if within else None
            notes.append(f"{name} pressure within {level * 100:g} % of the finest: "
                         + (f"h = {best['h']:g}, core {best['core_size']:g}, ds = {best['ds']:g} "
                            f"({best['dofs']} dofs, {best['wall_s']:.0f} s)" if best else "no coarser setting run"))
    lines += ["", "Cheapest setting (by wall time): " + "; ".join(notes) + "."]
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", type=int, nargs="+", default=list(range(len(SETTINGS))))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--rerun", action="store_true", help="run the settings asked for even if done")
    args = ap.parse_args()
    records = json.loads(RESULTS.read_text()) if RESULTS.exists() else []
    done = set() if args.rerun else {(r["h"], r["core_size"], r["ds"]) for r in records if r.get("exit") == 0}
    todo = [SETTINGS[i] for i in args.settings if SETTINGS[i] not in done]
    print(f"{len(todo)} settings to run, {len(done)} done", flush=True)
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for future in as_completed([pool.submit(run, s) for s in todo]):
            record = future.result()
            records = [r for r in records if (r["h"], r["core_size"], r["ds"]) != (record["h"], record["core_size"], record["ds"])]
            records.append(record)
            RESULTS.write_text(json.dumps(records, indent=1))
            write_section(ROOT / "docs" / "benchmarks.md", section(records))
            write_table(ROOT / "docs" / "results.md", "icosahedral-loop-accuracy", table(records),
                        "benchmarks/cycle_accuracy.py", runs_of(records))
            print(json.dumps({k: v for k, v in record.items() if k != "error"}), flush=True)


if __name__ == "__main__":
    main()
