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
    from fem_shells.physics.shell import ShellParameters

    s = scene["shell"]
    return ShellParameters(radius=s["radius"], young=s["young"], poisson=s["poisson"], bending=scene.bending,
                           rest_curvature=s["rest_curvature"],
                           rest_mean_curvature=s["rest_mean_curvature"] or None,
                           bending_model=s["bending_model"])


def build_model(scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD):
    """Mesh and :class:`~fem_shells.physics.shell.ShellModel` for ``scene``."""
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.shell import ShellModel

    m = scene["mesh"]
    disclinations = scene.disclinations()
    sites = [d.position for d in disclinations]
    mesh = sphere_mesh(scene["shell"]["radius"], m["size"], m["degree"], refine_points=sites,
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
    """Refuse, before any work, PETSc options that a KSP like the run's rejects or never reads.

    The options go to the linear solvers (KSP preonly + LU/MUMPS by default); a
    misspelt name is one that PETSc never queried (SceneError names it).
    """
    from petsc4py import PETSc

    from fem_shells import compat
    from fem_shells.solvers.linear import DEFAULT_LU

    prefix = "fem_shells_check_"
    db = PETSc.Options()
    for key, value in {**DEFAULT_LU, **options}.items():
        db[prefix + key] = value
    A = PETSc.Mat().createAIJ([2, 2], nnz=1, comm=MPI.COMM_SELF)
    A.setValue(0, 0, 1.0)
    A.setValue(1, 1, 1.0)
    A.assemble()
    ksp = PETSc.KSP().create(MPI.COMM_SELF)
    try:
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(A)
        ksp.setFromOptions()
        b, x = A.createVecs()
        b.set(1.0)
        ksp.solve(b, x)
        unused = [key for key in options if not compat.petsc_option_used(prefix + key)]
    except PETSc.Error as err:
        given = " ".join(f"-{k} {v}".strip() for k, v in options.items())
        raise SceneError(f"PETSc options after '--' ({given}): rejected by PETSc (error {err.ierr}); "
                         "check the spelling and the value") from None
    finally:
        ksp.destroy()
        A.destroy()
        for key in {**DEFAULT_LU, **options}:
            db.delValue(prefix + key)
    if unused:
        raise SceneError(f"PETSc options after '--': {' '.join('-' + k for k in unused)} not recognised by "
                         "the linear solver (KSP/PC/MUMPS options only); check the spelling")


def run_scene(scene: Scene, output: str | Path, petsc_options=(), comm: MPI.Comm = MPI.COMM_WORLD) -> dict:
    """Run ``scene`` into folder ``output``; return the results dict.

    ``petsc_options``: the command-line words after ``--`` (``["-ksp_type", "preonly"]``).
    """
    petsc_options = _petsc_dict(petsc_options)
    check_petsc_options(petsc_options)
    out = Path(output)
    if out.exists() and not out.is_dir():
        raise SceneError(f"-o {out}: exists and is not a folder; give a folder for the results")
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    log = io.setup_logging(out / "log.txt" if comm.rank == 0 else None, comm)
    io.write_text_atomic(out / "scene.toml", to_toml(scene), comm)
    derived = scene.derived()
    timings: dict = {}
    computed: list = []
    results = io.Results(out / "results.json", comm,
                         parameters={**scene["shell"], **derived},
                         timings=timings, computed=computed)
    log.info("γ = %.4g, h/R = %.4g, p_c = %.6g", derived["fvk"], derived["aspect_ratio"], derived["p_c_classical"])

    with _timed(timings, "setup"):
        model = build_model(scene, comm)
    computed += ["mesh"] + [f"energy.{k}" for k in model.energy]
    results["mesh"] = {"cells": comm.allreduce(model.mesh.topology.index_map(2).size_local),
                       "dofs": model.space.dofmap.index_map.size_global * model.space.dofmap.index_map_bs}
    log.info("mesh: %d cells, %d dofs", results["mesh"]["cells"], results["mesh"]["dofs"])

    disclinations = scene.disclinations()
    if disclinations:
        results["defects"] = defect_sites(scene, model, disclinations)
        results.flush()
        try:
            with _timed(timings, "rest_metric"):
                results["defects"]["ramp"] = _ramp(scene, model, disclinations, petsc_options, log)
        except SolverFailure as failure:
            results["failure"] = failure.report
            if scene["output"]["xdmf"]:
                _write_shape(out, model)
            log.error("%s", failure)
            raise
        computed.append("rest_metric")
        results["defects"]["branch"] = _branch(model, disclinations)
        results.flush()
    if scene.asks("equilibrium"):
        try:
            with _timed(timings, "equilibrium"):
                results["equilibrium"] = _equilibrium(scene, model, petsc_options, log)
        except SolverFailure as failure:
            results["failure"] = failure.report
            if scene["output"]["xdmf"]:  # the last converged state, to look at or restart from
                _write_shape(out, model)
            log.error("%s", failure)
            raise
        computed.append("equilibrium")
        if disclinations:
            results["defects"]["branch"] = _branch(model, disclinations)
        results.flush()
    if scene.asks("buckling"):
        with _timed(timings, "buckling"):
            results["buckling"], modes = _buckling(scene, model, petsc_options)
        computed.append("buckling")
        pc = derived["p_c_classical"]
        for level in _level_summary(results["buckling"]["modes"]):
            log.info("buckling: l = %d (×%d) at p = %.6g = %.4f p_c", level["l"], level["multiplicity"],
                     level["pressure"], level["pressure"] / pc)
        if scene["output"]["xdmf"] and modes:
            io.write_xdmf(out / "modes.xdmf", model.mesh, modes, comm)
        results.flush()
    if scene.asks("spectroscopy"):
        with _timed(timings, "spectroscopy"):
            results["spectroscopy"] = _spectroscopy(scene, model)
        computed.append("spectroscopy")
        if comm.rank == 0:
            q = results["spectroscopy"]["Q"]
            log.info("spectroscopy: largest Q_l (l > 0) = %.3g at l = %d", max(q[1:]), 1 + q[1:].index(max(q[1:])))
        results.flush()
    if scene["output"]["xdmf"]:
        with _timed(timings, "output"):
            _write_shape(out, model)
    results.flush()
    log.info("results in %s", out / "results.json")
    return results.data


def _level_summary(modes: list) -> list:
    """One entry per multiplet (first mode of each consecutive run of equal l)."""
    return [m for i, m in enumerate(modes) if i == 0 or m["l"] != modes[i - 1]["l"]]


def _write_shape(out: Path, model) -> None:
    """``shape.xdmf``: the reference mesh and the P2 field "displacement" (warp by it in ParaView)."""
    u = model.displacement()
    u.name = "displacement"
    io.write_xdmf(out / "shape.xdmf", model.mesh, [u], model.comm)


def _equilibrium(scene: Scene, model, petsc_options, log) -> dict:
    from rich.progress import Progress

    from fem_shells.solvers.errors import SolverError
    from fem_shells.solvers.newton import solve_equilibrium

    eq, control = scene["analysis.equilibrium"], scene["load"]["control"]
    target = {}
    if control == "pressure":
        target["pressure"] = eq["pressure"] or eq["pressure_ratio"] * scene.derived()["p_c_classical"]
    else:
        target["volume_ratio"] = eq["volume_ratio"]
    solver = scene["solver"]

    def progress(record):
        if record.get("converged"):
            bar.update(task, advance=1, description=f"equilibrium, load {record['load']:.5g}")

    with Progress(disable=model.comm.rank != 0, transient=True) as bar:
        task = bar.add_task("equilibrium", total=eq["steps"])
        try:
            res = solve_equilibrium(model, steps=eq["steps"], petsc_options=petsc_options,
                                    rtol=solver["rtol"], atol=solver["atol"], max_it=solver["max_iterations"],
                                    progress=progress, **target)
        except SolverError as err:
            report = {"stage": "equilibrium", "message": str(err), "step": err.step, "load": err.load,
                      "last_converged": err.last_good, "history": err.history}
            raise SolverFailure(str(err), report) from err
    log.info("equilibrium: p = %.6g, V/V0 = %.6f, %d Newton iterations",
             res.pressure, res.volume_ratio, res.newton_iterations)
    return {"pressure": res.pressure, "volume": res.volume, "volume_ratio": res.volume_ratio,
            "energy": res.energy, "newton_iterations": res.newton_iterations}


def defect_sites(scene: Scene, model, disclinations) -> dict:
    """results.json["defects"]: each site's position, charge, prescribed and measured deficit
    (Gauss–Bonnet on the discrete rest metric, see analyses.metric.measured_deficits)."""
    import math

    from fem_shells.analyses.metric import measured_deficits

    measured = measured_deficits(model.omega, disclinations, scene["defects"]["core"], scene["shell"]["radius"])
    sites = [{"position": [float(c) for c in d.position], "charge": float(d.angle_deficit * 3 / math.pi),
              "deficit": float(d.angle_deficit), "measured_deficit": float(m)}
             for d, m in zip(disclinations, measured)]
    return {"layout": scene["defects"]["layout"], "metric": scene["defects"]["metric"], "sites": sites,
            "total_deficit": float(sum(measured))}


def _ramp(scene: Scene, model, disclinations, petsc_options, log) -> dict:
    """Metric ramp ω → tω at p = 0 (see analyses.defects); the steps taken."""
    from rich.progress import Progress

    from fem_shells.analyses.defects import ramp_rest_metric
    from fem_shells.solvers.errors import SolverError

    d, solver = scene["defects"], scene["solver"]

    def progress(record):
        if record.get("converged"):
            bar.update(task, completed=record["parameter"], description=f"rest metric, t = {record['parameter']:.4g}")

    with Progress(disable=model.comm.rank != 0, transient=True) as bar:
        task = bar.add_task("rest metric", total=1.0)
        try:
            res = ramp_rest_metric(model, disclinations, d["ramp_steps"], d["branch"], d["seed_amplitude"],
                                   petsc_options=petsc_options, progress=progress, rtol=solver["rtol"],
                                   atol=solver["atol"], max_it=solver["max_iterations"])
        except SolverError as err:
            report = {"stage": "rest_metric", "message": str(err), "step": err.step, "parameter": err.load,
                      "last_converged": err.last_good, "history": err.history}
            raise SolverFailure(str(err), report) from err
    energy = model.energies()
    log.info("rest metric: t = 1 in %d steps (%d cutbacks, %d Newton iterations), energy %.6g",
             len(res.steps), res.cutbacks, res.newton_iterations, energy["total"])
    return {"steps": res.steps, "cutbacks": res.cutbacks, "newton_iterations": res.newton_iterations,
            "energy": energy}


def _branch(model, disclinations) -> dict:
    """Which way the defects went: the radial displacement at them minus its mean (> 0: outward)."""
    from fem_shells.analyses.defects import branch_indicator

    value = branch_indicator(model, disclinations)
    return {"radial_excess": value, "side": "outward" if value > 0 else "inward"}


def _buckling(scene: Scene, model, petsc_options):
    """Linear buckling about the current equilibrium; without [analysis.equilibrium] that is
    the p = 0 equilibrium (the rest state itself only for a stress-free rest curvature)."""
    from fem_shells.analyses.buckling import linear_buckling
    from fem_shells.solvers.newton import solve_equilibrium

    if not scene.asks("equilibrium"):
        solve_equilibrium(model, pressure=0.0, steps=1, petsc_options=petsc_options)

    result = linear_buckling(model, scene["analysis.buckling"]["modes"], control=scene["load"]["control"],
                             petsc_options=petsc_options)
    return {"modes": result.levels}, result.mode_functions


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
    adj = mesh.geometry.dofmap
    return adj.array.reshape(-1, len(adj.links(0)))


def _values_at_geometry_nodes(u, mesh):
    """u evaluated at every (local) geometry node, by interpolating into a space with those nodes."""
    import dolfinx
    import numpy as np

    degree = mesh.geometry.cmap.degree
    V = dolfinx.fem.VectorFunctionSpace(mesh, ("Lagrange", degree))
    w = dolfinx.fem.Function(V)
    w.interpolate(u)
    # map geometry nodes to dofs of V cell by cell (both use the same local node layout)
    gdofs = _geometry_dofmap(mesh)
    vdofs = V.dofmap.list.array.reshape(-1, V.dofmap.dof_layout.num_dofs)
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
