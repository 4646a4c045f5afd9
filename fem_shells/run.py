"""Run a scene: build only what it asks for, solve, write results as they come.

The pipeline is mesh → shell model (the energy terms the scene names) →
the requested analyses in order (equilibrium, buckling, spectroscopy).
``results.json`` is rewritten atomically after every stage, so a run that
dies keeps everything computed before; ``results.json["computed"]`` lists
what was built and solved, in order.
"""
from __future__ import annotations

import math
import time
from contextlib import contextmanager
from pathlib import Path

from mpi4py import MPI
from rich.progress import Progress

from fem_shells import compat, io
from fem_shells.analyses import buckling  # by module: tests replace buckling.linear_buckling
from fem_shells.analyses.defects import ramp_rest_metric, site_radial_excess
from fem_shells.analyses.metric import measured_deficits, rest_conformal_factor
from fem_shells.analyses.loop import CycleTracer
from fem_shells.analyses.path import PathTracer
from fem_shells.analyses.surface import SelfIntersectionError, SurfaceGuard
from fem_shells.failure import SolverFailure, StageGuard, failure_report
from fem_shells.io.plots import jump_arrow, plot_path
from fem_shells.mesh import sphere_mesh
from fem_shells.options import check_petsc_options, petsc_options_dict
from fem_shells.physics.shell import ShellModel, model_shape_arrays
from fem_shells.scene import Scene, SceneError, to_toml
from fem_shells.shapes.spectroscopy import spectrum_of_mesh
from fem_shells.solvers.buckling import SLEPC_OPTION_PREFIXES, eigen_options
from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.newton import solve_equilibrium


@contextmanager
def _timed(timings: dict, key: str):
    start = time.perf_counter()
    yield
    timings[key] = time.perf_counter() - start


def shell_parameters(scene: Scene):
    return scene.parameters()


def build_model(scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD):
    """Mesh and :class:`~fem_shells.physics.shell.ShellModel` for ``scene``."""
    m = scene["mesh"]
    disclinations = scene.disclinations()
    sites = [d.position for d in disclinations]
    mesh = sphere_mesh(scene["shell"]["radius"], scene.mesh_size, m["degree"], refine_points=sites,
                       core_size=scene.core_size if sites else None, comm=comm, node_points=bool(sites))
    omega = None
    if disclinations:
        d = scene["defects"]
        omega = rest_conformal_factor(mesh, disclinations, d["core"], scene["shell"]["radius"], d["metric"],
                                      d["rest_area_ratio"])
    return ShellModel(mesh, shell_parameters(scene), omega=omega,
                      quadrature_degree=m["quadrature_degree"] or None, element_degree=m["degree"])


def check_stack_support(scene: Scene) -> None:
    """Refuse (SceneError, before anything is written) what the scene asks of a stack that lacks it."""
    if scene.asks("path") and scene["analysis.path"]["corrector"] == "newtonal" and not compat.HAS_SNES_NEWTONAL:
        raise SceneError(f"analysis.path.corrector = 'newtonal': PETSc {compat.petsc_version()} has no SNESNEWTONAL "
                         "(PETSc >= 3.22); use corrector = 'bordered', or the current stack (make setup-current)")


def run_scene(scene: Scene, output: str | Path, petsc_options=(), comm: MPI.Comm = MPI.COMM_WORLD,
              resume: bool = False) -> dict:
    """Run ``scene`` into folder ``output``; return the results dict.

    ``petsc_options``: the command-line words after ``--`` (``["-ksp_type", "preonly"]``;
    ``-snes_*`` options go to the continuation's corrector).  ``resume``: continue the
    path of a killed run in ``output`` from its last checkpoint.
    """
    petsc_options = petsc_options_dict(petsc_options)
    check_petsc_options({k: v for k, v in petsc_options.items() if not k.startswith("snes_")})
    check_stack_support(scene)
    out = Path(output)
    if resume:   # the killed run's folder is kept as it is: the path continues from its checkpoint
        if not (out / "scene.toml").is_file():
            raise SceneError(f"--resume {out}: no scene.toml there; give the folder of a killed run")
        io.remove_temporaries(out, comm)   # atomic writes the kill cut short
    else:
        try:
            io.prepare_output_folder(out, comm)
        except (io.OutputFolderError, OSError) as err:
            raise SceneError(str(err)) from None
    log = io.setup_logging(out / "log.txt" if comm.rank == 0 else None, comm)
    io.write_text_atomic(out / "scene.toml", to_toml(scene), comm)
    derived = scene.derived()
    timings: dict = {}
    computed: list = []
    results = io.Results(out / "results.json", comm,
                         parameters={**scene["shell"], **derived},
                         timings=timings, computed=computed, warnings=[])
    log.info("γ = %.4g, h/R = %.4g, p_c = %.6g", derived["fvk"], derived["aspect_ratio"], derived["p_c_classical"])
    for text in scene.resolution_warnings():
        _warn(results, log, text)
    stage = StageGuard(results, log, out, scene)

    with stage("setup"), _timed(timings, "setup"):
        model = build_model(scene, comm)
    stage.model = model
    computed += ["mesh"] + [f"energy.{k}" for k in model.energy]
    results["mesh"] = {"cells": comm.allreduce(model.mesh.topology.index_map(2).size_local),
                       "dofs": model.space.dofmap.index_map.size_global * model.space.dofmap.index_map_bs}
    log.info("mesh: %d cells, %d dofs", results["mesh"]["cells"], results["mesh"]["dofs"])

    disclinations = scene.disclinations()
    if disclinations:
        results["defects"] = defect_sites(scene, model, disclinations, results, log)
        results.flush()
        with stage("rest_metric"), _timed(timings, "rest_metric"):
            results["defects"]["ramp"] = _ramp(scene, model, disclinations, petsc_options, log)
        computed.append("rest_metric")
        results["defects"]["branch"] = _branch(model, disclinations, scene["defects"]["branch"])
        results.flush()
    if scene.asks("equilibrium"):
        with stage("equilibrium"), _timed(timings, "equilibrium"):
            results["equilibrium"] = _equilibrium(scene, model, petsc_options, log)
        computed.append("equilibrium")
        if disclinations:
            results["defects"]["branch"] = _branch(model, disclinations, scene["defects"]["branch"])
        results.flush()
    if disclinations:
        _check_branch(results, log)
    if scene.asks("path"):
        with stage("path"), _timed(timings, "path"):
            _path(scene, model, out, petsc_options, results, log, resume)
        computed.append("path")
        results.flush()
    if scene.asks("cycle"):
        with stage("cycle"), _timed(timings, "cycle"):
            results["cycle"] = _cycle(scene, model, out, petsc_options, results, log)
        computed.append("cycle")
        results.flush()
    if scene.asks("buckling"):
        with stage("buckling"), _timed(timings, "buckling"):
            results["buckling"], modes, shift_warnings = _buckling(scene, model, petsc_options)
        computed.append("buckling")
        for text in shift_warnings + mode_warnings(results["buckling"]["modes"]):
            _warn(results, log, text)
        pc = derived["p_c_classical"]
        for level in _level_summary(results["buckling"]["modes"]):
            log.info("buckling: l = %d (×%d) at p = %.6g = %.4f p_c", level["l"], level["multiplicity"],
                     level["pressure"], level["pressure"] / pc)
        if scene["output"]["xdmf"] and modes:
            io.write_fields(out / "modes.xdmf", model.mesh, modes, comm)
        results.flush()
    if scene.asks("spectroscopy"):
        with stage("spectroscopy"), _timed(timings, "spectroscopy"):
            results["spectroscopy"] = _spectroscopy(scene, model)
        computed.append("spectroscopy")
        if comm.rank == 0:
            q = results["spectroscopy"]["Q"]
            log.info("spectroscopy: largest Q_l (l > 0) = %.3g at l = %d", max(q[1:]), 1 + q[1:].index(max(q[1:])))
        results.flush()
    if scene["output"]["xdmf"]:
        with stage("output"), _timed(timings, "output"):
            io.write_shape(out, model)
    results.flush()
    log.info("results in %s", out / "results.json")
    return results.data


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


