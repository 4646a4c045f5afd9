"""The stages of ``fem-shells run``, each an object that says when it applies, what state of
the shell it needs and what it leaves, and returns its section of results.json.

:data:`STAGES` is their order (fem_shells.run runs them, each under the one failure guard of
fem_shells.failure, after the mesh and model are built):

==============  ==================================  ==========  ==================
stage           applies when the scene has          needs       leaves
==============  ==================================  ==========  ==================
rest_metric     disclinations ([defects])           current     the ramped shell
equilibrium     [analysis.equilibrium]              current     the equilibrium
path            [analysis.path]                     current     the path's end
cycle           [analysis.cycle]                    current     the cycle's end
knockdown       [analysis.knockdown]                equilibrium its path's end
probe           [analysis.probe]                    equilibrium the mountain pass (F = 0)
buckling        [analysis.buckling]                 equilibrium the state it found
spectroscopy    [analysis.spectroscopy]             current     the state it found
output          [output] xdmf = true                current     the state it found
==============  ==================================  ==========  ==================

"equilibrium" is the state before the first stage that moves the shell on (path, cycle): a
stage that needs it after one of those runs from it, and the state the path or cycle handed
on is put back after it, so the stages after (spectroscopy, shape.xdmf) see the path's end
as before.  So a scene with a path and buckling linearises about the equilibrium, as
docs/architecture.md says, not about the path's end.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from rich.progress import Progress

from fem_shells import io
from fem_shells.analyses import buckling  # by module: tests replace buckling.linear_buckling
from fem_shells.analyses.defects import ramp_rest_metric, site_radial_excess
from fem_shells.analyses.knockdown import knockdown
from fem_shells.analyses.loop import CycleTracer
from fem_shells.analyses.metric import measured_deficits
from fem_shells.analyses.path import PathTracer
from fem_shells.analyses.probe import probe_landscape
from fem_shells.analyses.surface import SelfIntersectionError, SurfaceGuard
from fem_shells.failure import SolverFailure, failure_report
from fem_shells.io.plots import jump_arrow, plot_path
from fem_shells.physics.shell import model_shape_arrays
from fem_shells.scene import Scene
from fem_shells.shapes.spectroscopy import spectrum_of_mesh
from fem_shells.solvers.eigen import SLEPC_OPTION_PREFIXES, eigen_options
from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.newton import solve_equilibrium


@dataclass
class Run:
    """What the stages of one run share: the scene, the model, the output folder, the PETSc
    options (a dict), results.json (:class:`fem_shells.io.Results`), the log, ``resume``."""
    scene: Scene
    model: object
    out: Path
    petsc_options: dict
    results: object
    log: object
    resume: bool = False
    disclinations: list = field(default_factory=list)

    def warn(self, text: str) -> None:
        _warn(self.results, self.log, text)


@dataclass(frozen=True)
class Stage:
    """``name``: the stage (failure reports, timings, results.json["computed"]); ``applies(scene)``;
    ``run(Run)`` returns the results.json section ``section`` (None: no section); ``needs``:
    "current" (the state the stage before left) or "equilibrium" (see the module docstring);
    ``moves``: the stage hands on a new state (its last); ``computed``: listed in
    results.json["computed"]."""
    name: str
    applies: object
    run: object
    section: str | None = None
    needs: str = "current"
    moves: bool = False
    computed: bool = True


def _warn(results, log, text: str) -> None:
    results.data.setdefault("warnings", []).append(text)
    log.warning("%s", text)
    results.flush()


#: a buckling mode whose dominant l carries less of its normal displacement than this is warned about
MIN_L_FRACTION = 0.9


def mode_warnings(modes: list) -> list:
    """Warnings for buckling modes the mesh does not resolve: a low l-fraction (the mode
    is not one spherical harmonic degree) or a completed multiplet that is not 2l+1 fold."""
    out = []
    low = [m for m in modes if m["l_fraction"] < MIN_L_FRACTION]
    if low:
        ls = sorted({m["l"] for m in low})
        out.append(f"buckling: {len(low)} of {len(modes)} modes have an l-fraction below {MIN_L_FRACTION} "
                   f"(min {min(m['l_fraction'] for m in low):.2f}, l = {ls}): the mesh does not resolve "
                   "them; refine mesh.size or use mesh.size = \"auto\"")
    groups = {}
    for m in modes:
        groups.setdefault(m["group"], m)
    last = max(groups) if groups else None
    odd = [(m["l"], m["multiplicity"]) for g, m in groups.items()
           if g != last and m["multiplicity"] != 2 * m["l"] + 1]
    if odd:
        out.append("buckling: multiplets with a multiplicity other than 2l+1 " +
                   ", ".join(f"(l = {l}: {k})" for l, k in odd) +
                   ": split by the mesh, or mixed levels; refine mesh.size")
    return out


def _level_summary(modes: list) -> list:
    """One entry per multiplet (first mode of each consecutive run of equal l)."""
    return [m for i, m in enumerate(modes) if i == 0 or m["l"] != modes[i - 1]["l"]]


def defect_sites(scene: Scene, model, disclinations, results=None, log=None) -> dict:
    """results.json["defects"]: each site's position, charge, prescribed and measured deficit
    (Gauss–Bonnet on the discrete rest metric, see analyses.metric.measured_deficits; null,
    with a warning, for a core too close to another to be measured alone, and then the total
    is null too)."""
    measured = measured_deficits(model.omega, disclinations, scene["defects"]["core"], scene["shell"]["radius"])
    sites = [{"position": [float(c) for c in d.position], "charge": float(d.angle_deficit * 3 / math.pi),
              "deficit": float(d.angle_deficit), "measured_deficit": None if m is None else float(m)}
             for d, m in zip(disclinations, measured)]
    unmeasured = [k for k, m in enumerate(measured) if m is None]
    if unmeasured and results is not None:
        _warn(results, log, f"defects {unmeasured} are closer than 2.1 defects.core = "
              f"{2.1 * scene['defects']['core']:.4g} to another: no annulus between the cores, so their "
              f"measured_deficit (and total_deficit) is null; the rest metric itself is computed")
    return {"layout": scene["defects"]["layout"], "metric": scene["defects"]["metric"], "sites": sites,
            "total_deficit": None if unmeasured else float(sum(measured))}


def ramp_scene_metric(model, scene, progress=None, petsc_options=None):
    """Ramp the rest metric of ``model`` (ω the full conformal factor) in at p = 0 with the
    scene's [defects] ramp and seed and its [solver] tolerances: the rest_metric stage's ramp,
    which the demos share; ``progress(record)`` per ramp step.  Returns the ramp's
    :class:`~fem_shells.solvers.newton.ParameterPathResult`."""
    d, solver = scene["defects"], scene["solver"]
    return ramp_rest_metric(model, scene.disclinations(), d["ramp_steps"], d["branch"], d["seed_amplitude"],
                            petsc_options=petsc_options, progress=progress, rtol=solver["rtol"],
                            atol=solver["atol"], max_it=solver["max_iterations"])


def _rest_metric(run: Run) -> dict:
    """With defects: results.json["defects"] (the sites and their measured deficits, written
    first), then the metric ramp ω → tω at p = 0 (see analyses.defects; its steps in
    "ramp") and the branch reached ("branch"; warned about unless an equilibrium follows,
    which records and checks its own)."""
    scene, model, disclinations, log = run.scene, run.model, run.disclinations, run.log
    run.results["defects"] = defect_sites(scene, model, disclinations, run.results, log)
    run.results.flush()

    def progress(record):
        if record.get("cutback"):
            log.info("rest metric: step %d to t = %.6g failed, retrying t = %.6g",
                     record["step"], record["parameter"], record["retry_parameter"])
        elif record.get("converged"):
            log.info("rest metric: step %d, t = %.6g, %d Newton iterations",
                     record["step"], record["parameter"], record["newton_iterations"])
            bar.update(task, completed=record["parameter"], description=f"rest metric, t = {record['parameter']:.4g}")

    with Progress(disable=model.comm.rank != 0, transient=True) as bar:
        task = bar.add_task("rest metric", total=1.0)
        try:
            res = ramp_scene_metric(model, run.scene, progress, run.petsc_options)
        except SolverError as err:
            raise SolverFailure(str(err), failure_report("rest_metric", err, parameter=err.load)) from err
    energy = model.energies()
    log.info("rest metric: t = 1 in %d steps (%d cutbacks, %d Newton iterations), energy %.6g",
             len(res.steps), res.cutbacks, res.newton_iterations, energy["total"])
    defects = run.results["defects"]
    defects["ramp"] = {"steps": res.steps, "cutbacks": res.cutbacks, "newton_iterations": res.newton_iterations,
                       "energy": energy}
    defects["branch"] = _branch(model, disclinations, scene["defects"]["branch"])
    if not scene.asks("equilibrium"):
        _check_branch(run.results, log)
    return defects


def _branch(model, disclinations, requested: str = "none") -> dict:
    """Which way the defects went: per site the radial displacement minus its mean (> 0: out).
    ``side``: "outward"/"inward" when every site agrees, else "mixed"; ``requested``: the seed asked for."""
    sites = site_radial_excess(model, disclinations)
    side = "outward" if all(v > 0 for v in sites) else "inward" if all(v < 0 for v in sites) else "mixed"
    return {"radial_excess": sum(sites) / len(sites), "site_radial_excess": sites, "side": side,
            "requested": requested}


def _check_branch(results, log) -> None:
    """Warn when the run did not end on the branch its seed asked for."""
    b = results["defects"]["branch"]
    if b["requested"] != "none" and b["side"] != b["requested"]:
        _warn(results, log, f"defects.branch = {b['requested']!r} asked for, the run ended {b['side']} "
                            f"(site radial excess {', '.join(f'{v:.3g}' for v in b['site_radial_excess'])}); "
                            "see docs/theory.md, Branches, for where the inward branch exists")


def _equilibrium(run: Run) -> dict:
    """[analysis.equilibrium]: Newton with load stepping to the scene's pressure (or volume),
    every converged step checked for self-intersection; results.json["equilibrium"]."""
    scene, model, petsc_options, log = run.scene, run.model, run.petsc_options, run.log
    eq, control = scene["analysis.equilibrium"], scene["load"]["control"]
    target = {}
    if control == "pressure":
        target["pressure"] = eq["pressure"] or eq["pressure_ratio"] * scene.derived()["p_c_classical"]
    else:
        target["volume_ratio"] = eq["volume_ratio"]
    solver = scene["solver"]

    guard = SurfaceGuard(model)

    def progress(record):
        if record.get("converged"):
            guard.check(step=record["step"], load=record["load"])
            log.info("equilibrium step %d: load %.6g, %d Newton iterations", record["step"], record["load"],
                     record["newton_iterations"])
            bar.update(task, advance=1, description=f"equilibrium, load {record['load']:.5g}")

    with Progress(disable=model.comm.rank != 0, transient=True) as bar:
        task = bar.add_task("equilibrium", total=eq["steps"])
        res = solve_equilibrium(model, steps=eq["steps"], petsc_options=petsc_options,
                                rtol=solver["rtol"], atol=solver["atol"], max_it=solver["max_iterations"],
                                progress=progress, **target)
    log.info("equilibrium: p = %.6g, V/V0 = %.6f, %d Newton iterations",
             res.pressure, res.volume_ratio, res.newton_iterations)
    if run.disclinations:
        run.results["defects"]["branch"] = _branch(model, run.disclinations, scene["defects"]["branch"])
        _check_branch(run.results, log)
    return {"pressure": res.pressure, "volume": res.volume, "volume_ratio": res.volume_ratio,
            "energy": res.energy, "newton_iterations": res.newton_iterations}


def _path(run: Run) -> dict:
    """[analysis.path]: the continuation from the current equilibrium (p = 0 without
    [analysis.equilibrium]); path.csv, path.xdmf, checkpoints and path.png in ``out``;
    results.json["path"], also written as the path goes.  The model is left at the path's end."""
    scene, model, out, petsc_options, log, resume = run.scene, run.model, run.out, run.petsc_options, run.log, \
        run.resume
    if not scene.asks("equilibrium") and not resume:
        solve_equilibrium(model, pressure=0.0, steps=1, petsc_options=petsc_options)
    settings = scene["analysis.path"]
    lmax_q = scene["analysis.spectroscopy"]["lmax"] if scene.asks("spectroscopy") else None
    with Progress(disable=model.comm.rank != 0, transient=True) as bar:
        task = bar.add_task("path", total=settings["max_steps"])

        def progress(rec):
            bar.update(task, completed=rec["step"],
                       description=f"path: p/p_c = {rec['pressure_ratio']:.4f}, V/V0 = {rec['volume_ratio']:.4f}")

        tracer = PathTracer(model, settings, out, control=scene["load"]["control"],
                            pressure_scale=scene.derived()["p_c_classical"], petsc_options=petsc_options,
                            lmax_q=lmax_q, xdmf=scene["output"]["xdmf"], results=run.results, log=log,
                            progress=progress, corrector=settings["corrector"])
        try:   # a SolverError becomes the stage guard's failure report
            summary = tracer.run(resume=resume)
        finally:
            if model.comm.rank == 0 and tracer.points:
                plot_path(tracer.points, tracer.critical, out / "path.png", pressure_scale=tracer.pc)
            tracer.destroy()
    log.info("path: %d points, %d critical points, stop: %s", len(summary["points"]),
             len(summary["critical_points"]), summary["stop"])
    return summary


