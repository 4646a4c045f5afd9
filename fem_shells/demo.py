"""The Platonic demos' driver: a defected shell through its loop, with pictures and a summary.

:func:`platonic_demo` does what ``fem-shells run`` does with a defected scene (mesh, rest
metric ω, metric ramp, then ``[analysis.cycle]`` or ``[analysis.path]``) but keeps every
converged state (:func:`fem_shells.analyses.loop.trace_loop`) to render the shell at numbered
states afterwards. It is five public steps, which the literate demos/icosahedron.py runs one
notebook cell each: :func:`demo_scene` (load, print γ, h/R, R/a, p_c), :func:`demo_model` (mesh
and ω), :func:`demo_ramp` (the metric ramped in at p = 0), :func:`demo_loop` (trace_loop with a
progress bar), :func:`demo_report` (jumps, fingerprint, Landau picture, pictures). It prints a
short summary and writes into ``out``:

* ``loop.png``: P–V loop with numbered states and jumps, Q_l and |W_l| along the loop;
* ``landau.png``: the Landau picture (:mod:`fem_shells.analyses.landau`): the solid's mode
  amplitudes against pressure, the single-mode expansion fitted to the loading branch and
  its predicted snap, the amplitude of the modes outside the solid's set along the loop;
* ``states.png``: the shell at the numbered states coloured by the stretching and by the
  bending energy density (log scale; serial runs only: the render needs the whole mesh);
* ``summary.json``: jumps (p/p_c), the numbered states, the final W_l beside the ideal
  solid's and the fingerprint (W at the lowest even l where the solid's Q_l is non-zero), and
  the Landau picture's numbers ("landau").
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from fem_shells import io
from fem_shells.analyses.defects import branch_indicator
from fem_shells.analyses.equilibrium import energy_densities
from fem_shells.analyses.landau import ONSET_RATIO, expansion_curves, landau_picture
from fem_shells.analyses.loop import trace_loop
from fem_shells.io.plots import jump_arrow, plot_landau, plot_loop, render_states
from fem_shells.run import build_model
from fem_shells.scene import load_scene
from fem_shells.stages import ramp_scene_metric
from fem_shells.shapes.platonic import solid_spectrum

#: the ideal solid's Q_l below this is a zero of its symmetry (round-off: 1e-16; the fingerprint l
#: is the first above; the tetrahedron's smallest non-zero even one is Q_4 = 8e-4)
SOLID_Q_ZERO = 1e-8


def argv_overrides(argv) -> list[str]:
    """The ``KEY=VALUE`` arguments of a demo's command line (e.g. ``mesh.size=0.2``), which
    override its scene; options (``-…``) are not among them."""
    return [a for a in argv[1:] if "=" in a and not a.startswith("-")]


def fingerprint_l(solid: str, lmax: int = 12) -> int:
    """The lowest even l > 0 at which ``solid``'s Q_l does not vanish (6 for the icosahedral
    solids, 4 for the octahedral and tetrahedral ones; W_l of odd l vanishes identically)."""
    q = solid_spectrum(solid, "surface", lmax=lmax)["Q"]
    return min(l for l in range(2, lmax + 1, 2) if q[l] > SOLID_Q_ZERO)


def numbered_states(points, jumps, count: int = 8) -> list:
    """Indices of up to ``count`` states to look at: the first and last points, the last
    point before and the first after every jump, the highest pressure, the rest spread
    evenly along the loop."""
    n = len(points)
    keep = {0, n - 1, int(np.argmax([p["pressure"] for p in points]))}
    for j in jumps:
        keep |= {j["index_before"], min(j["index_after"], n - 1)}
    for i in np.linspace(0, n - 1, count).round().astype(int):
        if len(keep) >= count:
            break
        if all(abs(int(i) - k) > max(n // (2 * count), 1) for k in keep):
            keep.add(int(i))
    return sorted(keep)[:max(count, len(keep))]


def defected_model(scene, comm: MPI.Comm = MPI.COMM_WORLD, progress=None):
    """The shell of a defected ``scene`` as ``fem-shells run`` has it before its analyses: the
    mesh and model (:func:`fem_shells.run.build_model`), the rest metric ramped in at p = 0
    (:func:`fem_shells.stages.ramp_scene_metric`); ``progress(record)`` per ramp step.  Returns (model, the ramp's
    result)."""
    model = build_model(scene, comm)
    return model, ramp_scene_metric(model, scene, progress)


# ---------------------------------------------------------------------------
# the steps of a Platonic demo: scene, model (mesh and ω), ramp, loop, report.
# platonic_demo runs them in order; demos/icosahedron.py runs them one cell each.
# ---------------------------------------------------------------------------
_COLUMNS = (TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn())


def _say(comm):
    return print if comm.rank == 0 else (lambda *a, **k: None)


def demo_scene(scene_path, solid: str, out, overrides=(), comm: MPI.Comm = MPI.COMM_WORLD):
    """Step 1: load ``scene_path`` with ``overrides``, make ``out`` and its log; print γ, h/R, R/a
    and p_c.  Returns (scene, log)."""
    out = Path(out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    log = io.setup_logging(out / "log.txt" if comm.rank == 0 else None, comm)
    scene = load_scene(scene_path, overrides)
    derived = scene.derived()
    _say(comm)(f"{solid} shell: γ = {derived['fvk']:.4g}, h/R = {derived['aspect_ratio']:.3g}, "
               f"R/a = {derived['lattice_ratio']:.3g}, p_c = 4√(κY)/R² = {derived['p_c_classical']:.4g}")
    return scene, log


def demo_model(scene, comm: MPI.Comm = MPI.COMM_WORLD):
    """Step 2: the mesh (refined at the cores, the defects mesh nodes) and the ShellModel with
    the rest metric's ω (:func:`fem_shells.run.build_model`), behind a spinner."""
    with Progress(*_COLUMNS, disable=comm.rank != 0, transient=True) as bar:
        bar.add_task("mesh and rest metric ω", total=None)
        return build_model(scene, comm)


