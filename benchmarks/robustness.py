"""Hard cases that must finish without NaN, stalls or silent garbage; writes docs/robustness.md.

    .venv/bin/python benchmarks/robustness.py [case ...]

Each case is a scene run by ``fem_shells.run.run_scene`` into results/robustness/<case>
(serial); the table gives the outcome, the numbers that say it is sane, and the wall time.
"""
from __future__ import annotations

import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fem_shells.failure import SolverFailure  # noqa: E402
from fem_shells.run import run_scene  # noqa: E402
from fem_shells.scene import resolve, apply_overrides, _flatten_sections  # noqa: E402

import tomllib  # noqa: E402

def _gamma_scene(gamma: float, size) -> str:
    """Y = γ, κ = 1 (R = 1): equilibrium at p_c/2 in 2 steps, then 8 buckling modes."""
    size = f'"{size}"' if isinstance(size, str) else size
    return f"""
[shell]
young = {gamma:g}
fvk = {gamma:g}
[mesh]
size = {size}
[analysis.equilibrium]
pressure_ratio = 0.5
steps = 2
[analysis.buckling]
modes = 8
[output]
xdmf = false
"""


def _pair_scene(a: float) -> str:
    """Twelve +1 disclinations at the icosahedron's vertices (γ = 10³, flat rest curvature) but
    vertex 1 moved along the great circle to vertex 0 until they are 2a apart: the nearest
    pair the scene allows (the cores, caps of geodesic radius a, touch)."""
    from fem_shells.physics.defects import layout_disclinations

    x = np.array([d.position for d in layout_disclinations("icosahedral", [], [], [0.0, 0.0, 0.0])])
    p0 = x[0] / np.linalg.norm(x[0])
    t = x[1] - (x[1] @ p0) * p0
    t /= np.linalg.norm(t)
    theta = 2 * a * (1 + 1e-9)
    x[1] = math.cos(theta) * p0 + math.sin(theta) * t
    sites = ",\n".join(f"  {{position = [{v[0]:.15g}, {v[1]:.15g}, {v[2]:.15g}], charge = 1.0}}" for v in x)
    return f"""
[shell]
young = 1.0
fvk = 1000.0
rest_curvature = "flat"
[defects]
layout = "custom"
core = {a:g}
ramp_steps = 12
sites = [
{sites}
]
[mesh]
size = 0.15
[analysis.equilibrium]
pressure = 0.0
steps = 1
[analysis.spectroscopy]
lmax = 8
[output]
xdmf = false
"""


TETRA = """
[shell]
young = 1.0
fvk = 5000.0
rest_curvature = "flat"
[defects]
layout = "tetrahedral"
core = 0.02
ramp_steps = 12
branch = "outward"
[mesh]
size = 0.15
core_size = 0.01
[analysis.equilibrium]
pressure = 0.0
steps = 1
[analysis.spectroscopy]
lmax = 8
[output]
xdmf = false
"""

#: the stress-free sphere both deep deflations take (plain volume steps, and continuation)
DEFLATED_SPHERE = """
[shell]
young = 1e3
fvk = 1e3
[mesh]
size = 0.15
[load]
control = "volume"
"""

