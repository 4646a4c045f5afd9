"""Pseudo-arclength continuation (solvers/continuation.py) on a problem with exact folds.

The mixed one-dof shallow arch of tests/arch_problem.py has the exact path
p(w) = w(w − 1)(w − 2) with folds at w = 1 ∓ 1/√3, p = ±2/(3√3), and one
negative eigenvalue of the condensed tangent U'' = 3w² − 6w + 2 between them
(pressure control).  Its tangent has a −1 "σ block" (saddle_negatives = 1).
"""
import math
import sys
from pathlib import Path

import pytest
from petsc4py import PETSc

sys.path.insert(0, str(Path(__file__).parent))
from arch_problem import FOLD_P, ArchProblem, TwoDofProblem, exact_pressure  # noqa: E402

from fem_shells import compat  # noqa: E402
from fem_shells.solvers.continuation import ArcLengthContinuation  # noqa: E402
from fem_shells.solvers.errors import SolverError  # noqa: E402
from fem_shells.solvers.newton import solve_parameter_path  # noqa: E402

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast

W_FOLDS = (1.0 - 1.0 / math.sqrt(3.0), 1.0 + 1.0 / math.sqrt(3.0))


def trace(augmented="auto", steps=30, ds=0.1, corrector="bordered"):
    prob = ArchProblem()
    cont = ArcLengthContinuation(prob, pressure_scale=1.0, ds=ds, ds_max=0.2, augmented=augmented,
                                 corrector=corrector)
    pts = [(cont.start(), 0.0)]
    folds = []
    for _ in range(steps):
        prev = pts[-1][0]
        pt = cont.step()
        w = float(prob.state_vector.getArray()[0])
        if cont.fold_indicator(prev) * cont.fold_indicator(pt) < 0:
            cp, state, tangent, tp = cont.locate("fold", tol=1e-10)
            folds.append((float(state.getArray()[0]), cp.pressure, prev.negative_pressure,
                          pt.negative_pressure))
        pts.append((pt, w))
    cont.destroy()
    return pts, folds


@pytest.mark.parametrize("augmented", ["auto", "always"])
def test_arch_path_through_both_folds(augmented):
    """The path follows p(w) through the fold, back down past the second fold and up again."""
    pts, folds = trace(augmented)
    ws = [w for _, w in pts]
    assert max(ws) > 2.5 and min(ws) == 0.0          # went through both folds and beyond
    err = max(abs(pt.pressure - exact_pressure(w)) for pt, w in pts)
    assert err < 1e-10, err
    # the negative count: 0 before the first fold, 1 between the folds, 0 after the second
    for pt, w in pts:
        expected = 1 if W_FOLDS[0] < w < W_FOLDS[1] else 0
        assert pt.negative_pressure == expected, (w, pt.negative_pressure)
        assert pt.negative_volume == 0      # one dof: nothing is left under volume control
    # the steps are uniform in arc length: ds² = Δw² + Δp² (weights 1, p_s = 1)
    for (a, wa), (b, wb) in zip(pts, pts[1:]):
        chord = math.hypot(wb - wa, b.pressure - a.pressure)
        assert b.ds * (1 - 1e-12) <= chord < 1.1 * b.ds   # ⟨t, ΔX⟩ = ds: the chord is longer


def test_arch_folds_located():
    """Both folds to 1e-6 in w (and p to 1e-10), the count changing by one across each."""
    _, folds = trace()
    assert len(folds) == 2
    (w1, p1, n1a, n1b), (w2, p2, n2a, n2b) = folds
    assert abs(w1 - W_FOLDS[0]) < 1e-6 and abs(w2 - W_FOLDS[1]) < 1e-6, (w1, w2)
    assert abs(p1 - FOLD_P) < 1e-10 and abs(p2 + FOLD_P) < 1e-10
    assert (n1a, n1b, n2a, n2b) == (0, 1, 1, 0)