def _cycle(run: Run) -> dict:
    """[analysis.cycle] (:class:`~fem_shells.analyses.loop.CycleTracer`) from the current equilibrium
    (p = 0 without [analysis.equilibrium]); cycle.csv, cycle.xdmf, cycle_jumps.xdmf, cycle.png;
    results.json["cycle"].  The model is left at the cycle's end."""
    scene, model, out, petsc_options, log = run.scene, run.model, run.out, run.petsc_options, run.log
    if not scene.asks("equilibrium"):
        solve_equilibrium(model, pressure=0.0, steps=1, petsc_options=petsc_options)
    pc = scene.derived()["p_c_classical"]
    lmax_q = scene["analysis.spectroscopy"]["lmax"] if scene.asks("spectroscopy") else None
    cycle = CycleTracer(model, scene, out, petsc_options=petsc_options, lmax_q=lmax_q, xdmf=scene["output"]["xdmf"],
                        log=log)
    try:
        res = cycle.run()
    except (SolverError, SelfIntersectionError) as err:
        raise SolverFailure(str(err), failure_report("cycle", err, points=len(cycle.points))) from err
    finally:
        if model.comm.rank == 0 and cycle.points:
            plot_path(cycle.points, [], out / "cycle.png", pressure_scale=pc)
    if model.comm.rank == 0 and cycle.points:
        plot_path(cycle.points, [], out / "cycle.png", pressure_scale=pc,
                  jumps=[jump_arrow(j) for j in res["jumps"]])
    if scene["output"]["xdmf"] and cycle.jump_states:
        funcs = []
        for i, (before, after) in enumerate(cycle.jump_states):
            before.name, after.name = f"jump{i}_before", f"jump{i}_after"
            funcs += [before, after]
        io.write_fields(out / "cycle_jumps.xdmf", model.mesh, funcs, model.comm)
    res["points"] = cycle.points
    cycle.destroy()
    return res