CASES = {
    "gamma_1e5": ("γ = 10⁵ (Y = 10⁵, κ = 1), mesh.size = auto (λ_c/6 = 0.059): equilibrium at p_c/2, "
                  "then 8 buckling modes", _gamma_scene(1e5, "auto")),
    "gamma_1e6": ("γ = 10⁶ (Y = 10⁶, κ = 1), mesh.size = auto (λ_c/6 = 0.033): equilibrium at p_c/2, "
                  "then 8 buckling modes", _gamma_scene(1e6, "auto")),
    "deflation_0.5": ("γ = 10³ stress-free sphere, volume control to V/V0 = 0.5 in 25 steps, h = 0.15",
                      DEFLATED_SPHERE + """
[analysis.equilibrium]
volume_ratio = 0.5
steps = 25
[analysis.spectroscopy]
lmax = 8
"""),
    "deflation_0.5_path": ("γ = 10³ stress-free sphere, volume control to V/V0 = 0.5 by arc-length "
                           "continuation (switching onto the buckled branch), h = 0.15", DEFLATED_SPHERE + """
[analysis.path]
until_volume_ratio = 0.5
switch = true
max_steps = 300
[analysis.spectroscopy]
lmax = 8
[output]
xdmf = false
"""),
    "deflation_0.5_cycle": ("γ = 10³ stress-free sphere, the paper's deflation cycle to V/V0 = 0.5 and back "
                            "(volume control: continuation, jumps at fixed volume by descent), h = 0.15",
                            DEFLATED_SPHERE + """
[analysis.cycle]
v_min = 0.5
max_steps = 600
[analysis.spectroscopy]
lmax = 8
[output]
xdmf = false
"""),
    "tetra_a_R50": ("four +3 disclinations (tetrahedral, the sharpest cones), core a = R/50, mesh.core_size = a/2, "
                    "γ = 5000, flat rest curvature: rest-metric ramp, equilibrium at p = 0", TETRA),
    "pair_2a": ("twelve +1 disclinations, two of them at the minimal allowed distance 2a (a = 0.1: the cores "
                "touch), γ = 10³, flat rest curvature: rest-metric ramp, equilibrium at p = 0", _pair_scene(0.1)),
}


def nan_free(raw: str, results: dict) -> bool:
    """No NaN/inf in the stages that ran (results.json writes them as null)."""
    ran = [results[k] for k in ("equilibrium", "buckling", "spectroscopy") if k in results]
    return "NaN" not in raw and "null" not in json.dumps(ran)


def run_case(name: str) -> dict:
    text, scene_text = CASES[name]
    scene = resolve(apply_overrides(_flatten_sections(tomllib.loads(scene_text)), []))
    out = ROOT / "results" / "robustness" / name
    t0 = time.perf_counter()
    try:
        results = run_scene(scene, out)
        outcome = "finished"
    except SolverFailure as err:
        results = json.loads((out / "results.json").read_text())
        outcome = "failed: " + str(err).split("; residuals of the last attempt")[0]
    wall = time.perf_counter() - t0
    raw = (out / "results.json").read_text()
    row = {"case": name, "what": text, "outcome": outcome, "wall_s": round(wall, 1),
           "dofs": results.get("mesh", {}).get("dofs"),
           # NaN/inf are written as null: none in the numbers of the stages
           "nan_free": nan_free(raw, results),
           "timings": {k: round(v, 1) for k, v in results.get("timings", {}).items()},
           "warnings": results.get("warnings", [])}
    eq = results.get("equilibrium")
    if eq:
        row["equilibrium"] = {"pressure": eq["pressure"], "p/p_c": eq["pressure"] / results["parameters"]["p_c_classical"],
                              "V/V0": eq["volume_ratio"], "newton_iterations": eq["newton_iterations"]}
    b = results.get("buckling")
    if b:
        pc = results["parameters"]["p_c_classical"]
        row["buckling"] = [{"l": m["l"], "p/p_c": m["pressure"] / pc, "multiplicity": m["multiplicity"],
                            "l_fraction": m["l_fraction"]} for m in b["modes"]]
    path = results.get("path")
    if path:
        pc = results["parameters"]["p_c_classical"]
        pts = path["points"]
        row["path"] = {"points": len(pts), "stop": path["stop"],
                       "end": {"V/V0": pts[-1]["volume_ratio"], "p/p_c": pts[-1]["pressure"] / pc} if pts else None,
                       "critical": [{"type": c.get("type"), "V/V0": c.get("volume_ratio"),
                                     "p/p_c": c["pressure"] / pc} for c in path["critical_points"]]}
    cyc = results.get("cycle")
    if cyc:
        pc = results["parameters"]["p_c_classical"]
        with open(out / "cycle.csv", newline="") as f:
            points = list(csv.DictReader(f))
        last = points[-1] if points else None
        vmin = min(float(r["volume_ratio"]) for r in points) if points else None
        row["cycle"] = {"points": len(points), "steps_refused": cyc.get("steps_refused"), "min V/V0": vmin,
                        "end": {"V/V0": float(last["volume_ratio"]), "p/p_c": float(last["pressure"]) / pc}
                        if last else None,
                        "jumps": [{"type": j.get("type"), "leg": j.get("leg"), "p/p_c": j["pressure"] / pc,
                                   "V/V0": j.get("volume_ratio_before"),
                                   "p_after/p_c": j.get("pressure_after", float("nan")) / pc,
                                   "V_after/V0": j.get("volume_ratio_after")} for j in cyc["jumps"]]}
    sp = results.get("spectroscopy")
    if sp:
        row["Q"] = sp["Q"]
    return row