@pytest.mark.skipif(not compat.HAS_SNES_NEWTONAL, reason="PETSc < 3.22 has no SNESNEWTONAL")
def test_arch_newtonal_corrector():
    """PETSc's SNESNEWTONAL as the step corrector goes round both folds on the exact path
    (to its tolerance: residual ≤ rtol = 1e-9 of the unit load); the folds, located by the
    bordered corrector from its points, to 1e-6 in w; the exact negative counts."""
    pts, folds = trace(corrector="newtonal")
    ws = [w for _, w in pts]
    assert max(ws) > 2.5 and min(ws) == 0.0
    err = max(abs(pt.pressure - exact_pressure(w)) for pt, w in pts)
    assert err < 1e-8, err
    for pt, w in pts:
        assert pt.negative_pressure == (1 if W_FOLDS[0] < w < W_FOLDS[1] else 0), (w, pt.negative_pressure)
    assert len(folds) == 2
    (w1, p1, *_), (w2, p2, *_) = folds
    assert abs(w1 - W_FOLDS[0]) < 1e-6 and abs(w2 - W_FOLDS[1]) < 1e-6, (w1, w2)
    assert abs(p1 - FOLD_P) < 1e-10 and abs(p2 + FOLD_P) < 1e-10


def test_newtonal_refused_where_petsc_lacks_it(monkeypatch, tmp_path):
    """corrector = 'newtonal' on a PETSc without SNESNEWTONAL (Debian 12's 3.18; simulated on
    the current stack): the solver refuses with the reason, a run exits 2 naming the field and
    writes nothing."""
    from fem_shells.cli import main

    monkeypatch.setattr(compat, "HAS_SNES_NEWTONAL", False)
    with pytest.raises(ValueError, match="no SNESNEWTONAL"):
        ArcLengthContinuation(ArchProblem(), pressure_scale=1.0, corrector="newtonal")
    scene = tmp_path / "scene.toml"
    scene.write_text('[shell]\nfvk = 1000.0\n[mesh]\nsize = 0.5\n[analysis.path]\ncorrector = "newtonal"\n')
    out = tmp_path / "out"
    assert main(["run", str(scene), "-o", str(out)]) == 2
    assert not out.exists() or not any(out.iterdir())


def test_arch_cutback_and_snes_options():
    """A step too long for max_it = 1 is cut back until Newton converges in one iteration;
    -snes_* options in petsc_options reach the corrector's SNES."""
    prob = ArchProblem()
    cont = ArcLengthContinuation(prob, pressure_scale=1.0, ds=0.2, ds_max=0.2, ds_min=1e-8,
                                 petsc_options={"snes_max_it": "1", "snes_rtol": "1e-3"})
    assert cont.snes.getTolerances()[3] == 1
    cont.start()
    pt = cont.step()
    assert pt.ds < 0.2 and pt.newton_iterations == 1
    w = float(prob.state_vector.getArray()[0])
    assert abs(pt.pressure - exact_pressure(w)) < 1e-3
    cont.destroy()


def test_arch_cycle_jumps_at_both_folds():
    """Loading–unloading cycle of the arch: up to p_max = 1, down to p_min = −1 (its lower fold
    is at negative pressure).  The upper jump is at the
    fold p_f = 2/(3√3) onto the far branch root of p(w) = p_f (w > 2), the lower jump at
    −p_f onto the near root (w < 0); hysteresis 2 p_f; each jump lowers Π = U + pV and
    lands on a stable state."""
    import numpy as np

    from fem_shells.analyses.cycle import run_cycle

    prob = ArchProblem()
    cont = ArcLengthContinuation(prob, pressure_scale=1.0, ds=0.1, ds_max=0.1)
    res = run_cycle(cont, p_max=1.0, p_min=-1.0, amplitude=0.05, locate_tol=1e-10)
    assert abs(res["upper_jump_pressure"] - FOLD_P) < 1e-10
    assert abs(res["lower_jump_pressure"] + FOLD_P) < 1e-10
    assert abs(res["hysteresis"] - 2 * FOLD_P) < 1e-9
    up, down = res["jumps"]
    roots_up = np.roots([1, -3, 2, -FOLD_P])        # w(w-1)(w-2) = p_f
    roots_down = np.roots([1, -3, 2, FOLD_P])
    w_far = max(r.real for r in roots_up if abs(r.imag) < 1e-9)
    w_near = min(r.real for r in roots_down if abs(r.imag) < 1e-9)
    # V = 1 - w for the arch
    assert abs(up["volume_ratio_after"] - (1 - w_far)) < 1e-8
    assert abs(down["volume_ratio_after"] - (1 - w_near)) < 1e-8
    for j in (up, down):
        assert j["type"] == "fold" and j["negative_after"] == 0
        assert j["potential_after"] < j["potential_before"]
    assert prob.pressure.value <= -1.0 and float(prob.state_vector.getArray()[0]) < 0
    cont.destroy()


