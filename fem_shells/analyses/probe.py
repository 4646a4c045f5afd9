"""The stability landscape of a pressurised shell, mapped by a point probe.

At a fixed pressure p0 a probe pushes one point A of the shell inward by a prescribed
displacement d and measures its reaction force F (Virot, Kreilos, Schneider, Rubinstein, PRL
2017 on cylinders; Hutchinson & Thompson, J. Appl. Mech. 2017 on spheres).  F(d) rises from
the initial stiffness, passes a maximum F_max and comes back to F = 0 at d*, where the
probed shell is an equilibrium of the unprobed one under p0: the mountain-pass state between
the unbuckled and the buckled shell, with one negative direction (where the displacement-controlled path turns back in d before F
reaches 0, the probe no longer holds the shell: the trace stops there, "displacement_fold").
The energy to get there,
ΔE = ∫_0^{d*} F dd = Π(d*) − Π(0) (Π = U + p0 V of the shell), is the energy barrier.

The probed shell (:class:`ProbeProblem`) is the shell at p0 with a second load, the probe
force F, conjugate to the probe functional

    D(w) = D0 + gᵀw,   g = n̂_A δ_A − b,   b_i = (1/|S|) ∫ n̂_A·φ_i dA,   d = D0 − D(w),

n̂_A the outward normal at the probe node A (the unit vector from the centre), δ_A the
node's displacement dofs and the mean ⟨n̂_A·u⟩ taken off: D is invariant under translations,
so the pins (wherever they are, the probe node too) only fix the frame and hold no load.  F > 0 pushes A in (the dead force −F n̂_A at A) while the dead force
F n̂_A spread evenly over the reference area holds the shell (the load is self-equilibrated).
R(w; F) = ∂Π/∂w + F g is a :class:`~fem_shells.solvers.protocols.ContinuationProblem` with
"pressure" F and "volume" D, so the arc-length solver traces F(d) under displacement control
(control = "volume": the count is that of the shell with d held).  The linear compliance of
this load about the uniform state is :func:`fem_shells.physics.theory.point_probe_compliance`.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from fem_shells import compat, io
from fem_shells.analyses.path import ShellPathProblem
from fem_shells.physics.shell import PIN_TOLERANCE, _nearest_vertex, min_edge_length, pin_dofs
from fem_shells.solvers.continuation import ArcLengthContinuation, PathPoint
from fem_shells.solvers.eigen import ldlt_factorisation
from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.newton import solve_equilibrium

CSV_COLUMNS = ["step", "displacement", "force", "barrier", "negative_displacement_control",
               "negative_force_control", "newton_iterations", "ds"]


class _Force:
    """The probe force F, the problem's load parameter (``value``)."""

    def __init__(self):
        self.value = 0.0


class ProbeProblem(ShellPathProblem):
    """The shell at fixed pressure p0 = ``model.pressure`` probed at the node nearest
    ``direction`` (module docstring); ``pressure`` is the probe force F, ``volume()`` D(w)."""

    def __init__(self, model, direction):
        super().__init__(model)
        self.p0 = float(model.pressure.value)
        self.pressure = _Force()
        self.point = _nearest_vertex(model.mesh, direction, model.params.radius)
        axis = self.point / np.linalg.norm(self.point)
        self.axis = axis
        Wu = model.u_space[0]
        tol = PIN_TOLERANCE * min_edge_length(model.mesh)
        if np.linalg.norm(np.asarray(model.pin_points[0]) - self.point) <= tol:
            raise ValueError(f"probe at {self.point.tolist()}: the shell's fully pinned node, which would take "
                             f"the probe's force; build the model with the other pin set (pins = 'x' or 'z')")
        # b_i = (1/|S|) ∫ n̂_A·φ_i dA on the displacement rows, then + n̂_A on the node's dofs
        v = ufl.TestFunction(model.space)
        vu = ufl.split(v)[0] if model.has_bending else v
        area = model.comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(
            dolfinx.fem.Constant(model.mesh, PETSc.ScalarType(1.0)) * model.dx)), op=MPI.SUM)
        n_const = dolfinx.fem.Constant(model.mesh, np.asarray(axis, dtype=PETSc.ScalarType))
        self.g = compat.create_vector(dolfinx.fem.form(ufl.dot(n_const, vu) * model.dx))
        dolfinx.fem.petsc.assemble_vector(self.g, dolfinx.fem.form(ufl.dot(n_const, vu) * model.dx))
        self.g.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.g.scale(-1.0 / area)
        arr = self.g.getArray()
        n_owned = self.n_owned
        for c in range(3):
            dofs = pin_dofs(model.space, Wu.sub(c), self.point, tol, f"probe node, component {c}")
            owned = dofs[dofs < n_owned]
            arr[owned] += axis[c]
        dolfinx.fem.petsc.set_bc(self.g, model.bcs)
        x_mean = model.comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(
            ufl.dot(n_const, model.x_ref) * model.dx)), op=MPI.SUM) / area
        self.reference_volume = float(axis @ self.point - x_mean)      # D0

    def volume(self) -> float:
        """D(w) = D0 + gᵀw (length)."""
        return self.reference_volume + self.g.dot(self.state_vector)

    def assemble_residual(self, b=None):
        """R = ∂Π/∂w (at p0) + F g."""
        b = self.model.assemble_residual(b)
        b.axpy(float(self.pressure.value), self.g)
        return b

    def assemble_dvolume(self, b=None):
        """∂R/∂F = g."""
        if b is None:
            b = self.g.duplicate()
        self.g.copy(b)
        return b

    def potential(self) -> float:
        """Π = U + p0 V of the shell (the probe's own work left out)."""
        return self.model.energies()["total"] + self.p0 * self.model.volume()