def demo_ramp(model, scene, comm: MPI.Comm = MPI.COMM_WORLD):
    """Step 3: ramp the rest metric in at p = 0 (:func:`fem_shells.stages.ramp_scene_metric`) with a progress bar;
    print the mesh's cells and the ramp's steps.  Returns the ramp's result."""
    t0 = time.perf_counter()
    with Progress(*_COLUMNS, disable=comm.rank != 0, transient=True) as bar:
        task = bar.add_task("rest metric ramp", total=1.0)

        def ramp_progress(record):
            if record.get("converged"):
                bar.update(task, completed=record["parameter"],
                           description=f"rest metric ramp, t = {record['parameter']:.3g}")

        ramp = ramp_scene_metric(model, scene, ramp_progress)
    cells = comm.allreduce(model.mesh.topology.index_map(2).size_local)
    _say(comm)(f"mesh {cells} cells; rest metric ramped in {len(ramp.steps)} steps "
               f"({ramp.newton_iterations} Newton iterations), {time.perf_counter() - t0:.0f} s")
    return ramp


def demo_loop(model, scene, solid: str, out, log=None, comm: MPI.Comm = MPI.COMM_WORLD):
    """Step 4: the scene's loop (``[analysis.cycle]`` or ``[analysis.path]``) by the run's own
    :func:`fem_shells.analyses.loop.trace_loop`, with a progress bar showing the leg, p/p_c, V/V0
    and the solid's fingerprint W_l; print the points and the time, and why the loop stopped
    early if it did (``loop.summary["failure"]``).  Returns the :class:`Loop`."""
    say = _say(comm)
    lw = fingerprint_l(solid)
    t1 = time.perf_counter()
    with Progress(*_COLUMNS, disable=comm.rank != 0, transient=True) as bar:
        task = bar.add_task("loop", total=None)

        def on_point(rec):
            leg = ("unloading" if rec["leg"] else "loading") if scene.asks("cycle") else "path"
            bar.update(task, advance=1, description=f"{leg}: p/p_c = {rec['pressure_ratio']:+.3f}, "
                       f"V/V0 = {rec['volume_ratio']:.4f}, W_{lw} = {_fmt(rec['W'][lw])}")

        loop = trace_loop(model, scene, Path(out), on_point=on_point, log=log)
    say(f"loop: {len(loop.points)} points in {time.perf_counter() - t1:.0f} s")
    if loop.summary.get("failure"):
        say(f"the loop stopped early: {loop.summary['failure']}")
    return loop


