"""Newton's method with load stepping on PETSc (KSP preonly + LU/MUMPS).

The solver knows nothing of shells: it needs a
:class:`~fem_shells.solvers.protocols.NewtonProblem` (the state as a PETSc Vec, the
pressure, residual/tangent/dV assembly, the volume, the energies), and optionally
``residual_blocks()`` (rows and reference norms of the convergence test).

Pressure control: R(w; p) = 0 at the prescribed p, stepped from the current
value.  Volume control: p is a global unknown (Lagrange multiplier of
V(w) = V*), handled by bordering: two solves with one factorisation per
Newton iteration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import LinearSolver


@dataclass
class EquilibriumResult:
    """A converged equilibrium (a failed solve raises SolverError instead)."""

    pressure: float
    volume: float
    volume_ratio: float
    energy: dict
    newton_iterations: int          # total over all load steps
    steps: int = 0
    history: list = field(default_factory=list)  # one dict per Newton iteration


class NewtonSolver:
    """Newton iteration for one load value, pressure or volume control.

    Scale-free convergence test (the same for any units of the problem): the residual
    rows come in blocks (``problem.residual_blocks()``: name, owned rows, reference
    norm f_b, fixed at the start of the solve; for a shell "u" with f_u = the norm of
    the pressure load at the shell's pressure scale, and "sigma" measured apart), and

        ‖R_b‖ <= atol + rtol f_b  for every block,  |V − V*| <= 1e-12 V0,
        ‖dw_u‖_inf <= stol (‖w_u‖_inf + L),  L = V0^(1/3)

    (the increment on the "u" rows; at iteration 0 the residual test alone).  A
    problem without ``residual_blocks`` is one block with f = max(1, |p|) ‖dV‖.
    Backtracking line search on the merit Σ_b ‖R_b‖/f_b + |V − V*|/V0 (halving up to
    ``max_halvings`` times).  Where no halving decreases it, the solve fails at once: the
    exact Newton direction decreases every block's norm at the rate ‖R_b‖ for a small
    enough step, so a direction that does not within 2^-max_halvings of its length comes
    from a (nearly) singular tangent, with no solution near (a load step past a fold);
    iterating on to ``max_it`` only wanders, and a load-stepping caller halves its step
    instead.  History records per iteration: ``residual`` (‖R‖),
    ``residual_<block>`` (‖R_b‖/f_b), ``volume_error``, ``pressure``, ``increment``.
    """

    def __init__(self, problem, petsc_options=None, prefix=None, rtol=1e-10, atol=0.0, stol=1e-9,
                 max_it=25, max_halvings=6):
        self.p = problem
        self.rtol, self.atol, self.stol = rtol, atol, stol
        self.max_it, self.max_halvings = max_it, max_halvings
        self.A = problem.assemble_jacobian()
        self.b = problem.assemble_residual()
        self.dV = problem.assemble_dvolume()
        self.dw = self.b.duplicate()
        self.z = self.b.duplicate()
        self.w0 = self.b.duplicate()
        self.lin = LinearSolver(problem.comm, self.A, petsc_options, prefix)

    def destroy(self):
        for o in (self.A, self.b, self.dV, self.dw, self.z, self.w0):
            o.destroy()
        self.lin.destroy()

    def _x(self):
        return self.p.state_vector

    def _blocks(self):
        if hasattr(self.p, "residual_blocks"):
            return self.p.residual_blocks()
        rows = np.arange(self.b.getLocalSize(), dtype=np.int32)
        return [("all", rows, max(1.0, abs(float(self.p.pressure.value))) * self.dV.norm())]

    def _block_norms(self, vec, blocks):
        a = vec.array_r
        local = [float(np.sum(a[rows] ** 2)) for _, rows, _ in blocks]
        return [math.sqrt(v) for v in self.p.comm.allreduce(np.array(local), op=MPI.SUM)]

    def _max_on(self, vec, rows):
        a = vec.array_r
        return self.p.comm.allreduce(float(np.abs(a[rows]).max()) if len(rows) else 0.0, op=MPI.MAX)

    def _residual_norms(self, target_volume, blocks):
        self.p.assemble_residual(self.b)
        norms = self._block_norms(self.b, blocks)
        g = self.p.volume() - target_volume if target_volume is not None else 0.0
        return norms, g

    def solve(self, pressure=None, target_volume=None, log=None):
        """Solve at fixed ``pressure`` (pressure control) or with V = ``target_volume``
        (the pressure is then the unknown multiplier, starting from its value).
        Returns (iterations, history); raises SolverError on failure (the state and
        pressure are then restored to their values on entry)."""
        prob = self.p
        vol_ctrl = target_volume is not None
        x = self._x()
        w_entry = x.copy()
        p_entry = float(prob.pressure.value)
        if not vol_ctrl:
            prob.pressure.value = pressure
        history = []
        prob.assemble_dvolume(self.dV)
        blocks = self._blocks()
        refs = [max(f, 1e-300) for _, _, f in blocks]
        u_rows = blocks[0][1]
        vscale = max(abs(prob.reference_volume), 1e-300)
        length = vscale ** (1.0 / 3.0)
        norms, g = self._residual_norms(target_volume, blocks)

        def merit(norms, g):
            return sum(n / f for n, f in zip(norms, refs)) + abs(g) / vscale

        def residual_small(norms, g):
            return (all(n <= self.atol + self.rtol * f for n, f in zip(norms, refs))
                    and abs(g) <= 1e-12 * vscale)

        inc = math.inf
        reason = "iteration limit reached"
        try:
            for it in range(self.max_it + 1):
                rec = {"iteration": it, "residual": math.sqrt(sum(n * n for n in norms)),
                       "volume_error": g / vscale, "pressure": float(prob.pressure.value), "increment": inc}
                rec.update({f"residual_{name}": n / f for (name, _, _), n, f in zip(blocks, norms, refs)})
                history.append(rec)
                if log:
                    log(rec)
                if not all(math.isfinite(v) for v in (*norms, g)):
                    reason = "residual is not finite"
                    break
                if residual_small(norms, g) and (it == 0 or inc <= self.stol * (self._max_on(x, u_rows) + length)):
                    return it, history
                if it == self.max_it:
                    break
                # Newton direction: J dw = R (the step is -dw)
                prob.assemble_jacobian(self.A)
                self.lin.set_operator(self.A)
                self.lin.solve(self.b, self.dw)
                dp = 0.0
                if vol_ctrl:
                    # bordering: J z = dV;  step -(dw + dp z), dp from dV.step = -g
                    prob.assemble_dvolume(self.dV)
                    self.lin.solve(self.dV, self.z)
                    dp = (g - self.dV.dot(self.dw)) / self.dV.dot(self.z)
                    self.dw.axpy(dp, self.z)
                x.copy(self.w0)
                p0 = float(prob.pressure.value)
                merit_old = merit(norms, g)
                alpha = 1.0
                for _ in range(self.max_halvings + 1):
                    self.w0.copy(x)
                    x.axpy(-alpha, self.dw)
                    prob.update_ghosts()
                    if vol_ctrl:
                        prob.pressure.value = p0 + alpha * dp
                    norms_new, g_new = self._residual_norms(target_volume, blocks)
                    merit_new = merit(norms_new, g_new)
                    if math.isfinite(merit_new) and (merit_new <= (1 - 1e-4 * alpha) * merit_old
                                                     or residual_small(norms_new, g_new)):
                        break
                    alpha *= 0.5
                else:
                    # no step down to 2^-max_halvings of the Newton step decreases the merit,
                    # which the exact Newton direction does for a small enough step unless the
                    # tangent is (nearly) singular along it: no solution near (past a fold)
                    reason = (f"the line search found no decrease of the residual in {self.max_halvings} "
                              f"halvings of the Newton step (a singular tangent: past a fold?)")
                    break
                rec["step_length"] = alpha
                inc = alpha * self._max_on(self.dw, u_rows)
                norms, g = norms_new, g_new
        except SolverError as e:
            history.append({"error": str(e)})
            reason = str(e)
        w_entry.copy(x)
        prob.update_ghosts()
        prob.pressure.value = p_entry
        w_entry.destroy()
        raise SolverError(f"Newton did not converge ({reason})", history=history)


def _out_of_cutbacks(cut: int, dt: float, steps: int, max_cutbacks: int) -> bool:
    """A load or parameter path gives up: ``cut`` failures in a row beyond ``max_cutbacks``, or
    a step ``dt`` below the floor 1/(steps·2^max_cutbacks) that the cutbacks can reach."""
    return cut > max_cutbacks or dt < 0.5**max_cutbacks / steps * (1 - 1e-12)


def _last_attempt(error: SolverError) -> str:
    """What a step's failed last Newton attempt says of itself: its error and its residuals."""
    return f"the last attempt: {error}, residuals {[h['residual'] for h in error.history if 'residual' in h]}"


def solve_equilibrium(model, pressure=None, volume_ratio=None, steps=10, petsc_options=None,
                      options_prefix=None, progress=None, max_cutbacks=6, rtol=1e-10, atol=0.0,
                      stol=1e-9, max_it=25) -> EquilibriumResult:
    """Equilibrium of ``model`` under pressure control (``pressure``) or volume control
    (``volume_ratio`` = V*/V0, V0 = model.reference_volume).

    The load goes from the current state (its pressure, its volume) to the target in
    ``steps`` equal increments; a failed step is halved (up to ``max_cutbacks`` times
    in a row).  ``petsc_options`` (dict) and ``options_prefix`` configure the KSP
    (default preonly + LU MUMPS).  ``progress(record)`` is called per Newton iteration
    and per converged step.  On failure raises :class:`SolverError` (step, load,
    history) with the model's state and pressure left at the last converged step.
    """
    if (pressure is None) == (volume_ratio is None):
        raise ValueError("give exactly one of pressure= or volume_ratio=")
    steps = max(int(steps), 1)
    newton = NewtonSolver(model, petsc_options, options_prefix, rtol=rtol, atol=atol, stol=stol,
                          max_it=max_it)
    vol_ctrl = volume_ratio is not None
    v0 = model.reference_volume
    start = model.volume() / v0 if vol_ctrl else float(model.pressure.value)
    target = float(volume_ratio if vol_ctrl else pressure)
    history = []
    total_it = 0
    t, dt = 0.0, 1.0 / steps
    cut = 0
    step = 0
    try:
        while t < 1.0 - 1e-14:
            dt = min(dt, 1.0 - t)
            load = start + (t + dt) * (target - start)

            def log(rec, step=step, load=load):
                rec = dict(rec, step=step, load=load)
                history.append(rec)
                if progress:
                    progress(rec)
            try:
                if vol_ctrl:
                    its, _ = newton.solve(target_volume=load * v0, log=log)
                else:
                    its, _ = newton.solve(pressure=load, log=log)
            except SolverError as e:
                cut += 1
                if _out_of_cutbacks(cut, dt, steps, max_cutbacks):
                    last = {"pressure": float(model.pressure.value), "volume_ratio": model.volume() / v0}
                    raise SolverError(
                        f"Newton failed at step {step}, load {load:.6g} "
                        f"({'V/V0' if vol_ctrl else 'p'}), after {max_cutbacks} cutbacks; last converged "
                        f"state kept (p = {last['pressure']:.6g}, V/V0 = {last['volume_ratio']:.6g}); "
                        f"{_last_attempt(e)}", step=step, load=load, history=history, last_good=last) from None
                dt *= 0.5
                continue
            total_it += its
            t += dt
            step += 1
            cut = 0
            dt = min(2.0 * dt, 1.0 / steps)   # grow back after a cutback
            if progress:
                progress({"step": step, "load": load, "converged": True, "newton_iterations": its})
    finally:
        newton.destroy()
    vol = model.volume()
    return EquilibriumResult(float(model.pressure.value), vol, vol / v0, model.energies(),
                             total_it, step, history)


@dataclass
class ParameterPathResult:
    """Steps of :func:`solve_parameter_path`: one dict per converged step (t, Newton iterations)."""

    steps: list
    cutbacks: int
    newton_iterations: int


def solve_parameter_path(problem, set_parameter, steps=10, before_step=None, petsc_options=None,
                         options_prefix=None, progress=None, max_cutbacks=6, rtol=1e-10, atol=1e-12,
                         stol=1e-9, max_it=25) -> ParameterPathResult:
    """Follow the equilibria of ``problem`` at its current pressure while a parameter t of its
    energy goes from 0 to 1 in ``steps`` equal increments.

    ``set_parameter(t)`` changes the problem (e.g. scales a coefficient Function);
    ``before_step(t)`` (optional) may change the initial guess of each step. A failed
    step is halved (the parameter and state go back to the last converged t) up to
    ``max_cutbacks`` times in a row and never below 1/(steps·2^max_cutbacks): near a limit
    point of the path in t, where its equilibria end, steps that converge and steps that
    fail alternate and t creeps towards the limit point without reaching it.  Then
    :class:`SolverError` names the step, t and the residuals. ``progress(record)`` is called
    per Newton iteration, converged step and cutback (``"cutback": True``, with the t it
    retries).
    """
    steps = max(int(steps), 1)
    newton = NewtonSolver(problem, petsc_options, options_prefix, rtol=rtol, atol=atol, stol=stol,
                          max_it=max_it)
    pressure = float(problem.pressure.value)
    saved = problem.state_vector.copy()
    records, total_it, cuts_total = [], 0, 0
    t, dt, cut, step = 0.0, 1.0 / steps, 0, 0
    try:
        while t < 1.0 - 1e-14:
            dt = min(dt, 1.0 - t)
            t_new = t + dt
            set_parameter(t_new)
            problem.state_vector.copy(saved)
            if before_step:
                before_step(t_new)

            def log(rec, step=step, t_new=t_new):
                if progress:
                    progress(dict(rec, step=step, parameter=t_new))
            try:
                its, _ = newton.solve(pressure=pressure, log=log)
            except SolverError as e:
                set_parameter(t)
                saved.copy(problem.state_vector)
                problem.update_ghosts()
                cut += 1
                cuts_total += 1
                if _out_of_cutbacks(cut, dt, steps, max_cutbacks):
                    raise SolverError(
                        f"Newton failed at parameter step {step}, t = {t_new:.6g}, with the step cut to "
                        f"{dt:.3g}; state kept at t = {t:.6g}; {_last_attempt(e)}",
                        step=step, load=t_new, history=e.history, last_good={"parameter": t}) from None
                dt *= 0.5
                if progress:
                    progress({"step": step, "parameter": t_new, "cutback": True, "retry_parameter": t + dt})
                continue
            t, step, cut = t_new, step + 1, 0
            total_it += its
            records.append({"parameter": t, "newton_iterations": its})
            dt = min(2.0 * dt, 1.0 / steps)
            if progress:
                progress({"step": step, "parameter": t, "converged": True, "newton_iterations": its})
    finally:
        newton.destroy()
        saved.destroy()
    return ParameterPathResult(records, cuts_total, total_it)
