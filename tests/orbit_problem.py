"""A circle of equilibria broken by a weak term, posed as a PETSc problem object.

Π(x, y; p) = r⁴/4 − r²/2 + δ y²/2 + p V,   V = −r²/2,   r² = x² + y².

At δ = 0 every point of the circle r² = 1 + p is an equilibrium: the problem is invariant
under rotations (the orbit), and its tangent J = (r² − 1 − p) I + 2wwᵀ has the null
direction T w = (−y, x) along the circle.  A small δ breaks the symmetry as a mesh breaks a
sphere's: J's eigenvalue along the circle becomes δ cos 2θ (negative for 45° < θ < 135°),
and only θ = 0, π/2, … are equilibria.  Held at the angle θ by the phase condition
⟨T w_k, w − w_k⟩ = 0 with a multiplier μ on the unit vector g = T w/|T w|, the solution of
R + μ g = 0 is exact: its radial part gives r² = 1 + p − δ sin²θ and its part along g
μ = −δ r sin θ cos θ; J restricted to g⊥ (the radial direction) is 2r² > 0.
"""
import math

from arch_problem import TwoDofProblem
from petsc4py import PETSc

DELTA = 1e-6


def exact_radius(p, theta, delta=DELTA):
    return math.sqrt(1.0 + p - delta * math.sin(theta) ** 2)


def exact_orbit_force(p, theta, delta=DELTA):
    """|μ g| / |p dV| = δ r |sin θ cos θ| / (|p| r)."""
    return delta * abs(math.sin(theta) * math.cos(theta)) / abs(p)


class CircleProblem(TwoDofProblem):
    def __init__(self, delta=DELTA, **kw):
        self.delta = delta
        super().__init__(**kw)

    def set_angle(self, p, theta):
        """The phase-conditioned solution at load p and angle θ."""
        r = exact_radius(p, theta, self.delta)
        self.state_vector.setArray([r * math.cos(theta), r * math.sin(theta)])
        self.pressure.value = p

    def assemble_residual(self, b=None):
        b = b or self.state_vector.duplicate()
        x, y = self.values()
        s = x * x + y * y - 1.0 - self.pressure.value
        b.setArray([s * x, s * y + self.delta * y])
        return b

    def assemble_jacobian(self, A=None):
        if A is None:
            A = PETSc.Mat().createAIJ((2, 2), nnz=2, comm=self.comm)
        x, y = self.values()
        s = x * x + y * y - 1.0 - self.pressure.value
        A.setValues(range(2), range(2), [s + 2 * x * x, 2 * x * y, 2 * x * y, s + 2 * y * y + self.delta])
        A.assemble()
        return A

    def assemble_dvolume(self, b=None):
        b = b or self.state_vector.duplicate()
        x, y = self.values()
        b.setArray([-x, -y])
        return b

    def volume(self):
        x, y = self.values()
        return 1.0 - 0.5 * (x * x + y * y)

    def energies(self):
        x, y = self.values()
        r2 = x * x + y * y
        return {"total": 0.25 * r2 * r2 - 0.5 * r2 + 0.5 * self.delta * y * y}

    def rotation(self, w):
        """T w = (−y, x): the orbit's tangent at the state-layout Vec w (a new Vec)."""
        x, y = (float(v) for v in w.getArray(readonly=True))
        t = w.duplicate()
        t.setArray([-y, x])
        return [t]