def probe(name: str) -> dict:
    """What one Newton iteration of case ``name`` costs: the mesh (dofs), one tangent assembly,
    one MUMPS LDLᵀ factorisation (time, MUMPS's own memory INFOG(22) in MB, peak RSS).  For a
    case too large to run here, these give what the whole run would take."""
    import resource

    from petsc4py import PETSc

    from fem_shells.run import build_model

    text, scene_text = CASES[name]
    scene = resolve(apply_overrides(_flatten_sections(tomllib.loads(scene_text)), []))
    t0 = time.perf_counter()
    model = build_model(scene)
    t_setup = time.perf_counter() - t0
    dofs = model.space.dofmap.index_map.size_global * model.space.dofmap.index_map_bs
    print(f"{name}: {dofs} dofs, setup {t_setup:.1f} s", flush=True)
    t0 = time.perf_counter()
    K = model.assemble_jacobian()
    t_assemble = time.perf_counter() - t0
    print(f"{name}: assembly {t_assemble:.1f} s", flush=True)
    ksp = PETSc.KSP().create(model.comm)
    ksp.setOperators(K)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("cholesky")
    pc.setFactorSolverType("mumps")
    t0 = time.perf_counter()
    ksp.setUp()
    t_factor = time.perf_counter() - t0
    F = pc.getFactorMatrix()
    row = {"case": name + "_probe", "what": text, "dofs": dofs, "setup_s": round(t_setup, 1),
           "assembly_s": round(t_assemble, 1), "ldlt_s": round(t_factor, 1),
           "mumps_MB": int(F.getMumpsInfog(22)), "factor_entries": int(F.getMumpsInfog(29)),
           "peak_rss_MB": int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}
    ksp.destroy()
    K.destroy()
    return row


