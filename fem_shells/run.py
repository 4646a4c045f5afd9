"""Run a scene: build only what it asks for, solve, write results as they come.

The pipeline is mesh → shell model (the energy terms the scene names) →
the requested analyses in order (equilibrium, buckling, spectroscopy).
``results.json`` is rewritten atomically after every stage, so a run that
dies keeps everything computed before; ``results.json["computed"]`` lists
what was built and solved, in order.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from pathlib import Path

from mpi4py import MPI

from fem_shells import io
from fem_shells.scene import Scene, SceneError, to_toml


class SolverFailure(RuntimeError):
    """A solver gave up; the message says where and why, results so far are on disk.

    ``report`` holds the stage, step, load, last converged state and residual history.
    """

    def __init__(self, message: str, report: dict):
        super().__init__(message)
        self.report = report


@contextmanager
def _timed(timings: dict, key: str):
    start = time.perf_counter()
    yield
    timings[key] = time.perf_counter() - start


def shell_parameters(scene: Scene):
    return scene.parameters()


def build_model(scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD):
    """Mesh and :class:`~fem_shells.physics.shell.ShellModel` for ``scene``."""
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.shell import ShellModel

    m = scene["mesh"]
    disclinations = scene.disclinations()
    sites = [d.position for d in disclinations]
    mesh = sphere_mesh(scene["shell"]["radius"], scene.mesh_size, m["degree"], refine_points=sites,
                       core_size=scene.core_size if sites else None, comm=comm, node_points=bool(sites))
    omega = None
    if disclinations:
        from fem_shells.analyses.metric import rest_conformal_factor

        d = scene["defects"]
        omega = rest_conformal_factor(mesh, disclinations, d["core"], scene["shell"]["radius"], d["metric"],
                                      d["rest_area_ratio"])
    return ShellModel(mesh, shell_parameters(scene), omega=omega,
                      quadrature_degree=m["quadrature_degree"] or None, element_degree=m["degree"])


def check_petsc_options(options: dict) -> None:
    """Refuse, before any work, PETSc options that a solver like the run's rejects or never reads.

    KSP/PC/MUMPS options are tried on a KSP like the linear solvers' (preonly + LU/MUMPS
    by default), SLEPc's (``eps_*``, ``st_*``, ...) on an EPS like the buckling one; a
    misspelt name is one that PETSc never queried (SceneError names it).
    """
    from fem_shells.solvers.buckling import SLEPC_OPTION_PREFIXES
    from fem_shells.solvers.linear import DEFAULT_LU

    slepc = {k: v for k, v in options.items() if k.startswith(SLEPC_OPTION_PREFIXES)}
    ksp = {k: v for k, v in options.items() if k not in slepc}
    _check_options(ksp, DEFAULT_LU, _trial_ksp, "PETSc", "the linear solver (KSP/PC/MUMPS options only)")
    if slepc:
        _check_options(slepc, {}, _trial_eps, "SLEPc", "the eigensolver (EPS/ST options)")


def _trial_ksp(prefix: str):
    """A 2×2 KSP solve under ``prefix`` (the options' first reader); returns what to destroy."""
    from petsc4py import PETSc

    A = PETSc.Mat().createAIJ([2, 2], nnz=1, comm=MPI.COMM_SELF)
    A.setValue(0, 0, 1.0)
    A.setValue(1, 1, 1.0)
    A.assemble()
    ksp = PETSc.KSP().create(MPI.COMM_SELF)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setFromOptions()
    b, x = A.createVecs()
    b.set(1.0)
    ksp.solve(b, x)
    return [ksp, A, b, x]


def _trial_eps(prefix: str):
    """A 4×4 shift-and-invert EPS solve under ``prefix``; returns what to destroy."""
    from petsc4py import PETSc
    from slepc4py import SLEPc

    A = PETSc.Mat().createAIJ([4, 4], nnz=1, comm=MPI.COMM_SELF)
    for i in range(4):
        A.setValue(i, i, float(i + 1))
    A.assemble()
    eps = SLEPc.EPS().create(MPI.COMM_SELF)
    eps.setOperators(A)
    eps.setProblemType(SLEPc.EPS.ProblemType.NHEP)
    eps.setDimensions(nev=1, ncv=3)
    eps.getST().setType(SLEPc.ST.Type.SINVERT)
    eps.setOptionsPrefix(prefix)
    eps.setFromOptions()
    eps.solve()
    return [eps, A]


def _check_options(options: dict, defaults: dict, trial, library: str, reader: str) -> None:
    """Put ``options`` (over ``defaults``) under a scratch prefix, run ``trial(prefix)`` (a
    small solve by the solver that reads them) and refuse the options it rejects or never read."""
    from petsc4py import PETSc

    from fem_shells import compat

    prefix = "fem_shells_check_"
    db = PETSc.Options()
    for key, value in {**defaults, **options}.items():
        db[prefix + key] = value
    made = []
    try:
        made = trial(prefix)
        unused = [key for key in options if not compat.petsc_option_used(prefix + key)]
    except PETSc.Error as err:
        given = " ".join(f"-{k} {v}".strip() for k, v in options.items())
        raise SceneError(f"{library} options after '--' ({given}): rejected by {library} (error {err.ierr}); "
                         "check the spelling and the value") from None
    finally:
        for obj in made:
            obj.destroy()
        for key in {**defaults, **options}:
            db.delValue(prefix + key)
    if unused:
        raise SceneError(f"{library} options after '--': {' '.join('-' + k for k in unused)} not recognised by "
                         f"{reader}; check the spelling")


def check_stack_support(scene: Scene) -> None:
    """Refuse (SceneError, before anything is written) what the scene asks of a stack that lacks it."""
    from fem_shells import compat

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
    petsc_options = _petsc_dict(petsc_options)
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
    stage = _StageGuard(results, log, out, scene)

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
            _write_shape(out, model)
    results.flush()
    log.info("results in %s", out / "results.json")
    return results.data


class _StageGuard:
    """``with stage("name"):`` runs one stage of a run; any failure in it (a SolverError,
    a singular matrix, a PETSc error, too few eigenpairs, a refused base state) is
    written to ``results.json["failure"]`` (stage, reason, step, load, last converged
    state, residual history) with the last state's shape, logged (with its traceback, in
    log.txt only) and raised as :class:`SolverFailure` (exit status 3).  Bad input
    (SceneError) passes through unchanged.  New stages get this by using it."""

    def __init__(self, results, log, out, scene):
        self.results, self.log, self.out, self.scene, self.model = results, log, out, scene, None
        self.name = None

    def __call__(self, name):
        self.name = name
        return self

    def __enter__(self):
        return self

    def __exit__(self, kind, err, tb):
        if err is None or isinstance(err, SceneError) or not isinstance(err, Exception):
            return False
        # a stage that made its own report (SolverFailure) keeps it; anything else gets one here
        report = err.report if isinstance(err, SolverFailure) else failure_report(self.name, err)
        report.setdefault("stage", self.name)
        report.setdefault("reason", report.get("message", str(err)))
        self.results["failure"] = report
        self.log.error("%s failed: %s", self.name, report["reason"])
        _traceback_to_log_file(self.log, f"{self.name} failure", (kind, err, tb))
        if self.model is not None and self.scene["output"]["xdmf"] and self.name != "output":
            try:  # the last converged state, to look at or restart from
                _write_shape(self.out, self.model)
            except Exception as write_err:  # noqa: BLE001 (the failure report is already on disk)
                self.log.error("could not write the last state: %s", write_err)
        if isinstance(err, SolverFailure):
            return False
        raise SolverFailure(f"{self.name}: {report['reason']}", report) from err


def _traceback_to_log_file(log, what: str, exc_info) -> None:
    """The traceback goes to log.txt only (for developers), never to the console."""
    import logging
    import traceback

    text = "".join(traceback.format_exception(*exc_info))
    for handler in log.handlers:
        if isinstance(handler, logging.FileHandler):
            handler.stream.write(f"traceback of the {what} (for developers):\n{text}")
            handler.flush()


def failure_report(stage: str, err: BaseException, **extra) -> dict:
    """results.json["failure"]: stage, reason, and for a SolverError its step, load, history;
    ``extra`` fields (e.g. ``parameter``, ``points``) are added."""
    from fem_shells.solvers.errors import SolverError

    reason = str(err) if isinstance(err, SolverError) else f"{type(err).__name__}: {err}"
    report = {"stage": stage, "reason": reason, "message": reason, "step": None, "load": None,
              "last_converged": None, "history": []}
    report.update(step=getattr(err, "step", None), load=getattr(err, "load", None))
    if isinstance(err, SolverError):
        report.update(last_converged=err.last_good, history=err.history)
    report.update(extra)
    return report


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


def _write_shape(out: Path, model) -> None:
    """``shape.xdmf`` (+ ``shape.bp`` with ADIOS2): the reference mesh and the P2 field "displacement"
    (warp by it in ParaView)."""
    u = model.displacement()
    u.name = "displacement"
    io.write_fields(out / "shape.xdmf", model.mesh, [u], model.comm)


def _equilibrium(scene: Scene, model, petsc_options, log) -> dict:
    from rich.progress import Progress

    from fem_shells.solvers.newton import solve_equilibrium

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


class SelfIntersectionError(RuntimeError):
    """The deformed surface passes through itself (the model has no contact); ``step``, ``load``."""

    def __init__(self, message, step=None, load=None):
        super().__init__(message)
        self.step, self.load = step, load


class SurfaceGuard:
    """Stops a run whose deformed surface intersects itself, keeping the last good state.

    ``check(step, load)`` after each converged state: the P1 sub-triangulation of the
    deformed mesh (gathered on rank 0) is tested with
    :func:`fem_shells.shapes.intersection.self_intersections`; a clean state is
    remembered, an intersecting one is replaced by the last clean state (state and
    pressure) and :class:`SelfIntersectionError` says where and at which load."""

    def __init__(self, model):
        self.model = model
        self._keep()

    def _keep(self):
        self.good = (self.model.state.x.array.copy(), float(self.model.pressure.value))

    def crossing(self):
        """(number of crossing triangle pairs, a point near the first) of the current state, or None."""
        from fem_shells import compat
        from fem_shells.shapes.intersection import p1_triangles, self_intersections

        model = self.model
        points, cells, disp = model_shape_arrays(model)
        found = None
        if model.comm.rank == 0:
            tri = p1_triangles(cells, compat.geometry_degree(model.mesh))
            pairs = self_intersections(points + disp, tri)
            if len(pairs):
                where = (points + disp)[tri[pairs[0, 0]]].mean(axis=0)
                found = (len(pairs), [round(float(c), 6) for c in where])
        return model.comm.bcast(found, root=0)

    def restore(self):
        """Put the model back at the last state without intersection."""
        self.model.state.x.array[:] = self.good[0]
        self.model.state.x.scatter_forward()
        self.model.pressure.value = self.good[1]

    def check(self, step=None, load=None):
        found = self.crossing()
        if found is None:
            self._keep()
            return
        model = self.model
        state = (float(model.pressure.value), model.volume() / model.reference_volume)
        self.restore()
        raise SelfIntersectionError(
            f"the deformed surface intersects itself at step {step}, load {load:.6g} (p = {state[0]:.6g}, "
            f"V/V0 = {state[1]:.6g}): {found[0]} triangle pairs cross, the first near {found[1]}; the model "
            f"has no contact, so the run stops; the last state without intersection is kept "
            f"(p = {self.good[1]:.6g})", step=step, load=load)


def defect_sites(scene: Scene, model, disclinations, results=None, log=None) -> dict:
    """results.json["defects"]: each site's position, charge, prescribed and measured deficit
    (Gauss–Bonnet on the discrete rest metric, see analyses.metric.measured_deficits; null,
    with a warning, for a core too close to another to be measured alone, and then the total
    is null too)."""
    import math

    from fem_shells.analyses.metric import measured_deficits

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
    from rich.progress import Progress

    from fem_shells.analyses.defects import ramp_rest_metric
    from fem_shells.solvers.errors import SolverError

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
    from fem_shells.analyses.defects import site_radial_excess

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
    from fem_shells.analyses.buckling import buckling_onset, linear_buckling
    from fem_shells.solvers.buckling import SLEPC_OPTION_PREFIXES, eigen_options
    from fem_shells.solvers.errors import SolverError
    from fem_shells.solvers.newton import solve_equilibrium

    ksp_options = {k: v for k, v in petsc_options.items() if not k.startswith(SLEPC_OPTION_PREFIXES)}
    if not scene.asks("equilibrium"):
        solve_equilibrium(model, pressure=0.0, steps=1, petsc_options=ksp_options)

    b, control = scene["analysis.buckling"], scene["load"]["control"]
    warnings = []
    with eigen_options("fem_shells_buckling_", petsc_options):  # the prefix linear_buckling's EPS uses
        if b["onset"] == "path":
            result = buckling_onset(model, b["modes"], control=control, rtol=b["onset_rtol"],
                                    max_iterations=b["onset_iterations"], petsc_options=ksp_options)
        else:
            shift = b["shift_ratio"] * model.params.critical_pressure - float(model.pressure.value) \
                if b["shift_ratio"] else None      # Δp about the base state
            if shift is not None and shift <= 0:   # a volume-controlled base above it (known only now)
                warnings.append(f"analysis.buckling.shift_ratio = {b['shift_ratio']:g} lies at or below the "
                                f"base state's p/p_c = {float(model.pressure.value) / model.params.critical_pressure:.6g}; "
                                "the automatic shift was used instead")
                shift = None
            result = linear_buckling(model, b["modes"], control=control, petsc_options=ksp_options, target=shift)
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
    from rich.progress import Progress

    from fem_shells.analyses.path import PathTracer
    from fem_shells.io.plots import plot_path
    from fem_shells.solvers.newton import solve_equilibrium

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
    """[analysis.cycle]: load to p_max and unload to 0 under pressure control, or deflate to v_min and
    reinflate to the start's volume under volume control ([load] control), jumping where the branch
    loses stability (analyses/cycle.py); cycle.csv, cycle.xdmf, cycle_jumps.xdmf, cycle.png."""
    from fem_shells.analyses.cycle import run_cycle
    from fem_shells.analyses.path import PathTracer, cycle_settings
    from fem_shells.io.plots import jump_arrow, plot_path
    from fem_shells.solvers.errors import SolverError
    from fem_shells.solvers.newton import solve_equilibrium

    if not scene.asks("equilibrium"):
        solve_equilibrium(model, pressure=0.0, steps=1, petsc_options=petsc_options)
    c, pc = scene["analysis.cycle"], scene.derived()["p_c_classical"]
    control = scene["load"]["control"]
    v_start = model.volume() / model.reference_volume
    settings = cycle_settings(c, pc)
    lmax_q = scene["analysis.spectroscopy"]["lmax"] if scene.asks("spectroscopy") else None
    tracer = PathTracer(model, settings, out, control=control, pressure_scale=pc, petsc_options=petsc_options,
                        lmax_q=lmax_q, xdmf=scene["output"]["xdmf"], log=log, name="cycle")
    tracer._write_csv([], "w")
    jump_states = []
    guard, crossed = SurfaceGuard(model), []

    def emit(pt, leg):
        tracer.branch = leg
        tracer._emit(pt)
        guard.check(step=len(tracer.points) - 1, load=pt.pressure)

    def admissible(volume_ratio):
        """A jump's landing must not pass through itself (no contact): V > 0 and no crossing."""
        found = guard.crossing() if volume_ratio > 0 else (0, None)
        if found is not None:
            crossed.append((volume_ratio, found))
        return found is None

    def on_jump(entry, before):
        crossed.clear()   # refused landings of a jump that then found a good one
        jump_states.append((tracer.problem.displacement_of(before), model.displacement()))
        log.info("cycle: jump (%s) from p = %.6g = %.4f p_c, V/V0 = %.5f to p = %.6g, V/V0 = %.5f; potential "
                 "%.6g -> %.6g", entry["type"], entry["pressure"], entry["pressure"] / pc, entry["volume_ratio_before"],
                 entry["pressure_after"], entry["volume_ratio_after"], entry["potential_before"],
                 entry["potential_after"])

    try:
        res = run_cycle(tracer.cont, p_max=c["p_max"] or 1.5 * pc, amplitude=c["amplitude"], emit=emit,
                        on_critical=tracer.jump_directions, on_jump=on_jump, max_steps=c["max_steps"],
                        locate_tol=settings["locate_tol"], admissible=admissible, log=log, v_min=c["v_min"],
                        v_max=v_start, legs=2 if c["unload"] else 1)
    except SolverError as err:
        if crossed:   # every landing the jump found went through the surface
            guard.restore()
            err = SelfIntersectionError(
                f"the jump at p = {err.load or float('nan'):.6g} runs the surface through itself (landings at V/V0 = "
                f"{', '.join(f'{v:.4g}' for v, _ in crossed)}, none without crossing); the model has no contact, "
                f"so the cycle stops; the last traced state without intersection is kept (p = {guard.good[1]:.6g})",
                step=len(tracer.points), load=err.load)
        raise SolverFailure(str(err), failure_report("cycle", err, points=len(tracer.points))) from err
    finally:
        if model.comm.rank == 0 and tracer.points:
            plot_path(tracer.points, [], out / "cycle.png", pressure_scale=pc)
    for j in res["jumps"]:
        j["pressure_ratio"] = j["pressure"] / pc
    for key in ("upper_jump_pressure", "lower_jump_pressure", "hysteresis"):
        res[key + "_ratio"] = res[key] / pc if res[key] is not None else None
    for j in res["jumps"]:
        j["pressure_after_ratio"] = j["pressure_after"] / pc
    if model.comm.rank == 0 and tracer.points:
        plot_path(tracer.points, [], out / "cycle.png", pressure_scale=pc,
                  jumps=[jump_arrow(j) for j in res["jumps"]])
    if scene["output"]["xdmf"] and jump_states:
        funcs = []
        for i, (before, after) in enumerate(jump_states):
            before.name, after.name = f"jump{i}_before", f"jump{i}_after"
            funcs += [before, after]
        io.write_fields(out / "cycle_jumps.xdmf", model.mesh, funcs, model.comm)
    res["points"] = tracer.points
    tracer.destroy()
    return res


def _spectroscopy(scene: Scene, model) -> dict:
    from fem_shells.shapes.spectroscopy import spectrum_of_mesh

    sp = scene["analysis.spectroscopy"]
    points, cells, displacement = model_shape_arrays(model)
    if model.comm.rank != 0:
        return {}
    return spectrum_of_mesh(points, cells, displacement, lmax=sp["lmax"], estimator=sp["estimator"])


def model_shape_arrays(model):
    """Reference nodes, cells (gmsh/dolfinx order) and nodal displacement, gathered on rank 0."""
    import numpy as np

    mesh, comm = model.mesh, model.comm
    u = model.displacement()
    nloc = mesh.geometry.index_map().size_local
    x = mesh.geometry.x[:nloc]
    gnodes = mesh.geometry.index_map().local_to_global(np.arange(len(mesh.geometry.x), dtype=np.int32))
    ncells = mesh.topology.index_map(2).size_local
    dofmap = _geometry_dofmap(mesh)
    cells = gnodes[dofmap[:ncells]]
    # displacement at geometry nodes: P2 on a P2 mesh shares the node set; evaluate by interpolation
    disp = _values_at_geometry_nodes(u, mesh)[:nloc]
    start = mesh.geometry.index_map().local_range[0]
    parts = comm.gather((start, x, disp, cells), root=0)
    if comm.rank != 0:
        return None, None, None
    n = sum(len(p[1]) for p in parts)
    X, D = np.zeros((n, 3)), np.zeros((n, 3))
    for s, xx, dd, _ in parts:
        X[s:s + len(xx)], D[s:s + len(dd)] = xx, dd
    return X, np.vstack([p[3] for p in parts]), D


def _geometry_dofmap(mesh):
    """(cells, nodes per cell) array of local geometry node indices."""
    from fem_shells import compat

    return compat.geometry_dofmap(mesh)


def _values_at_geometry_nodes(u, mesh):
    """u evaluated at every (local) geometry node, by interpolating into a space with those nodes."""
    import dolfinx
    import numpy as np

    from fem_shells import compat

    degree = compat.geometry_degree(mesh)
    V = compat.lagrange_space(mesh, degree, 3)
    w = dolfinx.fem.Function(V)
    w.interpolate(u)
    # map geometry nodes to dofs of V cell by cell (both use the same local node layout)
    gdofs = _geometry_dofmap(mesh)
    vdofs = compat.cell_dofs(V)
    values = np.zeros((len(mesh.geometry.x), 3))
    arr = w.x.array.reshape(-1, 3)
    values[gdofs.ravel()] = arr[vdofs.ravel()]
    return values


def _petsc_dict(options) -> dict:
    """['-ksp_type', 'preonly', '-pc_type', 'lu'] → {'ksp_type': 'preonly', 'pc_type': 'lu'}."""
    out, key = {}, None
    for item in options:
        if item.startswith("-") and not _is_number(item):
            key = item.lstrip("-")
            out[key] = ""
        elif key is not None:
            out[key] = item
            key = None
        else:
            raise SceneError(f"PETSc option {item!r}: expected -name [value]")
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False