def _knockdown(run: Run) -> dict:
    """[analysis.knockdown] (:func:`~fem_shells.analyses.knockdown.knockdown`) from the equilibrium
    (p = 0 without [analysis.equilibrium]): knockdown.csv, knockdown.xdmf, knockdown.png;
    results.json["knockdown"], the first critical point of the pressure-controlled path."""
    scene, model, out, log = run.scene, run.model, run.out, run.log
    if not scene.asks("equilibrium") and not run.resume:
        solve_equilibrium(model, pressure=0.0, steps=1, petsc_options=run.petsc_options)
    section, pc = scene["analysis.knockdown"], scene.derived()["p_c_classical"]
    with Progress(disable=model.comm.rank != 0, transient=True) as bar:
        task = bar.add_task("knockdown", total=section["until_pressure_ratio"])

        def progress(rec):
            bar.update(task, completed=max(rec["pressure_ratio"], 0.0),
                       description=f"knockdown: p/p_c = {rec['pressure_ratio']:.4f}")

        res = knockdown(model, section, out, pc, petsc_options=run.petsc_options, xdmf=scene["output"]["xdmf"],
                        log=log, progress=progress, resume=run.resume)
    if model.comm.rank == 0 and res["points"]:
        plot_path(res["points"], [res["critical_point"]] if res["found"] else [], out / "knockdown.png",
                  pressure_scale=pc)
    if res["found"]:
        log.info("knockdown: %s at p = %.6g = %.5f p_c (l = %d, V/V0 = %.6f)", res["type"], res["pressure"],
                 res["ratio"], res["l"], res["volume_ratio"])
    else:
        run.warn(f"knockdown: no critical point up to p/p_c = {section['until_pressure_ratio']:g} "
                 f"(stop: {res['stop']}); raise analysis.knockdown.until_pressure_ratio or max_steps")
    return res