def test_arch_cycle_with_one_leg_stops_loaded_past_its_jump():
    """legs = 1: the loading leg alone, through its jump at the upper fold p_f = 2/(3√3), to
    the first point past p_max = 0.5 on the far branch (w > 2), and no unloading."""
    from fem_shells.analyses.cycle import run_cycle

    prob = ArchProblem()
    cont = ArcLengthContinuation(prob, pressure_scale=1.0, ds=0.1, ds_max=0.1)
    legs = []
    res = run_cycle(cont, p_max=0.5, p_min=-1.0, amplitude=0.05, locate_tol=1e-10, legs=1,
                    emit=lambda pt, leg: legs.append(leg))
    jump, = res["jumps"]
    assert abs(jump["pressure"] - FOLD_P) < 1e-10 and res["lower_jump_pressure"] is None
    assert set(legs) == {0}
    w = float(prob.state_vector.getArray()[0])
    assert prob.pressure.value >= 0.5 and w > 2 and abs(exact_pressure(w) - prob.pressure.value) < 1e-8
    with pytest.raises(ValueError, match="legs must be 1"):
        run_cycle(cont, p_max=0.5, legs=3)
    cont.destroy()


def test_a_step_whose_level_turns_back_without_a_count_change_is_halved(monkeypatch):
    """A fold of p changes the count by one, so a step across which dp/ds changes sign with the
    count unchanged has passed a fold and more: it is taken back and retried at half the step.
    (The arch's first step, made to look so by flipping its dp/ds, is refused once.)"""
    prob = ArchProblem()
    cont = ArcLengthContinuation(prob, pressure_scale=1.0, ds=0.1, ds_max=0.1)
    start = cont.start()
    assert start.dp_ds > 0
    real, tried = cont._step_once, []

    def step_once():
        pt = real()
        tried.append(pt.ds)
        if len(tried) == 1:
            pt.dp_ds = -abs(pt.dp_ds)      # as if the step had turned back in p
        return pt

    monkeypatch.setattr(cont, "_step_once", step_once)
    pt = cont.step()
    assert tried == pytest.approx([0.1, 0.05]) and cont.steps_refused == 1
    assert pt.ds == pytest.approx(0.05) and pt.dp_ds > 0 and pt.negative_pressure == 0
    cont.destroy()


def test_bifurcation_located_by_bisection_on_the_count():
    """The pitchfork of tests/pitchfork_problem.py at p* = 1 exactly: the count (0 → 1) brackets
    it and bisection halves the bracket at every corrected point, so it ends within 1e-10 in
    arc after ceil(log2(ds/1e-10)) points; the bracket's far end is past p* by less than that,
    still on the fundamental path v = 0, and the eigenvalue interpolation 1 − p³ → 0 between
    the bracket's ends is exact to O(bracket²)."""
    from pitchfork_problem import BIFURCATION_P, PitchforkProblem

    prob = PitchforkProblem()
    cont = ArcLengthContinuation(prob, pressure_scale=1.0, ds=0.3, ds_max=0.3)
    prev = cont.start()
    while True:
        pt = cont.step()
        if pt.negative_pressure > 0:
            break
        prev = pt
    assert prev.pressure < BIFURCATION_P < pt.pressure
    cp, state, tangent, tp = cont.locate("bifurcation", tol=1e-10)
    assert cp.negative_pressure == 1 and cp.extra["bracket"] <= 1e-10
    assert cp.extra["evaluations"] == math.ceil(math.log2(pt.ds / 1e-10))
    assert 0 < cp.pressure - BIFURCATION_P < 1e-9, cp.pressure     # arc = √2 Δp on this path
    assert abs(cp.extra["interpolated"]["pressure"] - BIFURCATION_P) < 1e-12
    assert abs(float(state.getArray()[1])) < 1e-12
    cont.destroy()


