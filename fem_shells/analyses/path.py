"""The pressure–volume path of a shell by pseudo-arclength continuation, with its stability.

A :class:`ShellPathProblem` adapts a :class:`~fem_shells.physics.shell.ShellModel`
to :class:`~fem_shells.solvers.continuation.ArcLengthContinuation`:

    arc weight a_i = 1/(N_u R²) on the displacement dofs (N_u = number of
    displacement nodes), 0 on the σ dofs: ⟨Δu, Δu⟩ is the mean squared nodal
    displacement over R²; the pressure is scaled by p_s = p_c = 4√(κY)/R².
    saddle_negatives = number of σ dofs: the σ block −∫σ:A⁻¹σ of the HHJ tangent
    is negative definite, so by Sylvester's law of inertia the tangent has
    exactly that many negative eigenvalues plus those of its Schur complement
    on u (the condensed stiffness) — whose count decides stability.

:class:`PathTracer` runs the path point by point: every converged point goes to
``path.csv`` (appended as found), to a checkpoint (per-rank ``path-checkpoint-RANK-STEP.npz`` of the
owned continuation variables, then ``path-checkpoint.json`` with the records so
far, each written atomically; the json is the commit point) and then to ``path.xdmf``
(displacement time series, t = index of the point in path.csv; appended copy-on-write,
its .h5 named ``path-INDEX.h5``, see io.append_series_step), so ``resume=True``
continues a killed run from its last checkpoint with the same path (writing the
checkpointed point's XDMF step if the kill came before it) and no corrupt file.  Critical points: a sign change of dp/ds (dV/ds under volume control) is
a fold; a change of the negative count without it is a bifurcation.  Both are
located (:meth:`~fem_shells.solvers.continuation.ArcLengthContinuation.locate`)
and classified by the spherical-harmonic content of their mode (the tangent
at a fold, the null vectors of the tangent at a bifurcation).

Branch switching at a bifurcation (``switch = true``).  At a simple one (the count
changes by one) the next step starts from the located point along the critical mode — the
eigenvector of the tangent nearest 0 there — signed so that its largest harmonic
coefficient is positive (:func:`critical_direction`), with the short step ``switch_ds``; if
the corrector lands farther than 3 switch_ds from the bifurcation (it can run off to the
uniform branch), the other sign, then half the step, is tried.  At a multiple one (a
symmetric multiplet: one eigenvector is an arbitrary mix of it, and no branch need leave
along it) the path leaves along the multiplet's axial rays (the patterns fixed by a point
group: the axisymmetric one, or the one named by ``switch``, or each in turn, keeping the
lowest-energy branch) by constrained points, with the pattern's orbit of rotated copies held
by phase conditions (:meth:`PathTracer._switch_multiplet`; docs/theory.md, "Branch switching").
A bifurcation the path does not switch at whose count changes by more than one (a
symmetric multiplet, e.g. the sphere's 2l + 1) stops the path (``stop`` =
"multiple_bifurcation"): beyond it the branch is unstable, and the next multiplets, split
by the mesh into crossings closer than the count guard resolves, would make it crawl.
"""
from __future__ import annotations

import csv
import io as _io
import os
from pathlib import Path

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from scipy.interpolate import CubicHermiteSpline

from fem_shells import compat, io
from fem_shells.analyses.modes import HarmonicProjector
from fem_shells.physics.shell import model_shape_arrays
from fem_shells.shapes.spectroscopy import spectrum_of_mesh
from fem_shells.solvers.continuation import ArcLengthContinuation, PathPoint
from fem_shells.solvers.errors import SolverError
from fem_shells.shapes.symmetry import axial_rays, fixed_space, point_groups
from fem_shells.solvers.multiplets import pattern_ray, ray_point

CSV_COLUMNS = ["step", "arclength", "pressure", "pressure_ratio", "volume_ratio", "stretching", "bending",
               "total_energy", "potential", "newton_iterations", "negative", "stable", "dp_ds", "dv_ds", "ds",
               "branch"]