def _probe(run: Run) -> dict:
    """[analysis.probe] (:func:`~fem_shells.analyses.probe.probe_landscape`) from the equilibrium:
    Newton to p0, then F(d) by arc length to F = 0; probe.csv, probe-checkpoint* (``--resume``
    continues from it); results.json["probe"]."""
    scene, model, log = run.scene, run.model, run.log
    section = scene["analysis.probe"]
    with Progress(disable=model.comm.rank != 0, transient=True) as bar:
        task = bar.add_task("probe", total=section["max_steps"])

        def progress(row):
            bar.update(task, completed=row["step"],
                       description=f"probe: d = {row['displacement']:.4g}, F = {row['force']:.4g}")

        try:
            return probe_landscape(model, section, run.out, petsc_options=run.petsc_options, log=log,
                                   progress=progress, resume=run.resume)
        except SolverError as err:
            raise SolverFailure(str(err), failure_report("probe", err)) from err


def _buckling(run: Run) -> dict:
    """Linear buckling about the equilibrium (the stage needs it: a path or cycle before has
    its state put aside); without [analysis.equilibrium] that is the p = 0 equilibrium (the
    rest state itself only for a stress-free rest curvature).  ``onset = "path"``:
    re-linearised about the path until the level stops moving (the model is put back at its
    base state after).  Warns of modes the mesh does not resolve, logs the levels, writes
    modes.xdmf; returns results.json["buckling"]."""
    scene, model, petsc_options = run.scene, run.model, run.petsc_options
    ksp_options = {k: v for k, v in petsc_options.items() if not k.startswith(SLEPC_OPTION_PREFIXES)}
    if not scene.asks("equilibrium"):
        solve_equilibrium(model, pressure=0.0, steps=1, petsc_options=ksp_options)

    b, control = scene["analysis.buckling"], scene["load"]["control"]
    warnings = []
    with eigen_options("fem_shells_buckling_", petsc_options):  # the prefix linear_buckling's EPS uses
        if b["onset"] == "path":
            result = buckling.buckling_onset(model, b["modes"], control=control, rtol=b["onset_rtol"],
                                             max_iterations=b["onset_iterations"], petsc_options=ksp_options)
        else:
            shift = b["shift_ratio"] * model.params.critical_pressure - float(model.pressure.value) \
                if b["shift_ratio"] else None      # Δp about the base state
            if shift is not None and shift <= 0:   # a volume-controlled base above it (known only now)
                warnings.append(f"analysis.buckling.shift_ratio = {b['shift_ratio']:g} lies at or below the "
                                f"base state's p/p_c = {float(model.pressure.value) / model.params.critical_pressure:.6g}; "
                                "the automatic shift was used instead")
                shift = None
            result = buckling.linear_buckling(model, b["modes"], control=control, petsc_options=ksp_options,
                                              target=shift)
    if b["onset"] == "linearised" and len(result.levels) < b["modes"]:   # a path onset keeps its last multiplet
        raise SolverError(f"the eigensolver gave {len(result.levels)} buckling modes of the {b['modes']} asked "
                          "(too few converged pairs above the base pressure)",
                          load=result.levels[-1]["pressure"] if result.levels else None)
    solve = result.solve
    out = {"modes": result.levels, "onset": b["onset"], "base_pressure": result.pressure0,
           "negative_count": solve["negative_count"], "negative_count_from": solve["negative_count_from"],
           "eigensolves": solve["eigensolves"], "shift_probe": solve["shift_probe"],
           "max_backward_error": solve["max_backward_error"]}
    if b["onset"] == "path":   # base state = where the run started; each step's count in "iterations"
        first = solve["iterations"][0]
        out.update(base_pressure=first["pressure"], negative_count=first["negative_count"],
                   iterations=solve["iterations"], onset_rtol=solve["rtol"])
    for text in warnings + mode_warnings(out["modes"]):
        run.warn(text)
    pc = scene.derived()["p_c_classical"]
    for level in _level_summary(out["modes"]):
        run.log.info("buckling: l = %d (×%d) at p = %.6g = %.4f p_c", level["l"], level["multiplicity"],
                     level["pressure"], level["pressure"] / pc)
    if scene["output"]["xdmf"] and result.mode_functions:
        io.write_fields(run.out / "modes.xdmf", model.mesh, result.mode_functions, model.comm)
    return out


