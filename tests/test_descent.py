"""The fixed-pressure descent (solvers/descent.py) lands on minima, not on saddles.

A mixed two-well problem with the structure of the HHJ shell: displacements (x, y) and
one "moment" s, Lagrangian L = s q(x) − s²/2 + (y² − 1)²/4 + p V with q = (x² − 1)/√2 and
the "volume" V = y.  At s = q(x), p = 0 it is the energy U = (x² − 1)²/4 + (y² − 1)²/4:
minima at (±1, ±1), saddles at (0, ±1) and (±1, 0), the maximum at (0, 0).  Its tangent
has one negative eigenvalue from the s block (saddle = 1), the others are those of the
condensed Hessian.

From (0, 0.01) the residual's x part s q'(0) is exactly 0, so every Newton-like step
keeps x = 0 and a descent alone ends on the saddle (0, 1).  The descent must find the
saddle's unstable direction (x) and push off it onto the minimum (1, 1) (sign: the
largest entry of the pushed mode is positive), U = 0.

At fixed volume V = y = 1/2 the pressure is the multiplier: the constrained minima are
x = ±1 with p = y − y³ = 3/8 (from R_y = y³ − y + p = 0); x = 0 is a constrained saddle.
"""
import math
import sys
from pathlib import Path

import pytest
from mpi4py import MPI
from petsc4py import PETSc

sys.path.insert(0, str(Path(__file__).parent))
from arch_problem import Load  # noqa: E402

from fem_shells.solvers.descent import descend  # noqa: E402
from fem_shells.solvers.errors import SolverError  # noqa: E402

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast

SQ2 = math.sqrt(2.0)


class TwoWells:
    saddle_negatives = 1

    def __init__(self, x, y):
        self.comm = MPI.COMM_SELF
        vec = PETSc.Vec().createSeq(3, comm=self.comm)
        vec.setArray([x, y, (x * x - 1) / SQ2])
        self.state_vector = vec
        self.pressure = Load(0.0)

    def update_ghosts(self):
        pass

    def values(self):
        return [float(v) for v in self.state_vector.getArray(readonly=True)]

    def assemble_residual(self, b=None):
        b = b or self.state_vector.duplicate()
        x, y, s = self.values()
        b.setArray([s * SQ2 * x, y**3 - y + self.pressure.value, (x * x - 1) / SQ2 - s])
        return b

    def assemble_dvolume(self, b=None):
        b = b or self.state_vector.duplicate()
        b.setArray([0.0, 1.0, 0.0])
        return b

    def volume(self):
        return self.values()[1]

    def assemble_jacobian(self, A=None):
        if A is None:
            A = PETSc.Mat().createAIJ((3, 3), nnz=3, comm=self.comm)
        x, y, s = self.values()
        A.setValues([0, 1, 2], [0, 1, 2], [s * SQ2, 0, SQ2 * x, 0, 3 * y * y - 1, 0, SQ2 * x, 0, -1])
        A.assemble()
        return A

    def weight(self):
        w = self.state_vector.duplicate()
        w.setArray([1.0, 1.0, 0.0])
        return w


def test_descent_pushes_off_the_symmetric_saddle():
    prob = TwoWells(0.0, 0.01)
    stats = descend(prob, prob.weight(), saddle=1, atol=1e-12, amplitude=0.05)
    x, y, s = prob.values()
    assert stats["rounds"] == 1 and stats["negative"] == 0
    assert abs(x - 1) < 1e-10 and abs(y - 1) < 1e-10 and abs(s) < 1e-10


def test_descent_without_pushes_reports_the_saddle():
    """With no push allowed the descent stops on (0, 1) and says so (one negative direction)."""
    prob = TwoWells(0.0, 0.01)
    with pytest.raises(SolverError, match="1 negative directions"):
        descend(prob, prob.weight(), saddle=1, atol=1e-12, max_rounds=0)
    x, y, _ = prob.values()
    assert x == 0.0 and abs(y - 1) < 1e-10


def test_descent_at_fixed_volume_finds_the_constrained_minimum():
    """At V = y = 1/2 from x = 0 (p = 0, off equilibrium): the constrained saddle x = 0 is
    left by one push, the landing is x = 1, y = 1/2 and the multiplier p = 3/8."""
    prob = TwoWells(0.0, 0.5)
    stats = descend(prob, prob.weight(), saddle=1, atol=1e-12, amplitude=0.05, volume=0.5)
    x, y, s = prob.values()
    assert stats["rounds"] == 1 and stats["negative"] == 0
    assert abs(x - 1) < 1e-10 and abs(y - 0.5) < 1e-12 and abs(s) < 1e-10
    assert abs(prob.pressure.value - 0.375) < 1e-10


def test_fixed_volume_descent_survives_a_volume_drift_in_the_flow_regime():
    """From a state off the volume (y = 0.51 for V* = 1/2) with a small τ (a flow step): the
    volume-correcting pressure step (V − V*)/s, s = gᵀ(J + M/τ)⁻¹g ≈ τ, is 10 p-units at
    τ = 1e-3 and grows as τ is cut.  Uncapped, every step was refused (‖R‖ ×10) and τ cut
    until MUMPS met a null pivot (SolverError).  Capped at max_step · pressure_scale per
    step, the descent lands on the constrained minimum x = 1, y = 1/2, p = 3/8."""
    prob = TwoWells(0.5, 0.51)
    with pytest.raises(SolverError):
        descend(prob, prob.weight(), saddle=1, atol=1e-12, volume=0.5, tau=1e-3)
    prob = TwoWells(0.5, 0.51)
    stats = descend(prob, prob.weight(), saddle=1, atol=1e-12, volume=0.5, tau=1e-3, pressure_scale=1.0)
    x, y, s = prob.values()
    assert stats["negative"] == 0
    assert abs(x - 1) < 1e-10 and abs(y - 0.5) < 1e-12 and abs(s) < 1e-10
    assert abs(prob.pressure.value - 0.375) < 1e-10