class ShellPathProblem:
    """A ShellModel seen by the continuation solver: a
    :class:`~fem_shells.solvers.protocols.ContinuationProblem` with the arc weight and the
    saddle count of the module docstring."""

    def __init__(self, model):
        self.model = model
        self.pressure, self.comm = model.pressure, model.comm
        self.reference_volume = model.reference_volume
        imap = model.space.dofmap.index_map
        bs = model.space.dofmap.index_map_bs
        self.n_owned = imap.size_local * bs
        umap = model.u_space[2]
        self.u_owned = umap[umap < self.n_owned]
        n_u = self.comm.allreduce(len(self.u_owned), op=MPI.SUM)
        n_all = imap.size_global * bs
        self.saddle_negatives = n_all - n_u
        self._nodes = n_u // 3
        self.radius = model.params.radius

    @property
    def state_vector(self):
        return self.model.state_vector

    # the shell's own equations (methods, so that a problem built on this one can change them)
    def update_ghosts(self):
        self.model.update_ghosts()

    def assemble_residual(self, b=None):
        return self.model.assemble_residual(b)

    def assemble_jacobian(self, A=None):
        return self.model.assemble_jacobian(A)

    def assemble_dvolume(self, b=None):
        return self.model.assemble_dvolume(b)

    def volume(self):
        return self.model.volume()

    def energies(self):
        return self.model.energies()

    def arc_weight(self):
        v = self.state_vector.duplicate()
        v.set(0.0)
        v.getArray()[self.u_owned] = 1.0 / (self._nodes * self.radius**2)
        return v

    def displacement_of(self, vec):
        """The displacement part of a state-layout Vec as a collapsed P2 Function."""
        Wu, Vu, umap = self.model.u_space
        f = dolfinx.fem.Function(self.model.space)
        vec.copy(compat.petsc_vec(f))
        f.x.scatter_forward()
        g = dolfinx.fem.Function(Vu)
        g.x.array[:] = f.x.array[umap]
        return g

    def pattern_rotation(self, vec, axis):
        """T_ω w: the shape of the state ``vec`` turned about the sphere's centre by the
        infinitesimal rotation ω = ``axis`` (unit vector, per radian).  The rotated state
        u'(X) = Q u(QᵀX) is an equal equilibrium of the stress-free sphere (its rest metric and
        curvature are invariant), and to first order u' − u = α T_ω u with

            T_ω u = ω × u − (∇u)(ω × X)        (length per radian),

        in the state layout, σ part 0 and the pins' rows 0 (a new Vec): the direction of the
        orbit of equal equilibria at ``vec``, for the continuation's phase conditions."""
        model = self.model
        Wu, Vu, umap = model.u_space
        if not hasattr(self, "_rotation"):
            u, omega = dolfinx.fem.Function(Vu), dolfinx.fem.Constant(model.mesh, PETSc.ScalarType((0.0, 0.0, 0.0)))
            x = ufl.SpatialCoordinate(model.mesh)
            expr = dolfinx.fem.Expression(ufl.cross(omega, u) - ufl.grad(u) * ufl.cross(omega, x),
                                          compat.interpolation_points(Vu))
            self._rotation = (u, omega, expr, dolfinx.fem.Function(Vu), dolfinx.fem.Function(model.space))
        u, omega, expr, tu, out = self._rotation
        u.x.array[:] = self.displacement_of(vec).x.array
        omega.value[:] = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        tu.interpolate(expr)
        out.x.array[:] = 0.0
        out.x.array[umap] = tu.x.array
        t = compat.petsc_vec(out).copy()
        dolfinx.fem.petsc.set_bc(t, model.bcs)
        return t


def critical_direction(modes, projector):
    """The first critical mode (the eigenvector of the tangent nearest 0 at the located
    bifurcation: the first of the mesh-split multiplet to cross), signed so that its largest
    spherical-harmonic coefficient (normal component) is positive.  ``modes``: list of
    (Vec, displacement Function).  Returns a new Vec."""
    v, u = modes[0]
    c = projector.power(u)[1]
    d = v.copy()
    if c[int(np.argmax(np.abs(c)))] < 0:
        d.scale(-1.0)
    return d


#: points traced along each ray when a multiplet's switch compares its branches
EXPLORE_POINTS = 4


def lowest_energy_branch(records, control, start):
    """The branch records (:meth:`PathTracer._follow_ray`) ordered by energy, lowest first:
    under volume control the elastic energy U at the same v = V/V0, under pressure control the
    potential G = U + pV at the same p/p_c, at the end of the range that all the branches cover
    farthest from the bifurcation ``start`` (a point dict like theirs, shared by every branch).
    Along equilibria dU/dv = −p V0 and dG/dp = V exactly, so each branch's energy is the cubic
    Hermite interpolant of its points' values and these slopes (``slope`` of each point): a
    linear one would overestimate a convex U(v) between sparse points.  Each record gets
    ``compared_at`` and ``energy_compared``.  Branches that share no range keep their order."""
    key = "volume_ratio" if control == "volume" else "pressure_ratio"
    energy = "energy" if control == "volume" else "energy_potential"
    curves = []
    for r in records:
        pts = sorted([start, *r["points"]], key=lambda q: q[key])
        curves.append([np.array([q[f] for q in pts]) for f in (key, energy, "slope")])
    sides = {np.sign(r["points"][-1][key] - start[key]) for r in records}
    lo, hi = max(x.min() for x, _, _ in curves), min(x.max() for x, _, _ in curves)
    if len(records) < 2 or len(sides) > 1 or not lo < hi:
        return list(records)
    at = lo if abs(lo - start[key]) > abs(hi - start[key]) else hi
    values = [float(CubicHermiteSpline(x, y, dy)(at)) for x, y, dy in curves]
    for r, v in zip(records, values):
        r.update(compared_at=at, energy_compared=v)
    return [records[i] for i in np.argsort(values, kind="stable")]