def probe_scale(params) -> float:
    """F_s = 8√(κY)/R · h: the force that pushes one thickness in by Reissner's linear stiffness
    (the arc norm's force scale)."""
    return 8 * math.sqrt(params.bending * params.young) / params.radius * params.thickness


def probe_landscape(model, section: dict, out, petsc_options=None, log=None, progress=None,
                    resume=False) -> dict:
    """F(d) at the pressure ``section["pressure_ratio"]`` p_c, from the unprobed equilibrium
    through F_max to F = 0 (or to where d turns back, or ``max_steps``); probe.csv as it goes,
    and after every point a checkpoint (``probe-checkpoint*``, io.write_checkpoint) from which
    ``resume=True`` continues a killed run with the same points.  Returns results.json["probe"]
    (module docstring; all forces in force, displacements in length)."""
    par = model.params
    p0 = section["pressure_ratio"] * par.critical_pressure
    out = Path(out)
    try:
        saved = io.read_checkpoint(out, "probe", model.comm) if resume else None
    except ValueError as err:
        raise SolverError(str(err)) from None
    if saved is None:
        io.remove_checkpoint(out, "probe", model.comm)
        if p0 != float(model.pressure.value):
            solve_equilibrium(model, pressure=p0, steps=section["load_steps"], petsc_options=petsc_options)
    else:
        model.pressure.value = p0          # the probed state comes from the checkpoint
    problem = ProbeProblem(model, section["direction"])
    fs = probe_scale(par)
    # a corrector not converged in 2·target + 2 iterations is outside Newton's quadratic basin:
    # cutting the step then is cheaper than iterating on to 20
    cont = ArcLengthContinuation(problem, pressure_scale=fs, ds=section["ds"], ds_min=1e-6 * section["ds"],
                                 ds_max=section["ds_max"], target_iterations=section["target_iterations"],
                                 control="volume", petsc_options=petsc_options, prefix="fem_shells_probe_",
                                 max_it=2 * section["target_iterations"] + 2)
    state = {"rows": [], "maximum": None}

    def record(pt):
        row = {"step": pt.step, "displacement": state["d0"] - pt.volume, "force": pt.pressure,
               "barrier": problem.potential() - state["pi0"], "negative_displacement_control": pt.negative("volume"),
               "negative_force_control": pt.negative("pressure"), "newton_iterations": pt.newton_iterations,
               "ds": pt.ds}
        state["rows"].append(row)
        _write_csv(out / "probe.csv", [row], model.comm, first=len(state["rows"]) == 1)
        io.write_checkpoint(out, "probe", int(cont.step_index), cont.state_arrays(),
                            {**state, "last": pt.as_dict()}, model.comm)
        if progress:
            progress(row)

    def ended(rows):
        if len(rows) < 2:
            return None
        if rows[-1]["force"] <= 0.0 and max(r["force"] for r in rows) > 0.0:
            return "force_zero"
        if rows[-1]["displacement"] < rows[-2]["displacement"]:
            return "displacement_fold"     # d turns back: the probe no longer holds the shell
        return None

    try:
        if saved is None:
            state["d0"], state["pi0"] = problem.volume(), problem.potential()   # d, ΔE: from the unprobed state
            first = cont.start(+1.0, by="pressure")
            state["stiffness"] = -first.dp_ds / (first.dv_ds * problem.reference_volume)   # dF/dd, first tangent
            record(first)
        else:
            arrays, meta = saved
            cont.restore(arrays, PathPoint.from_dict(meta.pop("last")))
            state.update({k: meta[k] for k in ("rows", "maximum", "d0", "pi0", "stiffness")})
            _write_csv(out / "probe.csv", state["rows"], model.comm, first=True)   # rows after it dropped
        stop = ended(state["rows"])
        while stop is None and cont.step_index < section["max_steps"]:
            before = cont.last
            pt = cont.step()
            if state["maximum"] is None and before.dp_ds > 0 >= pt.dp_ds:
                state["maximum"] = _maximum(cont, state["d0"])
            record(pt)
            stop = ended(state["rows"])
        stop = stop or "max_steps"
    except SolverError as err:
        cont.destroy()
        rows = state["rows"]
        raise SolverError(f"probe at p = {p0:.6g}: {err}", step=err.step, load=err.load,
                          last_good=rows[-1] if rows else None) from None
    rows, maximum, d0, pi0, stiffness = (state[k] for k in ("rows", "maximum", "d0", "pi0", "stiffness"))
    result = {"pressure": p0, "pressure_ratio": section["pressure_ratio"], "probe_point": problem.point.tolist(),
              "force_scale": fs, "stiffness": stiffness, "stop": stop, "points": rows}
    result.update(maximum or {"force_max": max(r["force"] for r in rows),
                              "displacement_at_max": max(rows, key=lambda r: r["force"])["displacement"]})
    if stop == "displacement_fold":
        last = rows[-2]
        power = azimuthal_power(problem.displacement_of(cont.tw), problem.axis, 3 * par.gamma ** -0.25)
        result["displacement_fold"] = {"displacement": last["displacement"], "force": last["force"],
                                       "barrier": last["barrier"], "m": int(np.argmax(power)),
                                       "m_fraction": float(np.max(power))}
    if stop == "force_zero":
        result.update(_mountain_pass(model, problem, rows, d0, pi0, petsc_options))
    cont.destroy()
    if log:
        ends = {"force_zero": lambda: f"F = 0 at d* = {result['displacement_at_zero']:.6g}, barrier "
                                      f"{result['barrier']:.6g}, {result['negative_at_zero']} negative direction(s)",
                "displacement_fold": lambda: f"d turns back at {result['displacement_fold']['displacement']:.6g} "
                                             f"with F = {result['displacement_fold']['force']:.4g} (the probe lets go; "
                                             f"the mode there: m = {result['displacement_fold']['m']} about the "
                                             f"probe's axis, {result['displacement_fold']['m_fraction']:.0%})",
                "max_steps": lambda: "stopped at max_steps"}
        log.info("probe at %.4f p_c: F_max = %.6g at d = %.6g; %s", section["pressure_ratio"],
                 result["force_max"], result["displacement_at_max"], ends[stop]())
    return result


