"""The chord corrector (``snes_lag_jacobian -2``: the factor of the last point's tangent
serves every corrector iteration) follows the same exact path as the Newton corrector,
with fewer factorisations; the kept LDLᵀ of the stability check reads the same inertia
as a fresh one.  Problem: the one-dof shallow arch of tests/arch_problem.py, exact
path p(w) = w(w − 1)(w − 2), one negative eigenvalue between its folds."""
import math
import sys
from pathlib import Path

from petsc4py import PETSc

sys.path.insert(0, str(Path(__file__).parent))
from arch_problem import ArchProblem, exact_pressure  # noqa: E402

from fem_shells.solvers.continuation import ArcLengthContinuation  # noqa: E402
import pytest

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast

W_FOLDS = (1.0 - 1.0 / math.sqrt(3.0), 1.0 + 1.0 / math.sqrt(3.0))


def fresh_negatives(J):
    """Negative pivots of a new MUMPS LDLᵀ of J (no state kept)."""
    ksp = PETSc.KSP().create(J.getComm())
    ksp.setOperators(J)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("cholesky")
    pc.setFactorSolverType("mumps")
    pc.setFactorSetUpSolverType()
    pc.getFactorMatrix().setMumpsIcntl(24, 1)
    ksp.setUp()
    neg = pc.getFactorMatrix().getInertia()[0]
    ksp.destroy()
    return int(neg)


def trace(options, max_steps=200):
    prob = ArchProblem()
    cont = ArcLengthContinuation(prob, pressure_scale=1.0, ds=0.1, ds_max=0.2, petsc_options=options,
                                 prefix=f"chord_test_{len(options)}_")
    factorisations = [0]
    factor = cont._factor

    def counted():
        factorisations[0] += bool(cont._J_fresh)
        return factor()
    cont._factor = counted
    pts = [(cont.start(), 0.0)]
    while pts[-1][1] < 2.0 and len(pts) <= max_steps:
        pt = cont.step()
        w = float(prob.state_vector.getArray()[0])
        assert pt.negative_pressure == fresh_negatives(cont.J) - cont.saddle
        pts.append((pt, w))
    cont.destroy()
    return pts, factorisations[0]


def test_chord_corrector_same_path_fewer_factorisations():
    newton, n_newton = trace({})
    chord, n_chord = trace({"snes_lag_jacobian": "-2"})
    for pts in (newton, chord):
        ws = [w for _, w in pts]
        assert max(ws) >= 2.0                                  # through both folds (1 ± 1/√3)
        assert max(abs(pt.pressure - exact_pressure(w)) for pt, w in pts) < 1e-9
        for pt, w in pts:
            assert pt.negative_pressure == (1 if W_FOLDS[0] < w < W_FOLDS[1] else 0)
    # chord: one factorisation per step (the tangent's) plus the first corrector Jacobian;
    # Newton: one more per corrector iteration.  (Per path the chord is not cheaper here: it
    # needs more iterations, and the step control aiming at 4 iterations shrinks its steps:
    # 143 points to w = 2 against Newton's 15, measured when this test was written.)
    assert n_chord <= len(chord) + 1
    assert n_chord / len(chord) < 0.75 * n_newton / len(newton)