def test_ldlt_inertia_of_a_known_matrix():
    """LinearSolver.inertia: Sylvester's counts of diag(2, −1, 3, −4, 5) from MUMPS LDLᵀ;
    an LU factor has none."""
    from petsc4py import PETSc

    from fem_shells.solvers.linear import LinearSolver

    A = PETSc.Mat().createAIJ((5, 5), nnz=1, comm=PETSc.COMM_SELF)
    for i, d in enumerate((2.0, -1.0, 3.0, -4.0, 5.0)):
        A.setValue(i, i, d)
    A.assemble()
    ldlt, lu = LinearSolver(PETSc.COMM_SELF, A, {"pc_type": "cholesky"}), LinearSolver(PETSc.COMM_SELF, A)
    assert ldlt.inertia() == (2, 0, 3)
    assert lu.inertia() is None
    for s in (ldlt, lu):
        s.destroy()
    A.destroy()


@pytest.mark.parametrize("options, separate", [(None, False), ({"pc_type": "lu"}, True)])
def test_the_tangent_factor_gives_the_stability_count(options, separate):
    """Default LDLᵀ bordering: the factor that solves for a point's tangent also gives its
    negative count, so no separate LDLᵀ is ever built; with an LU bordering one is. Both give
    the arch's exact counts (1 between the folds, else 0) and its exact path."""
    prob = ArchProblem()
    cont = ArcLengthContinuation(prob, pressure_scale=1.0, ds=0.1, ds_max=0.2, petsc_options=options)
    points = [(cont.start(), 0.0)]
    for _ in range(30):
        pt = cont.step()
        points.append((pt, float(prob.state_vector.getArray()[0])))
    assert (cont._inertia_ldlt is not None) == separate
    assert max(w for _, w in points) > 2.5
    for pt, w in points:
        assert pt.negative_pressure == (1 if W_FOLDS[0] < w < W_FOLDS[1] else 0), (w, pt.negative_pressure)
        assert abs(pt.pressure - exact_pressure(w)) < 1e-10
    cont.destroy()


class SaturatingSpring(TwoDofProblem):
    """R = (f(w) − √3 t, s), f(w) = 2w/(1 + w²): a force that saturates at f(1) = 1, so the
    equilibria w(t) of the load √3 t end at the limit point t = 1/√3 and none exist beyond it
    (an irrational t: no step of the path lands on it)."""

    def __init__(self):
        super().__init__()
        self.t = 0.0

    def assemble_residual(self, b=None):
        b = b or self.state_vector.duplicate()
        w, s = self.values()
        b.setArray([2 * w / (1 + w * w) - math.sqrt(3) * self.t, s])
        return b

    def assemble_jacobian(self, A=None):
        if A is None:
            A = PETSc.Mat().createAIJ((2, 2), nnz=1, comm=self.comm)
        w = self.values()[0]
        A.setValue(0, 0, 2 * (1 - w * w) / (1 + w * w) ** 2)
        A.setValue(1, 1, 1.0)
        A.assemble()
        return A


def test_a_parameter_path_stops_short_of_its_limit_point():
    """Steps that converge (below t = 1/√3) and steps that fail (beyond) alternate near the
    limit point; the path must stop once a step falls below 1/(steps·2^max_cutbacks) = 1/448,
    with the state kept at the last converged t < 1/√3, not creep towards 1/√3 for ever."""
    prob, steps = SaturatingSpring(), 7
    with pytest.raises(SolverError, match="step cut to") as err:
        solve_parameter_path(prob, lambda t: setattr(prob, "t", t), steps=steps, max_cutbacks=6)
    kept = err.value.last_good["parameter"]
    assert 1 / math.sqrt(3) - 2 / steps < kept < 1 / math.sqrt(3) and prob.t == kept
    w = prob.values()[0]
    assert abs(2 * w / (1 + w * w) - math.sqrt(3) * kept) < 1e-10    # the equilibrium of that t
    assert 0 < err.value.load - kept < 1 / (steps * 2**6)     # the step that failed: below the floor
