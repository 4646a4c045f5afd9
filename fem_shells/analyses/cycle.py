"""The loading–unloading cycle under pressure control or volume control (docs/theory.md).

Pressure control (the issue's protocol): p from the start up to ``p_max``, then down to
``p_min``.  Volume control (the paper's deflation, and Surface Evolver's in
docs/evolver.md): V/V0 from the start down to ``v_min``, then back up to ``v_max``.  Each
leg is traced by pseudo-arclength continuation.  When the traced branch loses stability
(its negative count under the cycle's control leaves 0: a fold — of p(s) under pressure
control, of V(s) under volume control — or a bifurcation) the critical point is located
and the shell jumps to a stable state at that pressure (volume): the critical state is
perturbed along the critical direction (the path tangent at a fold, oriented the way the
path was going; the first critical mode at a bifurcation, both signs tried) by
``amplitude`` in the arc norm, then relaxed at fixed p (fixed V, p the multiplier) by the
energy-decreasing pseudo-transient solve with its pushes off saddles
(:func:`fem_shells.solvers.descent.descend`).  A jump is accepted only when the landing
state is an equilibrium with negative count 0 (MUMPS inertia; under volume control the
count on dV·δw = 0) and a potential lower than the critical state's — Π = U + pV at fixed
p, U at fixed V — by more than 10⁻⁹ of it (so it is not the critical state itself, whose
potential a return would reproduce to round-off; a nearby landing off a weak, supercritical
bifurcation is accepted) and is admissible — for the shell, encloses a positive volume without
crossing itself (the model has no self-contact: the stress-free sphere under pressure has
no stable buckled state and its descent runs through itself to V < 0, which is refused
with a SolverError); the leg then continues from it.  A loss of stability found in the step
that passes the leg's end is not jumped from: the leg ends there.  The leg restarts from a
landing with a quarter of the step (a full step can converge onto another branch:
docs/theory.md, "The cycle").

``run_cycle`` knows no shells: it drives an ArcLengthContinuation and reports
through callbacks, so tests pose it on a problem with an exact answer.
"""
from __future__ import annotations

from fem_shells.solvers.descent import descend
from fem_shells.solvers.errors import SolverError


def _potential(problem, p, control):
    return problem.energies()["total"] + (p * problem.volume() if control == "pressure" else 0.0)