NOTES = """## The large runs

- `gamma_1e5` **finished** (table above): 104 622 dofs, mesh.size = auto = 0.059;
  equilibrium at p_c/2 in 2 steps, 3 + 3 Newton iterations, p = 632.456, V/V0 = 0.993695;
  buckling: the base-state LDLᵀ (negative count 0) and the two tangents of dK/dp, then
  one Krylov–Schur solve about the automatic shift (11 restarts, 57 pairs converged of
  nev = 8 + 39 = 47, max backward error 3e-12, no fallback), and the classification.
  Result: the whole l = 17 multiplet, 35 = 2l + 1 modes at 0.9937 p_c, l-fraction 0.998,
  no warning, no NaN (measured at machine load 30–54: the wall times are upper bounds).
- `gamma_1e6` **finished** (2026-12-17, table above): at the resolution the code itself
  demands (mesh.size = auto = λ_c/6 = 0.033) **327 918 dofs**; equilibrium at p_c/2 in 2
  steps, 3 + 3 Newton iterations (542 s), p = 2000, V/V0 = 0.998002; buckling: the
  whole l = 31 multiplet, **63 = 2l + 1 modes at 0.99884–0.99890 p_c**, l-fractions
  0.997, no warning, no NaN, 6.5 GB peak RSS. The exact bifurcation of the uniform branch
  is l = 31 at 0.99789 p_c (`theory.uniform_bifurcation_levels`; the unloaded sphere's
  level 0.99657): the linearisation about p_c/2 lands 1·10⁻³ above it, where at γ = 10⁵ it
  was 2·10⁻⁴ (0.9937 against 0.99354). Wall 6830 s, of which about 25 min paused while
  the test suite ran and the rest shared with 1–3 other jobs: about 1 h of CPU. The
  probe (table above, measured at load 30–54) had projected 3 h for the equilibrium
  alone at that load.
- `deflation_0.5` (16 470 dofs, volume control 1 → 0.5 in 25 steps of 0.02, plain
  Newton stepping at fixed V, no continuation): 4–5 Newton iterations a step down to
  V/V0 = 0.60, then cutbacks; at V/V0 = 0.5223 (p = 5.2 p_c) Newton fails after 6
  cutbacks (its residual grows from 1e-3 to 1e11 within one attempt) and the run stops
  with exit 3, the last converged state kept, as the table says: a clean stop, not a
  deflation to 0.5. Plain volume stepping cannot pass a fold of V along the branch;
  the deep deflation needs the continuation (`[analysis.path]` or `[analysis.cycle]`
  under volume control): the next case.
- `deflation_0.5_path` (the same sphere and mesh, `[analysis.path]` under volume control,
  `until_volume_ratio = 0.5`, `switch = true`, at most 300 points): **stopped by hand
  after 55 min** (2026-12-17, two or three other runs on the machine) at point 197, arc
  length 1.82, V/V0 = 0.8212, p = 0.2204 p_c, stable, no failure and no NaN: not a
  deflation to 0.5. What it did: the uniform branch to its first critical point, a fold
  at V/V0 = 0.88981, 0.92407 p_c (l = 5; the meshed sphere's imperfect bifurcation), then
  round five more folds of V, each with an l = 3 critical mode, while the single dimple
  grows and the pressure falls: V/V0 = 0.93685 (0.38821 p_c), 0.89421 (0.25188), 0.89616
  (0.25342), 0.82408 (0.22115), 0.82980 (0.22264). Where V falls the path is stable
  (negative count 0), where it rises, from one fold to the next, unstable (count 1). The steps stay short there (ds ≈ 1e-3–5e-3 against ds_max = 0.1).
  Not because of the iteration target: rerun with `target_iterations = 6` (2026-12-17, one
  other job beside it), 33 points in 15 min, most steps converging in 3 iterations (so ds
  doubles), yet past the first fold (located by bisection, which leaves ds at 1e-4) ds grew
  only to 1.3e-3, and 9 steps were taken back by the step guards (a count change > 1, or a secant turned > 26° from the tangent): on the
  sphere the l = 5 (then l = 3) multiplets leave the tangent ill-defined, and a longer step
  lands on a neighbouring branch. A continuation that follows every unstable branch of an
  exactly symmetric shell cannot take long steps there; the deep deflation is the cycle's
  job, which jumps off at each loss of stability and goes on along the stable branch:
  `deflation_0.5_cycle`.
- `deflation_0.5_cycle` (the same sphere and mesh, `[analysis.cycle]` under volume control,
  `v_min = 0.5`, then back up): **the deflation to V/V0 = 0.5 done** (2026-12-17, 167 points
  from V/V0 = 1 to 0.4972, 51 min wall beside 1–3 other jobs), every number finite. At each
  loss of stability it located the fold and jumped at fixed volume by the inertia-controlled
  descent onto a stable state: V/V0 = 0.88981 (the uniform branch's l = 5 fold, 0.9241 →
  0.2486 p_c: the single dimple; potential 26.45 → 16.15), 0.81062 (0.2181 → 0.2180 p_c)
  and 0.50945 (0.19290 → 0.19288 p_c), the last two small jumps between nearby dimple
  states (potential lowered by 1e-4 and 2e-3). The pressure falls from 0.25 to 0.19 p_c
  along the dimpled branch. The reinflation leg began (one more small jump at V/V0 =
  0.53123) and was stopped by the deadline at V/V0 = 0.5325: no row in the table above for
  this case.
- `tetra_a_R50` (four +3 disclinations, core a = R/50, mesh.core_size = 0.01, γ = 5000:
  29 550 dofs): **finished** (2026-12-17, 1913 s wall beside one or two other jobs; two
  earlier attempts were stopped by deadlines inside the ramp). The ramp t = 0 → 1 took 19
  steps with 12 cutbacks, 159 Newton iterations in its converged steps; each of the 12
  failed attempts took 1.5–2 min, up to the 30-iteration limit: most of the time.
  From t = 0.33 on, nearly every full step (1/12) failed and its half converged in 5–8
  iterations; near t ≈ 0.958 steps ending there kept failing while 0.948 → 0.969 converged
  as one step of 27 iterations (then 0.969 → 1 in 5): by the look of it a fold in t. The
  four measured deficits are 3.1403, 3.1400, 3.1418 and 3.1420 (π to 0.05 %), all four cones outward, in two pairs (radial
  excess 0.724 and 0.557 R: only a pair symmetry is left of the tetrahedral one),
  V/V0 = 0.8156 at p = 0, Q_3 = 0.050 the largest harmonic (then Q_4 = 0.016), NaN-free, no
  warning. log.txt now has a line per ramp step and per cutback (it had none until the
  end). A rule that retried a failed step size only after 3 converged steps below it (to
  save the failed attempts) was tried and reverted: here it crept toward the fold at
  t ≈ 0.958 in ever smaller steps (t = 0.9531, 0.9557, 0.9570, 0.9577, … after 28 min) where
  doubling after each success takes it in one step.

## The other hard cases

- **Self-intersection.** There is no contact model: after every converged
  equilibrium step, and at every traced point and every jump landing of a cycle, the
  deformed surface (P1 sub-triangulation of the P2 mesh) is tested for
  self-intersection (`fem_shells/shapes/intersection.py`: a uniform bounding-volume
  grid, then segment–triangle tests); a crossing stops the run (exit 3) with a message
  naming the step, load and place, and the last state without intersection is kept
  (state, pressure, shape.xdmf). Cost: 0.1 s for 1.4k triangles, ~1 s for 12k, ~3 s
  for 48k on this (loaded) machine. Tests: `tests/test_intersection.py`.
- **Snap-through with a large jump.** The stress-free sphere under pressure control
  (`[analysis.cycle]`, γ = 10³, h = 0.6) loses stability near 0.87 p_c, and every
  landing of its jump runs the surface through itself: the cycle stops with exit 3,
  `SelfIntersectionError` in results.json["failure"] (stage, load, points), cycle.csv
  up to the jump and the last traced state without crossing as shape.xdmf
  (`tests/test_intersection.py::test_sphere_cycle_jump_through_itself_stops_with_exit_3`).
  The defected cycle (a stable buckled landing) was not run here (no machine time).
- **Two defects at the minimal distance.** The scene refuses two defects closer than
  2a (geodesic): the rest metric's source of a defect is spread over a cap of geodesic
  radius a (`physics/metric.py`, ρ_a), so at 2a the caps touch and closer they overlap.
  `tests/test_robust_run.py::test_defect_pair_minimal_distance_is_two_cores`: 2a(1 + 1e-9)
  resolves, a core 2e-6 larger is refused naming defects.core (exit 2). The run of
  that scene is the `pair_2a` case: twelve +1 disclinations at the icosahedron's vertices,
  vertex 1 moved to 2a(1 + 1e-9) = 0.2 from vertex 0 (γ = 10³, flat rest curvature, h =
  0.15, 30 390 dofs): **finished** in 295 s (2026-12-17, one other job beside it), NaN-free;
  the ramp took its 12 steps without a cutback (5–6 Newton iterations each, 66 in all),
  energy 0.03154 (bending 84 %), V/V0 = 0.9565 at p = 0. Two warnings, both true: the pair's
  cores leave no annulus between them, so their measured deficits are null (the rest metric
  itself is computed), and the outward seed ended `mixed`: the pair's sites bulge out most
  (+0.20, +0.23 R), a neighbour of the pair goes in (−0.05 R), the rest out (+0.02 to
  +0.18 R). The two touching cores act like one +2 disclination: Q_2 = 0.022 is the largest
  Q_l, where the icosahedral shell has Q_6.
- **Crash safety.** `tests/test_crash_safety.py`: the process kills itself (as kill -9
  would, `tests/scripts/kill_at.py`) half way through a checkpoint's array file, just
  before an atomic rename, or after an XDMF step was written but not committed; then
  `--resume`. The resumed folder holds exactly the files of an uninterrupted run, each
  readable (json, npz, csv, the XDMF and the .h5 it names), with the same path.csv and
  the same displacement at every XDMF step to 1e-9 (2 kills in CI; 5 seeded moments,
  one a wall-clock kill -9 from outside, as the slow test). Found and fixed: the path's
  XDMF series was appended in place, and an .h5 open for writing is corrupt after a
  kill (HDF5 "bad object header"), so `--resume` died; now each step is appended to a
  copy and committed by renaming the .xdmf (`io.append_series_step`), the checkpoint is
  the commit point of a path point, and `--resume` removes cut-short temporaries.
- **Determinism.** `tests/test_determinism.py`: two serial runs of the same scene
  (γ = 10³, equilibrium at p_c/2, 5 buckling modes, spectroscopy) give identical
  results.json numbers and shape arrays, bit for bit; `mpirun -n 2` agrees to
  3e-11 relative (every number; Q_l, W_l measured against Q_0 = 1).
- **Bad input.** `tests/test_bad_input.py` (hypothesis, 40 examples per property,
  ≈ 20 s; runs at 500 and 300 per property found the last two bugs below): any TOML text, any `--set` override, any
  argument list gives exit 0 or a one-line message with exit 2. Found and fixed:
  overflowing shell numbers (R = 1e300), and names or arguments holding newlines or other
  line boundaries (\\x1e): messages now escape every non-printable character.
"""


