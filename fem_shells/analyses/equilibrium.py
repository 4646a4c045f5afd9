"""Equilibrium analyses of a shell model that need a linear solver but no load path."""
from __future__ import annotations

import dolfinx.fem
import ufl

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


def energy_densities(model) -> dict:
    """Cell averages of the stretching and bending energy densities of the current state.

    {"stretching": W_s e^{2ω}, "bending": ½ σ:A⁻¹σ} (energy per reference area), each a numpy
    array over the local cells in cell order: ∫_T w dA / |T|.  The bending density is the
    complementary form ½ σ:A⁻¹σ, equal to the Koiter density at an equilibrium (σ solved).
    """
    V0 = compat.function_space(model.mesh, ("DG", 0))   # one dof per cell, owned with its cell
    v = ufl.TestFunction(V0)
    dofs = compat.cell_dofs(V0)[:, 0]
    ncells = model.mesh.topology.index_map(2).size_local
    area = dolfinx.fem.assemble_vector(dolfinx.fem.form(v * model.dx)).array
    out = {}
    for name in ("stretching", "bending"):
        if name not in model.energy:
            continue
        integrand = sum(i.integrand() for i in model.energy[name].integrals())
        e = dolfinx.fem.assemble_vector(dolfinx.fem.form(integrand * v * model.dx)).array
        out[name] = (e / area)[dofs[:ncells]]
    return out