def _spectroscopy(run: Run) -> dict:
    """[analysis.spectroscopy]: Q_l and W_l of the current shape (the path's or cycle's end, if
    one ran); results.json["spectroscopy"] (empty on ranks > 0)."""
    model, sp = run.model, run.scene["analysis.spectroscopy"]
    points, cells, displacement = model_shape_arrays(model)
    if model.comm.rank != 0:
        return {}
    res = spectrum_of_mesh(points, cells, displacement, lmax=sp["lmax"], estimator=sp["estimator"])
    q = res["Q"]
    run.log.info("spectroscopy: largest Q_l (l > 0) = %.3g at l = %d", max(q[1:]), 1 + q[1:].index(max(q[1:])))
    return res


def _output(run: Run) -> None:
    """[output] xdmf: shape.xdmf of the final state."""
    io.write_shape(run.out, run.model)


#: the stages in the order they run
STAGES = (
    Stage("rest_metric", lambda scene: bool(scene.disclinations()), _rest_metric, section="defects"),
    Stage("equilibrium", lambda scene: scene.asks("equilibrium"), _equilibrium, section="equilibrium"),
    Stage("path", lambda scene: scene.asks("path"), _path, section="path", moves=True),
    Stage("cycle", lambda scene: scene.asks("cycle"), _cycle, section="cycle", moves=True),
    Stage("knockdown", lambda scene: scene.asks("knockdown"), _knockdown, section="knockdown",
          needs="equilibrium", moves=True),
    Stage("probe", lambda scene: scene.asks("probe"), _probe, section="probe", needs="equilibrium", moves=True),
    Stage("buckling", lambda scene: scene.asks("buckling"), _buckling, section="buckling", needs="equilibrium"),
    Stage("spectroscopy", lambda scene: scene.asks("spectroscopy"),
          lambda run: _spectroscopy(run), section="spectroscopy"),   # looked up per run: tests replace it
    Stage("output", lambda scene: scene["output"]["xdmf"], _output, computed=False),
)
