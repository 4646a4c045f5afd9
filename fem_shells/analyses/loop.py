"""A shell's loading–unloading cycle as ``fem-shells run`` and the demos trace it, and the
demos' loop, with every state kept to look at.

:class:`CycleTracer` is the one assembler of ``[analysis.cycle]`` on a shell: the
continuation of :class:`fem_shells.analyses.path.PathTracer` driven by
:func:`fem_shells.analyses.cycle.run_cycle` with every key of the section (``unload``
included), the self-intersection guard on every converged state and every jump's landing,
cycle.csv written as it goes.  ``fem-shells run`` (fem_shells.run) adds its plots and XDMF
files; :func:`trace_loop` keeps the states.

:func:`trace_loop` runs the scene's ``[analysis.cycle]`` (pressure control: load to p_max,
unload to 0, jumping where the branch loses stability; :func:`fem_shells.analyses.cycle.run_cycle`)
or, without one, its ``[analysis.path]`` (pseudo-arclength under the scene's load control, e.g.
a deflation to ``until_volume_ratio``).  Unlike ``fem-shells run``, which writes the path to
disk, it keeps in memory, for every converged point, the record of the path (p, V/V0,
energies, stability), the shape spectrum Q_l and W_l (surface estimator), and a copy of the
state, so that a demo can render the shell at any numbered state afterwards
(:meth:`Loop.restore`).  Serial or parallel (each rank keeps its own part of the state).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from fem_shells.analyses.cycle import run_cycle
from fem_shells.analyses.path import PathTracer, cycle_settings
from fem_shells.analyses.surface import SelfIntersectionError, SurfaceGuard
from fem_shells.physics.shell import model_shape_arrays
from fem_shells.shapes.spectroscopy import mesh_alm, mesh_noise_floor, spectrum
from fem_shells.solvers.errors import SolverError


class CycleTracer:
    """``[analysis.cycle]`` of ``model`` (at its equilibrium) as ``scene`` asks: load to p_max and
    unload to 0 under pressure control, or deflate to v_min and reinflate to the start's volume
    under volume control ([load] control), jumping where the branch loses stability;
    ``unload = false``: the loading (deflation) leg only.

    cycle.csv (+ cycle.xdmf with ``xdmf``, Q_l columns with ``lmax_q``) goes to ``out``;
    ``on_point(record)`` after every converged point, ``on_jump(entry, state_before)`` after
    every accepted jump.  Every converged state is checked for self-intersection
    (:class:`SurfaceGuard`), and a jump's landing must enclose V > 0 without crossing itself.
    ``points``: the records so far (kept when :meth:`run` raises); ``jump_states``: per jump
    the displacement before and after (P2 Functions)."""

    def __init__(self, model, scene, out, petsc_options=None, lmax_q=None, xdmf=False, log=None,
                 on_point=None, on_jump=None):
        self.model, self.log, self.on_jump = model, log, on_jump
        self.cycle, self.pc = scene["analysis.cycle"], scene.derived()["p_c_classical"]
        self.settings = cycle_settings(self.cycle, self.pc)
        self.tracer = PathTracer(model, self.settings, out, control=scene["load"]["control"],
                                 pressure_scale=self.pc, petsc_options=petsc_options, lmax_q=lmax_q, xdmf=xdmf,
                                 log=log, progress=on_point, name="cycle")
        self.points = self.tracer.points
        self.jump_states: list = []

    def run(self) -> dict:
        """run_cycle's summary, each jump and the jump pressures also as ratios to p_c
        ("pressure_ratio", "pressure_after_ratio", "upper_jump_pressure_ratio", ...).
        Raises SolverError, or SelfIntersectionError (a state, or every landing of a jump,
        runs the surface through itself: the model is put back at the last state without)."""
        model, tracer, pc, c, log = self.model, self.tracer, self.pc, self.cycle, self.log
        v_start = model.volume() / model.reference_volume
        tracer.begin()
        guard, crossed = SurfaceGuard(model), []

        def emit(pt, leg):
            tracer.emit(pt, branch=leg)
            guard.check(step=len(tracer.points) - 1, load=pt.pressure)

        def admissible(volume_ratio):
            """A jump's landing must not pass through itself (no contact): V > 0 and no crossing."""
            found = guard.crossing() if volume_ratio > 0 else (0, None)
            if found is not None:
                crossed.append((volume_ratio, found))
            return found is None

        def jumped(entry, before):
            crossed.clear()   # refused landings of a jump that then found a good one
            entry["pressure_ratio"] = entry["pressure"] / pc
            entry["pressure_after_ratio"] = entry["pressure_after"] / pc
            self.jump_states.append((tracer.problem.displacement_of(before), model.displacement()))
            if log:
                log.info("cycle: jump (%s) from p = %.6g = %.4f p_c, V/V0 = %.5f to p = %.6g, V/V0 = %.5f; "
                         "potential %.6g -> %.6g", entry["type"], entry["pressure"], entry["pressure_ratio"],
                         entry["volume_ratio_before"], entry["pressure_after"], entry["volume_ratio_after"],
                         entry["potential_before"], entry["potential_after"])
            if self.on_jump:
                self.on_jump(entry, before)

        try:
            res = run_cycle(tracer.cont, p_max=c["p_max"] or 1.5 * pc, amplitude=c["amplitude"], emit=emit,
                            on_critical=tracer.jump_directions, on_jump=jumped, max_steps=c["max_steps"],
                            locate_tol=self.settings["locate_tol"], admissible=admissible, log=log,
                            v_min=c["v_min"], v_max=v_start, legs=2 if c["unload"] else 1)
        except SolverError as err:
            if not crossed:
                raise
            guard.restore()   # every landing the jump found went through the surface
            raise SelfIntersectionError(
                f"the jump at p = {err.load or float('nan'):.6g} runs the surface through itself (landings at V/V0 = "
                f"{', '.join(f'{v:.4g}' for v, _ in crossed)}, none without crossing); the model has no contact, "
                f"so the cycle stops; the last traced state without intersection is kept (p = {guard.good[1]:.6g})",
                step=len(tracer.points), load=err.load) from err
        for key in ("upper_jump_pressure", "lower_jump_pressure", "hysteresis"):
            res[key + "_ratio"] = res[key] / pc if res[key] is not None else None
        return res

    def destroy(self):
        self.tracer.destroy()


