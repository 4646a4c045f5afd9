"""Equilibrium analyses of a shell model that need a linear solver but no load path."""
from __future__ import annotations

from fem_shells import compat
from fem_shells.solvers.linear import LinearSolver


def solve_moments(model, petsc_options=None) -> None:
    """Solve the (linear) σ equations of ``model`` at its current displacement u.

    Afterwards ``model.energies()["bending"]`` is the bending energy of the
    current shape: the σ rows of R(u, σ) = 0 are solved with every u dof fixed.
    """
    if not model.has_bending:
        return
    bcs = model.u_bcs()
    A = model.assemble_jacobian(bcs=bcs)
    b = model.assemble_residual(bcs=bcs)
    solver = LinearSolver(model.comm, A, petsc_options=petsc_options, prefix="fem_shells_moments_")
    dx = b.duplicate()
    solver.solve(b, dx)
    compat.petsc_vec(model.state).axpy(-1.0, dx)
    model.state.x.scatter_forward()
    solver.destroy()
    for obj in (A, b, dx):
        obj.destroy()