def run_cycle(cont, p_max=None, p_min=0.0, amplitude=0.02, emit=None, on_critical=None, on_jump=None, max_steps=400,
              locate_tol=1e-6, admissible=None, log=None, v_min=None, v_max=None, legs: int = 2):
    """Cycle of ``cont`` (an ArcLengthContinuation at an equilibrium, its control deciding the
    protocol): pressure control up to p_max and down to p_min; volume control down to
    V/V0 = v_min and up to v_max.  ``legs = 1``: the loading (deflation) leg only, ending at
    its first point past p_max (v_min) — a loaded state reached through its jumps.

    emit(point, leg) is called per converged point; on_critical(entry, state, tangent) per located
    critical point and may return a list of direction Vecs to perturb along (default: the
    tangent); on_jump(entry, state_before) after each accepted jump (the problem is at the
    landing state); admissible(volume_ratio) -> bool refuses landings (the shell: V > 0); log: a
    logger for the descent's pushes off saddles.  Returns {"control", "jumps": [...],
    "upper_jump_pressure", "lower_jump_pressure", "hysteresis" = p_upper − p_lower (the pressures
    before the jumps), "steps_refused" (steps the continuation's guards took back); volume control
    also "upper_jump_volume_ratio", "lower_jump_volume_ratio" and "hysteresis_volume_ratio" =
    V_lower − V_upper)."""
    prob = cont.p
    control = cont.control
    if control == "pressure":
        ends, by, level = ((+1.0, p_max), (-1.0, p_min)), "pressure", (lambda pt: pt.pressure)
    else:
        ends, by, level = ((-1.0, v_min), (+1.0, v_max)), "volume", (lambda pt: pt.volume_ratio)
    if legs not in (1, 2):
        raise ValueError(f"legs must be 1 (loading only) or 2 (loading and unloading), got {legs!r}")
    jumps = []
    steps = 0
    for leg, (direction, target) in enumerate(ends[:legs]):
        pt = cont.start(direction, by=by)
        if emit:
            emit(pt, leg)
        while steps < max_steps:
            prev = pt
            pt = cont.step()
            steps += 1
            if emit:
                emit(pt, leg)
            past = (level(pt) - target) * direction >= 0
            if prev.negative(control) == 0 and pt.negative(control) > 0 and not past:
                fold = cont.fold_indicator(prev) * cont.fold_indicator(pt) < 0
                cp, state, tangent, tp = cont.locate("fold" if fold else "bifurcation", tol=locate_tol)
                entry = {"type": "fold" if fold else "bifurcation", "pressure": cp.pressure,
                         "volume_ratio_before": cp.volume_ratio, "leg": leg,
                         "locate_evaluations": cp.extra.get("evaluations"), "locate_bracket": cp.extra.get("bracket")}
                directions = (on_critical(entry, state, tangent) if on_critical else None) or [tangent]
                jumps.append(_jump(cont, prob, cp, state, directions, amplitude, entry, admissible, log))
                if on_jump:
                    on_jump(jumps[-1], state)
                # restart with a quarter step (it grows back as Newton converges): a full step off
                # a landing far from the branch traced so far can converge onto another branch
                cont.ds = max(0.25 * cont.ds, cont.ds_min)
                pt = cont.start(direction, by=by)
                if emit:
                    emit(pt, leg)
                continue
            if past:       # the leg's end (a loss of stability in this last step is not jumped from)
                break
        else:
            raise SolverError(f"cycle: {max_steps} steps without reaching {by} {target:.6g} (leg {leg})")
    up = [j for j in jumps if j["leg"] == 0]
    down = [j for j in jumps if j["leg"] == 1]
    out = {"control": control, "jumps": jumps, "upper_jump_pressure": up[0]["pressure"] if up else None,
           "lower_jump_pressure": down[0]["pressure"] if down else None}
    out["hysteresis"] = out["upper_jump_pressure"] - out["lower_jump_pressure"] if up and down else None
    out["steps_refused"] = cont.steps_refused     # taken back by the step guards (count, turn)
    if control == "volume":
        out["upper_jump_volume_ratio"] = up[0]["volume_ratio_before"] if up else None
        out["lower_jump_volume_ratio"] = down[0]["volume_ratio_before"] if down else None
        out["hysteresis_volume_ratio"] = (out["lower_jump_volume_ratio"] - out["upper_jump_volume_ratio"]
                                          if up and down else None)
    return out


def _jump(cont, prob, cp, state, directions, amplitude, entry, admissible, log):
    """Perturb the critical ``state`` along each direction (± for bifurcations) and relax at the
    critical pressure (volume); the first landing that is stable, lowers the potential and leaves
    the critical state is taken."""
    control = cont.control
    p = cp.pressure
    x = prob.state_vector
    prob.pressure.value = p
    state.copy(x)
    prob.update_ghosts()
    pi_before = _potential(prob, p, control)
    volume = cp.volume if control == "volume" else None
    tried = []
    signs = (1.0,) if entry["type"] == "fold" else (1.0, -1.0)
    for d in directions:
        for sign in signs:
            state.copy(x)
            prob.pressure.value = p
            x.axpy(sign * amplitude / cont.norm(d, 0.0), d)
            prob.update_ghosts()
            try:
                stats = descend(prob, cont.weight, saddle=cont.saddle, atol=cont.snes.getTolerances()[1],
                                amplitude=amplitude, log=log, volume=volume,
                                pressure_scale=cont.ps)
            except SolverError as err:
                tried.append(str(err))
                continue
            p_after = float(prob.pressure.value)
            pi_after = _potential(prob, p_after, control)
            v = prob.volume() / cont.v0
            # lower by more than round-off: a return to the critical state itself has its potential
            lower = pi_after < pi_before - 1e-9 * abs(pi_before)
            neg = stats["negative"]          # the landing's count, read by the descent's own LDLᵀ of J
            tried.append({"negative": neg, "potential_after": pi_after, "volume_ratio": v, "pressure": p_after})
            if neg == 0 and lower and (admissible is None or admissible(v)):
                entry.update(volume_ratio_after=v, pressure_after=p_after, potential_before=pi_before,
                             potential_after=pi_after, negative_after=neg, descent_iterations=stats["iterations"],
                             descent_factorisations=stats["factorisations"], descent_pushes=stats["rounds"])
                return entry
    raise SolverError(f"cycle: no stable state found by the jump at p = {p:.6g}"
                      f"{f', V/V0 = {cp.volume_ratio:.6g}' if control == 'volume' else ''} ({entry['type']}): "
                      f"{tried}", load=p)