def azimuthal_power(u, axis, cap: float, mmax: int = 4) -> np.ndarray:
    """Fractions |c_m|²/Σ|c_m|², m = 0 … ``mmax``, of the normal displacement u·N about ``axis``
    over the cap of polar angle ``cap`` (rad) around it: c_m = ∫_cap u·N e^{−imφ} dA, φ the
    azimuth about the axis.  m = 0: the probed region moves in place (a dent deepens); m = 1:
    it moves sideways (a dent slides off the probe).  At a displacement fold the probe uses the
    cap of 3ℓ, ℓ = γ^(−1/4) R the bending length (a point load's dent is a few ℓ wide)."""
    mesh = u.function_space.mesh
    x = ufl.SpatialCoordinate(mesh)
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    vec = [dolfinx.fem.Constant(mesh, np.asarray(v, dtype=PETSc.ScalarType)) for v in (axis, e1, e2)]
    r = ufl.sqrt(ufl.dot(x, x))
    inside = ufl.conditional(ufl.gt(ufl.dot(x, vec[0]) / r, math.cos(cap)), 1.0, 0.0)
    phi = compat.atan2(ufl.dot(x, vec[2]), ufl.dot(x, vec[1]))
    m = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
    un = inside * ufl.dot(u, x / r)
    forms = [dolfinx.fem.form(un * f(m * phi) * ufl.dx(domain=mesh)) for f in (ufl.cos, ufl.sin)]
    power = []
    for k in range(mmax + 1):
        m.value = k
        c, s = (mesh.comm.allreduce(dolfinx.fem.assemble_scalar(f), op=MPI.SUM) for f in forms)
        power.append(c * c + s * s)
    power = np.asarray(power)
    return power / max(power.sum(), 1e-300)


def _maximum(cont, d0) -> dict:
    """F_max and its d: the zero of dF/ds between the last two points (F rose, then fell),
    located by the continuation's fold location on F (Illinois; F is quadratic in the arc
    there, so F_max is exact to the square of the bracket)."""
    pt, state, tangent, _ = cont.locate("fold", tol=1e-6, of="pressure")
    state.destroy()
    tangent.destroy()
    return {"force_max": pt.pressure, "displacement_at_max": d0 - pt.volume}


def _mountain_pass(model, problem, rows, d0, pi0, petsc_options) -> dict:
    """The unprobed equilibrium where F comes back to 0: the last state, Newton-solved at F = 0
    (the shell alone at p0) and its negative count under pressure control; the barrier there,
    and the trapezoid ∫F dd along the points as a check of it."""
    solve_equilibrium(model, pressure=problem.p0, steps=1, petsc_options=petsc_options)
    J = model.assemble_jacobian()
    with ldlt_factorisation(J, petsc_options) as ldlt:
        negative = ldlt.inertia()[0] - problem.saddle_negatives
    J.destroy()
    d = np.array([r["displacement"] for r in rows])
    f = np.array([r["force"] for r in rows])
    work = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(d)))
    return {"displacement_at_zero": d0 - problem.volume(), "barrier": problem.potential() - pi0,
            "barrier_trapezoid": work, "negative_at_zero": int(negative)}


def _write_csv(path: Path, rows: list, comm, first: bool):
    """``rows`` into probe.csv: a new file with its header (``first``), else appended."""
    if comm.rank != 0:
        return
    with open(path, "w" if first else "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        if first:
            w.writeheader()
        w.writerows(rows)
