"""A shell's loading–unloading loop (or deflation path), with every state kept to look at.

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
from fem_shells.physics.shell import model_shape_arrays
from fem_shells.shapes.spectroscopy import mesh_alm, mesh_noise_floor, spectrum
from fem_shells.solvers.errors import SolverError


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
        self.model.state.x.array[:] = self.states[index]
        self.model.state.x.scatter_forward()
        self.model.pressure.value = self.points[index]["pressure"]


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
        c = scene["analysis.cycle"]
        settings = cycle_settings(c, pc)
        v_start = model.volume() / model.reference_volume
        tracer = PathTracer(model, settings, out, control=scene["load"]["control"], pressure_scale=pc,
                            petsc_options=petsc_options, xdmf=False, log=log, name="cycle")
        tracer.begin()
        leg_now = [0]
        tracer.progress = lambda rec: keep(rec, leg_now[0])

        def emit(pt, leg):
            leg_now[0] = leg
            tracer.emit(pt, branch=leg)

        def on_jump(entry, before):
            entry["index_before"] = len(loop.points) - 1     # the last point traced before the jump
            entry["index_after"] = len(loop.points)          # the landing state, emitted next
            entry["pressure_ratio"] = entry["pressure"] / pc
            loop.jumps.append(entry)

        try:
            loop.summary = run_cycle(tracer.cont, p_max=c["p_max"] or 1.5 * pc, amplitude=c["amplitude"],
                                     emit=emit, on_critical=tracer.jump_directions, on_jump=on_jump,
                                     max_steps=c["max_steps"], locate_tol=settings["locate_tol"],
                                     admissible=lambda v: v > 0, log=log, v_min=c["v_min"], v_max=v_start)
        except SolverError as err:     # the points and jumps so far are kept; the caller says where it stopped
            if not loop.points:
                raise
            loop.summary = {"control": scene["load"]["control"], "jumps": loop.jumps,
                            "failure": f"solver failure (points so far kept): {err}"}
        finally:
            tracer.destroy()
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
