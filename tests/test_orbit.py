"""Phase conditions of the arc-length continuation (ArcLengthContinuation.hold_orbit) on a
circle of equilibria whose symmetry a weak term breaks (tests/orbit_problem.py): the
held path keeps its angle, its radius and multiplier are the exact ones, and its counts
leave the orbit's direction out."""
import math

import pytest
from orbit_problem import CircleProblem, exact_orbit_force, exact_radius

from fem_shells.solvers.continuation import ArcLengthContinuation
from fem_shells.solvers.errors import SolverError

pytestmark = pytest.mark.fast

THETA = math.radians(60.0)      # J's eigenvalue along the circle, δ cos 2θ, is negative here


def _held_path(control, steps=8):
    problem = CircleProblem()
    problem.set_angle(0.2, THETA)
    cont = ArcLengthContinuation(problem, pressure_scale=1.0, ds=0.1, ds_max=0.1, control=control)
    cont.hold_orbit(problem.rotation)
    points = [cont.start(+1.0)]
    for _ in range(steps):
        points.append(cont.step())
        x, y = problem.values()
        points[-1].extra["angle"] = math.atan2(y, x)
        points[-1].extra["radius"] = math.hypot(x, y)
    return problem, cont, points


@pytest.mark.parametrize("control", ["pressure", "volume"])
def test_held_path_keeps_its_angle_with_the_exact_radius_and_force(control):
    """θ fixed to round-off; r² = 1 + p − δ sin²θ and |μg|/|p dV| = δ|sin θ cos θ|/|p| exactly
    (to the corrector's tolerance); both counts 0, though J itself has one negative
    eigenvalue (δ cos 2θ) along the orbit."""
    problem, cont, points = _held_path(control)
    assert points[-1].pressure > 0.8
    for pt in points[1:]:
        assert pt.extra["angle"] == pytest.approx(THETA, abs=1e-12)
        assert pt.extra["radius"] == pytest.approx(exact_radius(pt.pressure, THETA), abs=1e-11)
        assert pt.extra["orbit_force"] == pytest.approx(exact_orbit_force(pt.pressure, THETA), rel=1e-6)
        assert pt.negative_pressure == 0 and pt.negative_volume == 0
    neg, _, _ = cont._inertia()
    assert neg == 1
    cont.destroy()


def test_without_the_phase_condition_the_corrector_fails_on_the_orbit():
    """The reason for holding: unheld, the corrector's Jacobian is near-singular along the
    circle (eigenvalue δ cos 2θ against 2r²) and the first step does not converge."""
    problem = CircleProblem()
    problem.set_angle(0.2, THETA)
    cont = ArcLengthContinuation(problem, pressure_scale=1.0, ds=0.1, ds_max=0.1)
    cont.start(+1.0)
    with pytest.raises(SolverError, match="step 1"):
        cont.step()
    cont.destroy()


def test_a_checkpoint_restores_into_the_same_orbit_only():
    """The multipliers travel with the checkpoint; restoring them into a continuation that
    holds no orbit is refused, naming the fix."""
    problem, cont, points = _held_path("pressure", steps=2)
    arrays = cont.state_arrays()
    assert len(arrays["mu"]) == 1
    fresh = ArcLengthContinuation(CircleProblem(), pressure_scale=1.0, ds=0.1)
    with pytest.raises(ValueError, match="hold the same orbit"):
        fresh.restore(arrays, points[-1])
    held = ArcLengthContinuation(problem, pressure_scale=1.0, ds=0.1)
    held.hold_orbit(problem.rotation)
    held.restore(arrays, points[-1])
    pt = held.step()
    x, y = problem.values()
    assert math.atan2(y, x) == pytest.approx(THETA, abs=1e-12)
    assert pt.extra["orbit_force"] == pytest.approx(exact_orbit_force(pt.pressure, THETA), rel=1e-6)
    for c in (cont, fresh, held):
        c.destroy()