def _equilibrium(scene: Scene, model, petsc_options, log) -> dict:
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
    return {"pressure": res.pressure, "volume": res.volume, "volume_ratio": res.volume_ratio,
            "energy": res.energy, "newton_iterations": res.newton_iterations}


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


def _ramp(scene: Scene, model, disclinations, petsc_options, log) -> dict:
    """Metric ramp ω → tω at p = 0 (see analyses.defects); the steps taken."""
    d, solver = scene["defects"], scene["solver"]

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
            res = ramp_rest_metric(model, disclinations, d["ramp_steps"], d["branch"], d["seed_amplitude"],
                                   petsc_options=petsc_options, progress=progress, rtol=solver["rtol"],
                                   atol=solver["atol"], max_it=solver["max_iterations"])
        except SolverError as err:
            raise SolverFailure(str(err), failure_report("rest_metric", err, parameter=err.load)) from err
    energy = model.energies()
    log.info("rest metric: t = 1 in %d steps (%d cutbacks, %d Newton iterations), energy %.6g",
             len(res.steps), res.cutbacks, res.newton_iterations, energy["total"])
    return {"steps": res.steps, "cutbacks": res.cutbacks, "newton_iterations": res.newton_iterations,
            "energy": energy}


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


def _buckling(scene: Scene, model, petsc_options):
    """Linear buckling about the current equilibrium; without [analysis.equilibrium] that is
    the p = 0 equilibrium (the rest state itself only for a stress-free rest curvature).
    ``onset = "path"``: re-linearised about the path until the level stops moving (the
    model is put back at its base state after). Returns (results, mode functions, warnings)."""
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
            result = buckling.linear_buckling(model, b["modes"], control=control, petsc_options=ksp_options, target=shift)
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
    return out, result.mode_functions, warnings


def _path(scene: Scene, model, out: Path, petsc_options, results, log, resume: bool) -> None:
    """[analysis.path]: the continuation from the current equilibrium (p = 0 without
    [analysis.equilibrium]); path.csv, path.xdmf, checkpoints and path.png in ``out``."""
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
                            lmax_q=lmax_q, xdmf=scene["output"]["xdmf"], results=results, log=log,
                            progress=progress, corrector=settings["corrector"])
        try:   # a SolverError becomes the stage guard's failure report
            summary = tracer.run(resume=resume)
        finally:
            if model.comm.rank == 0 and tracer.points:
                plot_path(tracer.points, tracer.critical, out / "path.png", pressure_scale=tracer.pc)
            tracer.destroy()
    log.info("path: %d points, %d critical points, stop: %s", len(summary["points"]),
             len(summary["critical_points"]), summary["stop"])


def _cycle(scene: Scene, model, out: Path, petsc_options, results, log) -> dict:
    """[analysis.cycle] (:class:`~fem_shells.analyses.loop.CycleTracer`) from the current equilibrium
    (p = 0 without [analysis.equilibrium]); cycle.csv, cycle.xdmf, cycle_jumps.xdmf, cycle.png."""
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


def _spectroscopy(scene: Scene, model) -> dict:
    sp = scene["analysis.spectroscopy"]
    points, cells, displacement = model_shape_arrays(model)
    if model.comm.rank != 0:
        return {}
    return spectrum_of_mesh(points, cells, displacement, lmax=sp["lmax"], estimator=sp["estimator"])