@dataclass
class Loop:
    """points: one dict per converged point (the path record + "Q", "W" lists, "alm" (a_lm,
    a list over l of complex arrays, index m + l), "leg");
    states: the model's state array at each point; jumps / critical: the cycle's jumps,
    the path's critical points; summary: run_cycle's or PathTracer's summary ("failure" says
    why a loop ended early: a solver failure, its points so far kept)."""
    model: object
    points: list = field(default_factory=list)
    states: list = field(default_factory=list)
    jumps: list = field(default_factory=list)
    critical: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)

    def restore(self, index: int) -> None:
        """Put the model in the state of point ``index`` (pressure included)."""
        self.model.restore((self.states[index], self.points[index]["pressure"]))


class _Spectra:
    """The shape spectrum of the model's current state: a_lm (surface estimator), Q_l and
    W_l, on rank 0 and broadcast; the mesh's noise floor of W_l is computed once."""

    def __init__(self, model, lmax):
        self.model, self.lmax, self._arrays = model, lmax, model_shape_arrays
        pts, cells, _ = model_shape_arrays(model)
        self.floor = mesh_noise_floor(pts, cells, lmax=lmax) if model.comm.rank == 0 else None

    def __call__(self) -> dict:
        pts, cells, disp = self._arrays(self.model)
        sp = None
        if self.model.comm.rank == 0:
            alm = mesh_alm(pts, cells, disp, lmax=self.lmax)
            sp = dict(spectrum(alm, self.floor), alm=alm)
        return self.model.comm.bcast(sp, root=0)


def trace_loop(model, scene, out, petsc_options=None, on_point=None, lmax: int = 12, log=None) -> Loop:
    """Trace the loop of ``model`` (at its p = 0 equilibrium, the rest metric ramped in) as
    ``scene`` asks; ``on_point(record)`` after every converged point (a progress bar);
    path/cycle CSV rows and checkpoints go to ``out``.  Returns the :class:`Loop`."""
    loop = Loop(model)
    pc = scene.derived()["p_c_classical"]
    spectra = _Spectra(model, lmax)

    def keep(rec, leg=0):
        sp = spectra()
        rec = dict(rec, Q=list(sp["Q"]), W=list(sp["W"]), alm=sp["alm"], leg=leg)
        loop.points.append(rec)
        loop.states.append(model.state.x.array.copy())
        if on_point:
            on_point(rec)

    if scene.asks("cycle"):
        def indices(entry, before):
            entry["index_before"] = len(loop.points) - 1     # the last point traced before the jump
            entry["index_after"] = len(loop.points)          # the landing state, emitted next
            loop.jumps.append(entry)

        cycle = CycleTracer(model, scene, out, petsc_options=petsc_options, log=log,
                            on_point=lambda rec: keep(rec, rec["branch"]), on_jump=indices)
        try:
            loop.summary = cycle.run()
        except (SolverError, SelfIntersectionError) as err:   # the points and jumps so far are kept
            if not loop.points:
                raise
            what = "solver failure" if isinstance(err, SolverError) else "self-intersection"
            loop.summary = {"control": scene["load"]["control"], "jumps": loop.jumps,
                            "failure": f"{what} (points so far kept): {err}"}
        finally:
            cycle.destroy()
        return loop

    if not scene.asks("path"):
        raise ValueError("trace_loop: the scene has neither [analysis.cycle] nor [analysis.path]")
    tracer = PathTracer(model, scene["analysis.path"], out, control=scene["load"]["control"], pressure_scale=pc,
                        petsc_options=petsc_options, xdmf=False, log=log, progress=keep)
    try:
        loop.summary = tracer.run()
    except SolverError as err:
        if not loop.points:
            raise
        loop.summary = dict(tracer.summary(), stop="solver failure",
                            failure=f"solver failure (points so far kept): {err}")
    finally:
        tracer.destroy()
    loop.critical = tracer.critical
    return loop
