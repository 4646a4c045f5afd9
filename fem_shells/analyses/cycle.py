"""The loading–unloading cycle under pressure control (the paper's protocol, docs/theory.md).

Legs: p from the start up to ``p_max``, then down to 0, each traced by
pseudo-arclength continuation.  When the traced branch loses stability (its
negative count under pressure control leaves 0: a fold or a bifurcation) the
critical point is located and the shell jumps to a stable state at that
pressure: the critical state is perturbed along the critical direction (the
path tangent at a fold, oriented the way the path was going; the first
critical mode at a bifurcation, both signs tried) by ``amplitude`` in the arc
norm, then relaxed at fixed p by the energy-decreasing pseudo-transient solve
(:func:`fem_shells.solvers.descent.descend`).  A jump is accepted only when the
landing state is an equilibrium with negative count 0 (MUMPS inertia) and a
lower Π = U + pV than the critical state, is not the critical state
itself (|ΔV|/V0 > 10 × amplitude²) and is admissible — for the shell, encloses
a positive volume (the model has no self-contact: the stress-free sphere under pressure has no stable
buckled state and its descent runs through itself to V < 0, which is refused
with a SolverError); the leg then continues from it.

``run_cycle`` knows no shells: it drives an ArcLengthContinuation and reports
through callbacks, so tests pose it on a problem with an exact answer.
"""
from __future__ import annotations

from fem_shells import compat
from fem_shells.solvers.descent import descend
from fem_shells.solvers.errors import SolverError


def _potential(problem, p):
    return problem.energies()["total"] + p * problem.volume()


def run_cycle(cont, p_max, p_min=0.0, amplitude=0.02, emit=None, on_critical=None, on_jump=None, max_steps=400,
              locate_tol=1e-6, petsc_options=None, admissible=None):
    """Cycle of ``cont`` (an ArcLengthContinuation at an equilibrium) up to p_max and down to p_min.

    emit(point, leg) is called per converged point; on_critical(entry, state, tangent) per located
    critical point and may return a list of direction Vecs to perturb along (default: the
    tangent); on_jump(entry, state_before) after each accepted jump (the problem is at the
    landing state); admissible(volume_ratio) -> bool refuses landings (the shell: V > 0).  Returns {"jumps": [...], "upper_jump_pressure", "lower_jump_pressure",
    "hysteresis"}."""
    prob = cont.p
    jumps = []
    steps = 0
    for leg, (direction, target) in enumerate(((+1.0, p_max), (-1.0, p_min))):
        pt = cont.start(direction)
        if emit:
            emit(pt, leg)
        while steps < max_steps:
            prev = pt
            pt = cont.step()
            steps += 1
            if emit:
                emit(pt, leg)
            lost = prev.negative_pressure == 0 and pt.negative_pressure > 0
            if lost:
                fold = cont.fold_indicator(prev) * cont.fold_indicator(pt) < 0
                cp, state, tangent, tp = cont.locate("fold" if fold else "bifurcation", tol=locate_tol)
                entry = {"type": "fold" if fold else "bifurcation", "pressure": cp.pressure,
                         "volume_ratio_before": cp.volume_ratio, "leg": leg}
                directions = (on_critical(entry, state, tangent) if on_critical else None) or [tangent]
                jumps.append(_jump(cont, prob, cp, state, directions, amplitude, entry, petsc_options,
                                   admissible))
                if on_jump:
                    on_jump(jumps[-1], state)
                pt = cont.start(direction)
                if emit:
                    emit(pt, leg)
                continue
            if (pt.pressure - target) * direction >= 0:
                break
        else:
            raise SolverError(f"cycle: {max_steps} steps without reaching p = {target:.6g} (leg {leg})")
    up = [j for j in jumps if j["leg"] == 0]
    down = [j for j in jumps if j["leg"] == 1]
    out = {"jumps": jumps, "upper_jump_pressure": up[0]["pressure"] if up else None,
           "lower_jump_pressure": down[0]["pressure"] if down else None}
    out["hysteresis"] = (out["upper_jump_pressure"] - out["lower_jump_pressure"]
                         if up and down else None)
    return out


def _jump(cont, prob, cp, state, directions, amplitude, entry, petsc_options, admissible):
    """Perturb the critical ``state`` along each direction (± for bifurcations) and relax; the
    first landing that is stable, lowers Π and leaves the critical state is taken."""
    p = cp.pressure
    x = compat.petsc_vec(prob.state)
    prob.pressure.value = p
    state.copy(x)
    cont._ghosts()
    pi_before = _potential(prob, p)
    tried = []
    signs = (1.0,) if entry["type"] == "fold" else (1.0, -1.0)
    for d in directions:
        for sign in signs:
            state.copy(x)
            x.axpy(sign * amplitude / cont.norm(d, 0.0), d)
            cont._ghosts()
            try:
                its = descend(prob, cont.weight, atol=cont.snes.getTolerances()[1], petsc_options=petsc_options,
                              ghosts=cont._ghosts)
            except SolverError as err:
                tried.append(str(err))
                continue
            neg = cont._inertia()[0] - cont.saddle
            pi_after = _potential(prob, p)
            v = prob.volume() / cont.v0
            moved = abs(v - cp.volume_ratio) > 10 * amplitude**2 and (admissible is None or admissible(v))
            tried.append({"negative": neg, "potential_after": pi_after, "volume_ratio": v})
            if neg == 0 and pi_after < pi_before and moved:
                entry.update(volume_ratio_after=v, potential_before=pi_before, potential_after=pi_after,
                             negative_after=neg, descent_iterations=its)
                return entry
    raise SolverError(f"cycle: no stable state found by the jump at p = {p:.6g} ({entry['type']}): {tried}",
                      load=p)
