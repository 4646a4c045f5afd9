"""A two-dof pitchfork posed as a PETSc problem object.

Π(w, v; p) = w²/2 + (1 − w³) v²/2 + v⁴/4 − p w.

The fundamental path is v = 0, w = p; along it the tangent is diag(1, 1 − w³), so the
eigenvalue 1 − p³ crosses 0 at p* = 1 exactly: a symmetric (pitchfork) bifurcation, the
critical mode (0, 1).  No saddle block (saddle_negatives = 0).  The plumbing is
tests/arch_problem.TwoDofProblem's.
"""
from arch_problem import TwoDofProblem
from petsc4py import PETSc

BIFURCATION_P = 1.0


class PitchforkProblem(TwoDofProblem):
    def assemble_residual(self, b=None):
        b = b or self.state_vector.duplicate()
        w, v = self.values()
        b.setArray([w - 1.5 * w * w * v * v - self.pressure.value, (1 - w**3) * v + v**3])
        return b

    def assemble_jacobian(self, A=None):
        if A is None:
            A = PETSc.Mat().createAIJ((2, 2), nnz=2, comm=self.comm)
        w, v = self.values()
        A.setValues([0, 1], [0, 1], [1 - 3 * w * v * v, -3 * w * w * v, -3 * w * w * v, 1 - w**3 + 3 * v * v])
        A.assemble()
        return A

    def energies(self):
        w, v = self.values()
        return {"total": 0.5 * w * w + 0.5 * (1 - w**3) * v * v + 0.25 * v**4}