def write_markdown(rows: list, path: Path) -> None:
    lines = ["# Robustness: hard cases", "",
             "Generated by `benchmarks/robustness.py` (serial, this machine: 2 cores shared with other jobs, so",
             "wall times are upper bounds). Each case is a scene run through `run_scene`; \"NaN-free\" checks",
             "results.json. Rerun one case: `.venv/bin/python benchmarks/robustness.py gamma_1e5`.", "",
             "| case | scene | outcome | dofs | NaN-free | wall (s) | stage times (s) |", "|---|---|---|---|---|---|---|"]
    probes = [r for r in rows if r["case"].endswith("_probe")]
    rows = [r for r in rows if not r["case"].endswith("_probe")]
    for r in rows:
        lines.append(f"| `{r['case']}` | {r['what']} | {r['outcome']} | {r['dofs']} | {r['nan_free']} | "
                     f"{r['wall_s']} | {', '.join(f'{k} {v}' for k, v in r['timings'].items())} |")
    lines.append("")
    if probes:
        lines += ["Probes (`benchmarks/robustness.py CASE_probe`): the cost of one Newton iteration of a case, "
                  "one tangent assembly and one MUMPS LDLᵀ factorisation.", "",
                  "| case | dofs | setup (s) | assembly (s) | LDLᵀ (s) | MUMPS memory (MB) | factor entries | peak RSS (MB) |",
                  "|---|---|---|---|---|---|---|---|"]
        lines += [f"| `{r['case']}` | {r['dofs']} | {r['setup_s']} | {r['assembly_s']} | {r['ldlt_s']} | "
                  f"{r['mumps_MB']} | {r['factor_entries']} | {r['peak_rss_MB']} |" for r in probes]
        lines.append("")
    for r in rows:
        lines.append(f"## `{r['case']}`")
        lines.append("")
        if r.get("outcome", "finished") != "finished":
            lines.append(f"Outcome: {r['outcome']}.")
        if "equilibrium" in r:
            e = r["equilibrium"]
            lines.append(f"Equilibrium: p = {e['pressure']:.6g} ({e['p/p_c']:.4f} p_c), V/V0 = {e['V/V0']:.6f}, "
                         f"{e['newton_iterations']} Newton iterations.")
        if "buckling" in r:
            lines.append("Buckling levels: " + ", ".join(
                f"l = {m['l']} at {m['p/p_c']:.4f} p_c (×{m['multiplicity']}, l-fraction {m['l_fraction']:.2f})"
                for i, m in enumerate(r["buckling"]) if i == 0 or m["l"] != r["buckling"][i - 1]["l"]) + ".")
        if "path" in r:
            pa = r["path"]
            end = pa["end"]
            lines.append(f"Path: {pa['points']} points, stop: {pa['stop']}"
                         + (f", last point V/V0 = {end['V/V0']:.4f}, p = {end['p/p_c']:.4f} p_c" if end else "") + ".")
            for c in pa["critical"]:
                lines.append(f"Critical point: {c['type']} at V/V0 = {c['V/V0']:.5f}, p = {c['p/p_c']:.4f} p_c.")
        if "cycle" in r:
            cy = r["cycle"]
            end = cy["end"]
            lines.append(f"Cycle: {cy['points']} points ({cy['steps_refused']} steps refused by the guards), "
                         f"deepest V/V0 = {cy['min V/V0']:.4f}"
                         + (f", last point V/V0 = {end['V/V0']:.4f}, p = {end['p/p_c']:.4f} p_c" if end else "") + ".")
            for j in cy["jumps"]:
                lines.append(f"Jump ({j['type']}, {'deflation' if j['leg'] == 0 else 'reinflation'}): "
                             f"V/V0 = {j['V/V0']:.5f}, p = {j['p/p_c']:.4f} → {j['p_after/p_c']:.4f} p_c.")
        if "Q" in r:
            lines.append("Q_l (l = 0…8): " + ", ".join(f"{q:.3g}" for q in r["Q"]) + ".")
        for w in r["warnings"]:
            lines.append(f"Warning: {w}")
        lines.append("")
    path.write_text("\n".join(lines) + "\n" + NOTES)


def main(names):
    store = ROOT / "docs" / "robustness.json"
    rows = json.loads(store.read_text()) if store.exists() else []
    if names == ["--markdown"]:   # rewrite docs/robustness.md from the stored rows
        write_markdown(rows, ROOT / "docs" / "robustness.md")
        return
    for name in names or list(CASES):
        print(f"running {name} ...", flush=True)
        row = probe(name.removesuffix("_probe")) if name.endswith("_probe") else run_case(name)
        print(json.dumps(row)[:400], flush=True)
        rows = json.loads(store.read_text()) if store.exists() else []   # other cases may have ended meanwhile
        rows = [r for r in rows if r["case"] != name] + [row]
        rows.sort(key=lambda r: list(CASES).index(r["case"].removesuffix("_probe")))
        store.write_text(json.dumps(rows, indent=1) + "\n")
        write_markdown(rows, ROOT / "docs" / "robustness.md")


if __name__ == "__main__":
    main(sys.argv[1:])