def demo_report(model, scene, solid: str, loop, out, small: bool = False, states: int | None = None,
                wall_seconds: dict | None = None, comm: MPI.Comm = MPI.COMM_WORLD) -> dict:
    """Step 5: read the loop: the jumps in units of p_c, the final W_l beside the ideal
    ``solid``'s (:func:`fem_shells.shapes.platonic.solid_spectrum`) and the fingerprint, the
    Landau picture; write loop.png, landau.png, states.png (serial) and summary.json into
    ``out`` and print the summary.  Returns the summary dict."""
    out = Path(out)
    say = _say(comm)
    derived = scene.derived()
    pc = derived["p_c_classical"]
    lw = fingerprint_l(solid)
    disclinations = scene.disclinations()
    cells = comm.allreduce(model.mesh.topology.index_map(2).size_local)
    failure = loop.summary.get("failure")
    ideal = solid_spectrum(solid, "surface", lmax=12)
    final = loop.points[-1]
    landau = landau_picture(loop.points, loop.jumps, [l for l, q in enumerate(ideal["Q"]) if q > SOLID_Q_ZERO],
                            pressure_scale=pc)
    numbered = numbered_states(loop.points, loop.jumps, states or (3 if small else 8))
    jumps = [{"type": j["type"], "leg": "loading" if j["leg"] == 0 else "unloading",
              "pressure_ratio": j["pressure"] / pc, "pressure_after_ratio": j["pressure_after"] / pc,
              "volume_ratio_before": j["volume_ratio_before"],
              "volume_ratio_after": j["volume_ratio_after"], "l": j.get("l")} for j in loop.jumps]
    summary = {"solid": solid, "parameters": {k: derived[k] for k in ("fvk", "aspect_ratio", "lattice_ratio",
                                                                      "p_c_classical")},
               "cells": cells, "points": len(loop.points), "jumps": jumps,
               "branch_radial_excess": branch_indicator(model, disclinations),
               "numbered": [{"n": n, "index": i, "pressure_ratio": loop.points[i]["pressure_ratio"],
                             "volume_ratio": loop.points[i]["volume_ratio"], "stable": loop.points[i]["stable"],
                             f"W{lw}": loop.points[i]["W"][lw]} for n, i in enumerate(numbered, 1)],
               "final": {"pressure_ratio": final["pressure_ratio"], "volume_ratio": final["volume_ratio"],
                         "Q": final["Q"], "W": final["W"]},
               "ideal": {"Q": list(ideal["Q"]), "W": list(ideal["W"])},
               "fingerprint": {"l": lw, "W": final["W"][lw], "ideal": ideal["W"][lw],
                               "ratio": (final["W"][lw] / ideal["W"][lw]) if final["W"][lw] is not None else None},
               "landau": {k: v for k, v in landau.items() if k != "amplitudes"},
               "wall_seconds": dict(wall_seconds or {}), "failure": failure}

    if comm.rank == 0:
        plot_loop(loop.points, numbered, out / "loop.png", pc,
                  jumps=[jump_arrow(j) for j in loop.jumps],
                  title=f"{solid} shell, γ = {derived['fvk']:.4g}, R/a = {derived['lattice_ratio']:.3g}")
        plot_landau(landau, loop.points, out / "landau.png", curves=expansion_curves(landau), jumps=loop.jumps,
                    title=f"{solid} shell: the Landau picture")
    if comm.size == 1:
        panels = []
        for n, i in enumerate(numbered, 1):
            loop.restore(i)
            rho = energy_densities(model)
            u = model.displacement()
            p = loop.points[i]
            panels.append((f"({n}) p/p_c = {p['pressure_ratio']:.2f}, V/V0 = {p['volume_ratio']:.3f}", u,
                           {"stretching": rho["stretching"], "bending": rho["bending"]}))
        render_states(panels, out / "states.png", title=f"{solid} shell: energy density per reference area")
        loop.restore(len(loop.points) - 1)
    io.write_json_atomic(out / "summary.json", summary, comm)

    for j in jumps:
        say(f"jump ({j['leg']}, {j['type']}{', l = ' + str(j['l']) if j['l'] else ''}): "
            f"p/p_c {j['pressure_ratio']:.4f} -> {j['pressure_after_ratio']:.4f}, "
            f"V/V0 {j['volume_ratio_before']:.4f} -> {j['volume_ratio_after']:.4f}")
    if not jumps:
        say("no jump along this loop")
    say(f"final state: p/p_c = {final['pressure_ratio']:.4f}, V/V0 = {final['volume_ratio']:.4f}")
    say("       l " + "".join(f"{l:>9d}" for l in range(2, 13)))
    say("shell W_l" + "".join(f"{_fmt(final['W'][l]):>9}" for l in range(2, 13)))
    say(f"{solid[:9]:>9}" + "".join(f"{_fmt(ideal['W'][l]):>9}" for l in range(2, 13)))
    fp = summary["fingerprint"]
    say(f"fingerprint: W_{lw} = {_fmt(fp['W'])}, {solid} {fp['ideal']:+.4f}"
        + (f" (ratio {fp['ratio']:.3f})" if fp["ratio"] is not None else ""))
    _say_landau(say, landau)
    say(f"wrote {out / 'loop.png'}, {out / 'landau.png'}" + (f", {out / 'states.png'}" if comm.size == 1 else "")
        + f" and {out / 'summary.json'}")
    return summary