def cycle_settings(cycle: dict, pressure_scale: float) -> dict:
    """The tracer settings of a loading–unloading cycle ([analysis.cycle]): arc steps of
    ``p_step`` (default 0.05 p_c) in units of ``pressure_scale``, fixed, critical points located
    to 10⁻³ of a step."""
    ds = (cycle["p_step"] or 0.05 * pressure_scale) / pressure_scale
    return {"ds": ds, "ds_min": 1e-6 * ds, "ds_max": ds, "target_iterations": 4, "max_steps": cycle["max_steps"],
            "until_pressure": 0.0, "until_volume_ratio": 0.0, "direction": "increasing", "switch": False,
            "switch_ds": ds, "locate_tol": 1e-3 * ds}


class PathTracer:
    """Trace the path of ``model`` from its current equilibrium; write as it goes into ``out``.

    settings: dict of [analysis.path] (ds, ds_min, ds_max, target_iterations, max_steps,
    until_pressure, until_volume_ratio, direction, switch, switch_ds, locate_tol); corrector: the
    continuation's step corrector ("bordered" or "newtonal"); control: the load
    control deciding stability and folds; pressure_scale: p_c; lmax_q: Q_l columns (None: no
    spectroscopy).  run() -> dict for results.json["path"].
    """

    def __init__(self, model, settings, out, control="pressure", pressure_scale=1.0, petsc_options=None,
                 lmax_q=None, xdmf=True, results=None, log=None, progress=None, stop=None, name="path",
                 corrector="bordered"):
        self.model, self.s, self.out = model, settings, Path(out)
        self.name = name                     # file stem: NAME.csv, NAME.xdmf, NAME-checkpoint*
        self.comm = model.comm
        self.control = control
        self.pc = float(pressure_scale)
        self.problem = ShellPathProblem(model)
        self.cont = ArcLengthContinuation(
            self.problem, pressure_scale=self.pc, ds=settings["ds"], ds_min=settings["ds_min"],
            ds_max=settings["ds_max"], target_iterations=settings["target_iterations"], control=control,
            petsc_options=petsc_options, corrector=corrector, max_it=settings.get("max_it", 20))
        self.lmax_q = lmax_q
        self.xdmf = xdmf
        self.results = results
        self.log = log
        self.progress = progress
        self.stop = stop                     # callable(point) -> reason or None (extra stop rule)
        self.points: list[dict] = []
        self.critical: list[dict] = []
        self.branch = 0
        self.switched = False
        self.orbit_axes = None               # the rotations held by phase conditions (a multiplet's switch)
        self.projector = HarmonicProjector(model.mesh, max(12, lmax_q or 0))
        self._fixed_projectors = {}          # Fix_l(group) bases for _symmetry_defect

    # -- records ---------------------------------------------------------
    def _record(self, pt: PathPoint) -> dict:
        e = pt.energies
        n = pt.negative(self.control)
        rec = {"step": pt.step, "arclength": pt.arclength, "pressure": pt.pressure,
               "pressure_ratio": pt.pressure / self.pc, "volume_ratio": pt.volume_ratio,
               "stretching": e["stretching"], "bending": e["bending"], "total_energy": e["total"],
               "potential": e["total"] + pt.pressure * pt.volume, "newton_iterations": pt.newton_iterations,
               "negative": n, "stable": n == 0, "dp_ds": pt.dp_ds, "dv_ds": pt.dv_ds, "ds": pt.ds,
               "branch": self.branch}
        if "orbit_force" in pt.extra:
            rec["orbit_force"] = pt.extra["orbit_force"]
        if self.lmax_q:
            pts, cells, disp = model_shape_arrays(self.model)
            q = spectrum_of_mesh(pts, cells, disp, lmax=self.lmax_q)["Q"] if self.comm.rank == 0 else None
            q = self.comm.bcast(q, root=0)
            rec.update({f"Q{l}": q[l] for l in range(len(q))})
        return rec

    def _columns(self):
        return CSV_COLUMNS + ([f"Q{l}" for l in range(self.lmax_q + 1)] if self.lmax_q else [])

    def _write_csv(self, rows, mode):
        if self.comm.rank != 0:
            return
        path = self.out / f"{self.name}.csv"
        if mode == "w":
            buf = _io.StringIO()
            w = csv.DictWriter(buf, fieldnames=self._columns(), extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
            tmp = path.with_name(f".{self.name}.csv.tmp")
            tmp.write_text(buf.getvalue())
            os.replace(tmp, path)
        else:
            with open(path, "a", newline="") as f:
                csv.DictWriter(f, fieldnames=self._columns(), extrasaction="ignore").writerows(rows)
                f.flush()
                os.fsync(f.fileno())

    def _write_xdmf(self):
        """The current state as step len(points) - 1 of NAME.xdmf (io.append_series_step: a
        kill -9 at any moment leaves a readable series of the steps committed)."""
        if not self.xdmf:
            return
        u = self.model.displacement()
        u.name = "displacement"
        io.append_series_step(self.out / f"{self.name}.xdmf", self.model.mesh, u, len(self.points) - 1, self.comm)

    def _checkpoint(self):
        io.write_checkpoint(self.out, self.name, int(self.cont.step_index), self.cont.state_arrays(),
                            {"points": self.points, "critical_points": self.critical, "branch": self.branch,
                             "switched": self.switched, "orbit_axes": self.orbit_axes,
                             "last": self.cont.last.as_dict()}, self.comm)

    def _resume(self):
        """The checkpointed point, the tracer and continuation restored to it (None: no checkpoint)."""
        try:
            saved = io.read_checkpoint(self.out, self.name, self.comm)
        except ValueError as err:
            raise SolverError(str(err)) from None
        if saved is None:
            return None
        arrays, meta = saved
        pt = PathPoint.from_dict(meta["last"])
        if meta.get("orbit_axes"):
            self._hold_axes(meta["orbit_axes"])
        self.cont.restore(arrays, pt)
        self.points, self.critical = meta["points"], meta["critical_points"]
        self.branch, self.switched = meta["branch"], meta["switched"]
        self._write_csv(self.points, "w")    # drop rows written after the checkpoint
        if self.xdmf:   # killed between the checkpoint and its XDMF step: write that step now
            have = self.comm.bcast(io.series_steps(self.out / f"{self.name}.xdmf") if self.comm.rank == 0 else None)
            if have == len(self.points) - 1:
                self._write_xdmf()
            elif have != len(self.points):
                raise SolverError(f"--resume: {self.name}.xdmf holds {have} steps, the checkpoint "
                                  f"{len(self.points)} points; rerun without --resume")
        return pt

    def begin(self):
        """Start NAME.csv afresh (its header only), before the first :meth:`emit` of a trace
        that is not a resumed one (:meth:`run` does this itself)."""
        self._write_csv([], "w")

    def emit(self, pt: PathPoint, branch: int | None = None) -> dict:
        """Record the converged point ``pt``: its row of NAME.csv, the checkpoint, its step of
        NAME.xdmf, then ``progress(record)``.  ``branch``: the branch (a cycle's leg, 0
        loading, 1 unloading) the point is on, kept for it and the points after.  Returns the
        record (also appended to ``points``)."""
        if branch is not None:
            self.branch = branch
        rec = self._record(pt)
        self.points.append(rec)
        self._write_csv([rec], "a")
        self._checkpoint()     # the commit point of a path point; its XDMF step follows (see _resume)
        self._write_xdmf()
        if self.progress:
            self.progress(rec)
        return rec

    def summary(self) -> dict:
        return {"points": self.points, "critical_points": self.critical, "control": self.control,
                "pressure_scale": self.pc, "augmented_solves": self.cont.used_augmented,
                "steps_refused": self.cont.steps_refused, "corrector": self.cont.corrector}

    def _flush(self):
        if self.results is not None:
            self.results["path"] = self.summary()

    # -- critical points -----------------------------------------------------
    def _critical(self, prev: PathPoint, pt: PathPoint):
        """Classify and locate a critical point between prev and pt (None when there is none)."""
        c = self.cont
        fold = c.fold_indicator(prev) * c.fold_indicator(pt) < 0
        change = pt.negative(self.control) != prev.negative(self.control)
        if not (fold or change):
            return None
        kind = "fold" if fold else "bifurcation"
        cp, state, tangent, tp = c.locate(kind, tol=self.s["locate_tol"])
        at = cp.extra.get("interpolated") or {"pressure": cp.pressure, "volume_ratio": cp.volume_ratio,
                                              "arclength": cp.arclength}
        entry = {"type": kind, "pressure": at["pressure"], "pressure_ratio": at["pressure"] / self.pc,
                 "volume_ratio": at["volume_ratio"], "arclength": at["arclength"], "step": pt.step,
                 "located_pressure": cp.pressure, "eigenvalues_at_bracket": at.get("eigenvalues"),
                 "negative_before": prev.negative(self.control), "negative_after": pt.negative(self.control),
                 "bracket": cp.extra.get("bracket"), "locate_evaluations": cp.extra.get("evaluations")}
        modes = []
        if kind == "fold":
            modes = [(tangent, self.problem.displacement_of(tangent))]
        else:
            k = max(abs(cp.negative(self.control) - entry["negative_before"]), 1)
            entry["negative_at_mode"] = cp.negative(self.control)
            values, vecs = c.critical_modes(state, k)
            modes = [(v, self.problem.displacement_of(v)) for v in vecs]
            entry["mode_eigenvalues"] = values
        frac = np.zeros(self.projector.lmax + 1)
        for _, u in modes:
            f, _, _ = self.projector.power(u)
            frac += f / max(len(modes), 1)
        # l = 1 is, to first order, a rigid translation: where the pins hold the shell, not its mode
        # (a dimple's fold with a pin at its centre moves the rest of the shell towards it)
        frac[1] = 0.0
        frac /= max(frac.sum(), 1e-300)
        entry["l"] = int(np.argmax(frac[2:]) + 2) if kind == "bifurcation" else int(np.argmax(frac))
        entry["l_fraction"] = float(frac[entry["l"]])
        entry["multiplicity"] = len(modes)
        return entry, state, modes

    # -- the loop --------------------------------------------------------
    def run(self, resume=False, direction=None):
        s = self.s
        direction = direction if direction is not None else (1.0 if s["direction"] == "increasing" else -1.0)
        pt = self._resume() if resume else None
        if pt is None:
            io.remove_checkpoint(self.out, self.name, self.comm)
            self.begin()
            pt = self.cont.start(direction)
            self.emit(pt)
        reason = None
        try:
            while self.cont.step_index < s["max_steps"]:
                prev = pt
                pt = self.cont.step()
                found = self._critical(prev, pt)
                if found:
                    entry, state, modes = found
                    self.critical.append(entry)
                    if self.log:
                        self.log.info("path: %s at p = %.6g (%.5f p_c), V/V0 = %.6f, l = %d", entry["type"],
                                      entry["pressure"], entry["pressure_ratio"], entry["volume_ratio"],
                                      entry["l"])
                    self._flush()
                    if entry["type"] == "bifurcation" and s["switch"] and not self.switched:
                        self.emit(pt)           # the point past the bifurcation is kept too
                        if entry["multiplicity"] > 1:
                            pt = self._switch_multiplet(entry, state, modes)
                        else:
                            pt = self._switch(entry, state, critical_direction(modes, self.projector))
                    elif entry["type"] == "bifurcation" and entry["multiplicity"] > 1 and \
                            entry["negative_after"] > entry["negative_before"]:
                        reason = "multiple_bifurcation"
                        self._explain_multiple(entry)
                self.emit(pt)
                reason = reason or self._stop_reason(prev, pt)
                if reason:
                    break
        except SolverError as err:
            self._flush()
            raise SolverError(str(err), step=self.cont.step_index + 1, load=self.cont.p0,
                              last_good={"pressure": self.cont.p0, "volume_ratio": pt.volume_ratio}) from None
        out = self.summary()
        out["stop"] = reason or "max_steps"
        if self.results is not None:
            self.results["path"] = out
        return out

    def _explain_multiple(self, entry):
        """Why the path stops at a multiple bifurcation it does not switch at: the branch it is
        on is unstable beyond it in as many directions as the multiplet has modes, and each
        further multiplet it would cross (l ± 1 follow within a few per cent of p) splits, on
        a mesh, into crossings too close for the count guard to resolve: the steps would shrink
        to the guard's shortest and stay there."""
        entry["stop"] = (f"the branch is unstable beyond this {entry['multiplicity']}-fold bifurcation "
                         f"(l = {entry['l']}); " + ("a second switch is not implemented" if self.switched
                                                    else "switch = true follows the buckled branch"))
        if self.log:
            self.log.warning("path: stopped at the %d-fold bifurcation at %.5f p_c: %s", entry["multiplicity"],
                             entry["pressure_ratio"], entry["stop"])

    def _switch(self, entry, state, d):
        """First step off the bifurcation along ±d (d first), then with half the step: accepted
        when it lands within 3 switch_ds of the bifurcation (the corrector can also run off to a
        far point of the uniform branch, whose large displacement has a component ds along d)."""
        c, p_star = self.cont, entry["located_pressure"]
        step0, arc0 = c.step_index, c.arclength
        w = state.duplicate()
        tried = []
        for ds in (self.s["switch_ds"], 0.5 * self.s["switch_ds"]):
            for sign in (1.0, -1.0):
                d.copy(w)
                w.scale(sign)
                c.switch_branch(state, p_star, w)
                c.ds = ds
                c.step_index, c.arclength = step0, arc0
                try:
                    pt = c.step()
                except SolverError as err:
                    tried.append(str(err))
                    continue
                w.waxpy(-1.0, state, c.w0)
                dist = c.norm(w, c.p0 - p_star)
                tried.append(f"sign {sign:+g}, ds {ds:g}: landed {dist:.3g} away")
                if dist <= 3 * ds:
                    self.switched = True
                    self.branch += 1
                    entry.update(switched=True, switch_sign=sign, switch_ds=ds)
                    w.destroy()
                    return pt
        w.destroy()
        raise SolverError(f"branch switching at p = {p_star:.6g} failed: {tried}", load=p_star)

    def _switch_multiplet(self, entry, state, modes):
        """Leave a multiple bifurcation along the rays of its eigenspace E that the equivariant
        branching lemma gives: the level-l patterns fixed by an axial subgroup of O(3)
        (:func:`~fem_shells.shapes.symmetry.axial_rays`: for the sphere's l = 5 the
        axisymmetric C∞v and D2d, D3h, D4d, D5h), each as the combination of the critical modes
        that has that pattern (:func:`~fem_shells.solvers.multiplets.pattern_ray`; the zonal one
        signed inward at the pole z = R, a dimple).  ``switch`` = "axisymmetric" (or the name
        of a group) follows that ray; true and "all" trace each ray for :data:`EXPLORE_POINTS`
        points (:meth:`_follow_ray`), record them in ``entry["branches"]``, and go on along the
        one of lowest energy (:func:`lowest_energy_branch`).  A ray whose march fails, or whose
        landing is not on it (a slide back to the fundamental branch, or onto another), is a
        failed branch, recorded as such; the path fails only if every ray does."""
        l = entry["l"]
        choice = self.s["switch"]
        rays = sorted(axial_rays(l), key=lambda r: "∞" not in r.group)     # the axisymmetric ray first
        if choice not in (True, "all"):
            rays = [r for r in rays if ("∞" in r.group if choice == "axisymmetric" else r.group == choice)]
            if not rays:
                raise SolverError(f"analysis.path.switch = {choice!r}: level l = {l} has no ray of that symmetry; "
                                  f"its rays: {', '.join(r.group for r in axial_rays(l))}",
                                  load=entry["located_pressure"])
        phis, psis = self._arc_orthonormal([v for v, _ in modes])
        coefficients = np.array([self.projector.power(self.problem.displacement_of(v))[1][l * l:(l + 1) ** 2]
                                 for v in phis])
        explore = len(rays) > 1
        entry["branches"], kept = [], []
        try:
            for ray in rays:
                record, saved = self._follow_ray(entry, state, phis, psis, coefficients, ray, explore)
                entry["branches"].append(record)
                if saved is not None:
                    kept.append((record, saved))
        finally:
            for v in (*phis, *psis):
                v.destroy()
        if not kept:
            raise SolverError(f"branch switching at p = {entry['located_pressure']:.6g}: no ray led to a branch ("
                              + "; ".join(f"{r['symmetry']}: {r['failure']}" for r in entry["branches"]) + ")",
                              load=entry["located_pressure"])
        record = lowest_energy_branch([r for r, _ in kept], self.control, self._point_record(state, entry))[0]
        arrays, point, axes = next(saved for r, saved in kept if r is record)
        record["followed"] = True
        self._hold_axes(axes)
        self.cont.restore(arrays, point)
        self.switched = True
        self.branch += 1
        entry.update(switched=True, switch=record["symmetry"])
        return point

    def _follow_ray(self, entry, state, phis, psis, coefficients, ray, explore):
        """March along one axial ray (:meth:`_ray_march`, in steps of switch_ds, else of a
        quarter and a sixteenth of it) with the pattern's orbit held (the rotations about x, y
        for a continuous isotropy group, about x, y, z otherwise), then, with ``explore``,
        EXPLORE_POINTS − 1 free steps more.  Returns (the branch's record:
        symmetry, share of the pattern in E, its first points or the failure; and (checkpoint
        arrays, first point, held axes) for going on along it, or None)."""
        l = entry["l"]
        zonal = "∞" in ray.group
        target = -ray.ray if zonal else ray.ray          # the zonal ray inward at z = R: a dimple
        a, share = pattern_ray(coefficients, target)
        record = {"symmetry": ray.group, "share": share, "pattern": target.tolist()}
        axes = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)] + ([] if zonal else [(0.0, 0.0, 1.0)])
        step0, arc0 = self.cont.step_index, self.cont.arclength
        try:
            if share < 0.99:
                raise SolverError(f"the {len(phis)} critical modes hold the pattern only to {share:.3f} (not a "
                                  f"sphere's l = {l} multiplet)")
            self._hold_axes(axes)
            failures = []
            for eps in self.s["switch_ds"] * np.array([1.0, 0.25, 0.0625]):
                try:
                    first = self._ray_march(record, state, entry["located_pressure"], phis, psis, a, eps, ray.group)
                    break
                except SolverError as err:
                    failures.append(f"ε = {eps:.3g}: {err}")
                    if self.log:
                        self.log.info("path: the %s ray at ε = %.3g failed: %s", ray.group, eps, err)
            else:
                raise SolverError("; ".join(failures))
            saved = (self.cont.state_arrays(), first, axes)
            points = [first]
            while explore and len(points) < EXPLORE_POINTS:
                points.append(self.cont.step())
        except SolverError as err:
            record["failure"] = str(err)
            self.cont.hold_orbit(None)
            self.orbit_axes = None
            self.cont.step_index, self.cont.arclength = step0, arc0
            return record, None
        if self.log:
            self.log.info("path: the %s ray landed at %.5f p_c, V/V0 = %.6f; %d points traced", ray.group,
                          first.pressure / self.pc, first.volume_ratio, len(points))
        record["points"] = [{**self._energy_record(q.pressure, q.volume, q.energies["total"]),
                             "negative": q.negative(self.control), "orbit_force": q.extra.get("orbit_force")}
                            for q in points]
        self.cont.step_index, self.cont.arclength = step0, arc0
        return record, saved

    def _point_record(self, state, entry):
        """The bifurcation as a branch point record (its p/p_c, V/V0, U, U + pV), from ``state``."""
        snap = self.model.snapshot()
        state.copy(self.problem.state_vector)
        self.problem.update_ghosts()
        self.model.pressure.value = entry["located_pressure"]
        u, v = self.model.energies()["total"], self.model.volume()
        self.model.restore(snap)
        return self._energy_record(entry["located_pressure"], v, u)

    def _energy_record(self, p, volume, u):
        """A point's p/p_c, V/V0, U, G = U + pV and the slope of the compared energy along
        equilibria (dU/dv = −p V0 under volume control, dG/d(p/p_c) = V p_c under pressure)."""
        v0 = self.model.reference_volume
        slope = -p * v0 if self.control == "volume" else volume * self.pc
        return {"pressure_ratio": p / self.pc, "volume_ratio": volume / v0, "energy": u,
                "energy_potential": u + p * volume, "slope": slope}

    def _hold_axes(self, axes):
        """Phase conditions on the rotations of the shape about ``axes``: the continuation's
        steps may not turn the pattern
        (:meth:`~fem_shells.solvers.continuation.ArcLengthContinuation.hold_orbit`, with the
        orbit tangents :meth:`ShellPathProblem.pattern_rotation`)."""
        self.orbit_axes = [list(a) for a in axes]
        self.cont.hold_orbit(lambda w: [self.problem.pattern_rotation(w, a) for a in self.orbit_axes])

    def _arc_orthonormal(self, vecs):
        """The critical modes made orthonormal in the arc metric M (the displacement dofs' weights:
        φ_iᵀ M φ_j = δ_ij, by Cholesky of their Gram matrix), and ψ_i = M φ_i: the ray's
        constraint ψᵀ(w − w*) = ε a then prescribes the displacement's E-component in the arc
        norm, whatever the units of the σ dofs (an l2 projection would weigh σ by Y)."""
        M = self.cont.weight
        weighted = [v.duplicate() for v in vecs]
        for v, mv in zip(vecs, weighted):
            mv.pointwiseMult(M, v)
        G = np.array([[mv.dot(v) for v in vecs] for mv in weighted])
        T = np.linalg.inv(np.linalg.cholesky(G)).T           # Φ' = Φ T, T = L⁻ᵀ
        phis, psis = [], []
        for j in range(len(vecs)):
            for out, src in ((phis, vecs), (psis, weighted)):
                x = src[0].duplicate()
                x.set(0.0)
                for i in range(len(vecs)):
                    x.axpy(float(T[i, j]), src[i])
                out.append(x)
        for mv in weighted:
            mv.destroy()
        return phis, psis

    def _ray_march(self, record, state, p_star, phis, psis, ray, eps, group, max_points=4):
        """Constrained points at ε, 2ε, … along ``ray`` from the critical ``state`` (each
        predicted linearly from the two before; the first from w* + εΦa), and from the second on
        a free step from the last but one along the secant to the last: the first that lands on
        the ray, with the symmetry of ``group`` (its change of shape from X* has at most 5 % of
        its harmonic power outside Fix(group), :meth:`_symmetry_defect`; a mix of the multiplet
        has most of its power there), is the branch's first point; ``record["ray_points"]``
        records them.  ``phis``: the modes Φ, ``psis``: ψ = MΦ.  SolverError when none lands."""
        c, prob = self.cont, self.cont.p
        step0, arc0 = c.step_index, c.arclength
        points = [(state.copy(), p_star)]
        record["ray_points"], failures = [], []
        max_it, cutbacks = c.snes.getTolerances()[3], c.max_cutbacks
        try:
            for n in range(1, max_points + 1):
                if n == 1:
                    state.copy(prob.state_vector)
                    for coefficient, v in zip(ray, phis):
                        prob.state_vector.axpy(eps * coefficient, v)
                    prob.pressure.value = p_star
                else:
                    (wa, pa), (wb, pb) = points[-2:]
                    prob.state_vector.waxpy(-1.0, wa, wb)
                    prob.state_vector.axpy(1.0, wb)
                    prob.pressure.value = 2 * pb - pa
                prob.update_ghosts()
                info = ray_point(prob, state, psis, ray, n * eps, c.snes.getTolerances()[1])
                points.append((prob.state_vector.copy(), info["pressure"]))
                point = {"epsilon": n * eps, "pressure_ratio": info["pressure"] / self.pc,
                         **{k: info[k] for k in ("iterations", "residual", "multiplier")}}
                record["ray_points"].append(point)
                if n < 2:
                    continue
                (w1, p1), (w2, p2) = points[-2:]
                secant = w2.copy()
                secant.axpy(-1.0, w1)
                c.switch_branch(w1, p1, secant, p2 - p1)
                c.ds = c.norm(secant, p2 - p1)
                c.step_index, c.arclength = step0, arc0
                c.snes.setTolerances(max_it=2 * max_it)     # the first free step: one try, longer
                c.max_cutbacks = 0
                try:
                    pt = c.step(guard=False)
                except SolverError as err:
                    point["free_step"] = str(err)
                    failures.append(f"ε = {n * eps:.3g}: {err}")
                    continue
                finally:
                    c.snes.setTolerances(max_it=max_it)
                    c.max_cutbacks = cutbacks
                    secant.destroy()
                shift = c.w0.copy()
                shift.axpy(-1.0, state)
                along = np.array([v.dot(shift) for v in psis])
                asymmetry = self._symmetry_defect(shift, group)
                shift.destroy()
                cos = float(ray @ along / max(np.linalg.norm(along), 1e-300))
                point.update(free_step="landed", ray_cos=cos, ray_distance=float(np.linalg.norm(along)) / eps,
                             symmetry_defect=asymmetry, newton_iterations=pt.newton_iterations)
                if cos >= 0.9 and np.linalg.norm(along) >= (n - 1) * eps and asymmetry <= 0.05:
                    return pt
                failures.append(f"ε = {n * eps:.3g}: the free step left the {group} ray (cos = {cos:.3f}, "
                                f"|Φᵀ(w − w*)| = {np.linalg.norm(along) / eps:.3g} ε, {asymmetry:.2g} of its power "
                                f"outside the {group} patterns)")
        except SolverError as err:
            failures.append(str(err))
        finally:
            for w, _ in points:
                w.destroy()
        c.step_index, c.arclength = step0, arc0
        raise SolverError(f"branch switching at p = {p_star:.6g} along the {group} ray failed: no free step "
                          f"stayed on the ray ({'; '.join(failures)})", load=p_star)

    def _symmetry_defect(self, vec, group):
        """The share of the harmonic power (levels 1 … lmax) of the normal displacement of the
        state-layout Vec ``vec`` outside the patterns fixed by ``group`` (a Schoenflies name of
        :func:`~fem_shells.shapes.symmetry.point_groups`, standard orientation): 0 for a field
        with that symmetry; for C∞v, the m ≠ 0 share about z."""
        if group not in self._fixed_projectors:
            gens = point_groups(self.projector.lmax)[group]
            self._fixed_projectors[group] = [fixed_space(l, gens) for l in range(1, self.projector.lmax + 1)]
        _, c, _ = self.projector.power(self.problem.displacement_of(vec))
        total = outside = 0.0
        for l, F in enumerate(self._fixed_projectors[group], start=1):
            cl = c[l * l:(l + 1) ** 2]
            total += float(cl @ cl)
            outside += float(cl @ cl - np.sum((F.T @ cl) ** 2))
        return outside / max(total, 1e-300)

    def _stop_reason(self, prev, pt):
        s = self.s
        if s["until_pressure"] and (prev.pressure - s["until_pressure"]) * (pt.pressure - s["until_pressure"]) <= 0:
            return "until_pressure"
        if s["until_volume_ratio"] and (prev.volume_ratio - s["until_volume_ratio"]) * \
                (pt.volume_ratio - s["until_volume_ratio"]) <= 0:
            return "until_volume_ratio"
        first = self.points[0]
        if len(self.points) > 3 and abs(pt.pressure - first["pressure"]) <= 0.5 * pt.ds * self.pc and \
                abs(pt.volume_ratio - first["volume_ratio"]) <= 1e-6 + 0.5 * pt.ds:
            return "returned_to_start"
        if self.stop:
            return self.stop(pt)
        return None

    def jump_directions(self, entry, state, tangent):
        """Where a cycle's jump perturbs the located critical ``state``: the path tangent at a
        fold; at a bifurcation the first critical mode (:func:`critical_direction`), whose l is
        recorded in ``entry``."""
        if entry["type"] == "fold":
            return [tangent]
        _, vecs = self.cont.critical_modes(state, 1)
        modes = [(v, self.problem.displacement_of(v)) for v in vecs]
        entry["l"] = int(np.argmax(self.projector.power(modes[0][1])[0][1:]) + 1)
        return [critical_direction(modes, self.projector)]

    def destroy(self):
        self.cont.destroy()
