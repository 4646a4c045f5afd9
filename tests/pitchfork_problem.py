"""A two-dof pitchfork posed as a PETSc problem object.

Π(w, v; p) = w²/2 + (1 − w³) v²/2 + v⁴/4 − p w.

The fundamental path is v = 0, w = p; along it the tangent is diag(1, 1 − w³), so the
eigenvalue 1 − p³ crosses 0 at p* = 1 exactly: a symmetric (pitchfork) bifurcation, the
critical mode (0, 1).  The crossing eigenvalue is not linear in the arc, so a secant on it
takes more than one step.  No saddle block (saddle_negatives = 0).
"""
from types import SimpleNamespace

from mpi4py import MPI
from petsc4py import PETSc

BIFURCATION_P = 1.0


class PitchforkProblem:
    saddle_negatives = 0
    reference_volume = 1.0

    def __init__(self, comm=MPI.COMM_SELF):
        self.comm = comm
        vec = PETSc.Vec().createSeq(2, comm=comm)
        vec.set(0.0)
        # the two ways a stack's compat.petsc_vec reaches a Function's Vec (dolfinx 0.5 / 0.11)
        self.state = SimpleNamespace(vector=vec, x=SimpleNamespace(petsc_vec=vec))
        self.pressure = SimpleNamespace(value=0.0)

    def update_ghosts(self):
        pass

    def _wv(self):
        w, v = self.state.vector.getArray(readonly=True)
        return float(w), float(v)

    def assemble_residual(self, b=None):
        b = b or self.state.vector.duplicate()
        w, v = self._wv()
        b.setArray([w - 1.5 * w * w * v * v - self.pressure.value, (1 - w**3) * v + v**3])
        return b

    def assemble_dvolume(self, b=None):
        b = b or self.state.vector.duplicate()
        b.setArray([-1.0, 0.0])   # d R / dp ("volume" V = -w)
        return b

    def assemble_jacobian(self, A=None):
        if A is None:
            A = PETSc.Mat().createAIJ((2, 2), nnz=2, comm=self.comm)
        w, v = self._wv()
        A.setValues([0, 1], [0, 1], [1 - 3 * w * v * v, -3 * w * w * v, -3 * w * w * v, 1 - w**3 + 3 * v * v])
        A.assemble()
        return A

    def volume(self):
        return 1.0 - self._wv()[0]

    def energies(self):
        w, v = self._wv()
        return {"total": 0.5 * w * w + 0.5 * (1 - w**3) * v * v + 0.25 * v**4}