def platonic_demo(scene_path, solid: str, out, overrides=(), small: bool = False, states: int | None = None,
                  comm: MPI.Comm = MPI.COMM_WORLD) -> dict:
    """Run the defected ``scene_path`` through its loop; compare the final shape with ``solid``:
    :func:`demo_scene`, :func:`demo_model`, :func:`demo_ramp`, :func:`demo_loop`,
    :func:`demo_report` in order.

    Returns the summary dict (also written to ``out/summary.json``); its "failure" is None, or
    why the loop ended early (a solver failure: the pictures show the points so far)."""
    scene, log = demo_scene(scene_path, solid, out, overrides, comm)
    t0 = time.perf_counter()
    model = demo_model(scene, comm)
    demo_ramp(model, scene, comm)
    t1 = time.perf_counter()
    loop = demo_loop(model, scene, solid, out, log, comm)
    return demo_report(model, scene, solid, loop, out, small, states,
                       {"setup_and_ramp": t1 - t0, "loop": time.perf_counter() - t1}, comm)


def _say_landau(say, landau: dict) -> None:
    """Print the Landau picture's verdicts: the symmetry the cubic invariant selects, the
    fitted expansion's predicted snap, the modes outside the solid's set at each jump."""
    d, w = landau["dominant_l"], landau["W_dominant"]
    say(f"Landau: dominant mode l = {d}; W_{d} at the branch maximum {_fmt(w['branch_maximum'])}, "
        f"extrema of W_{d} over all l = {d} shapes {w['extrema'][0]:+.4f} / {w['extrema'][1]:+.4f}")
    bm = landau["branch_maximum"]["pressure"]
    for name in ("cubic", "quartic"):
        fit = landau[name]
        if fit is None:
            say(f"  {name} expansion: too few points to fit")
        elif fit["fold"] is None:
            say(f"  {name} expansion (fitted to p <= {landau['fit_fraction']:.2g} of the maximum): no fold")
        elif fit["fold_error"] is None:
            say(f"  {name} expansion (fitted to p <= {landau['fit_fraction']:.2g} of the maximum): predicted "
                f"snap p/p_c = {fit['fold']['pressure']:.4f}; the traced branch has no maximum before its end "
                f"({bm:.4f})")
        else:
            say(f"  {name} expansion (fitted to p <= {landau['fit_fraction']:.2g} of the maximum): predicted "
                f"snap p/p_c = {fit['fold']['pressure']:.4f}, branch maximum {bm:.4f} "
                f"({100 * fit['fold_error']:+.1f} %)")
    onset = landau["symmetry_breaking_onset"]
    if onset:
        say(f"  modes outside the solid's set exceed {100 * ONSET_RATIO:.0f} % of A_{d} from p/p_c = "
            f"{onset['pressure']:.4f} on (mode coupling; {onset['ratio_at_start']:.1e} at the start)")
    for j in landau["jumps"]:
        s0, s1 = j["symmetry_breaking"]
        say(f"  jump at p/p_c = {j['pressure']:.4f}: modes outside the solid's set S = {s0:.2e} -> {s1:.2e}")


def _fmt(w) -> str:
    return "undef." if w is None or (isinstance(w, float) and math.isnan(w)) else f"{w:+.4f}"

