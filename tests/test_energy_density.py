"""Cellwise energy densities (analyses.equilibrium.energy_densities), what the demos colour by."""
import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_shells.analyses.equilibrium import energy_densities
from fem_shells.mesh import sphere_mesh
from fem_shells.physics import theory
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.newton import solve_equilibrium

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast


def test_densities_of_the_uniform_compressed_sphere():
    """Integrated over the cells they are the energies (an identity); on the uniform state φ = λX
    under pressure the stretching density is W_s = Y ε²/(1 − ν), ε = (λ² − 1)/2, everywhere."""
    params = ShellParameters.from_gamma(100.0, young=100.0)
    model = ShellModel(sphere_mesh(1.0, 0.5, 2, comm=MPI.COMM_SELF), params)
    p = 0.3 * params.critical_pressure
    solve_equilibrium(model, pressure=p, steps=2)
    rho = energy_densities(model)
    import dolfinx.fem
    import ufl

    from fem_shells import compat

    V0 = compat.function_space(model.mesh, ("DG", 0))
    area = dolfinx.fem.assemble_vector(dolfinx.fem.form(ufl.TestFunction(V0) * model.dx)).array
    area = area[compat.cell_dofs(V0)[:, 0]]
    energies = model.energies()
    assert float(rho["stretching"] @ area) == pytest.approx(energies["stretching"], rel=1e-10)
    assert float(rho["bending"] @ area) == pytest.approx(energies["bending"], rel=1e-10)
    lam = theory.uniform_equilibrium_stretch(p, params.young, params.poisson, params.bending)
    eps = (lam**2 - 1) / 2
    exact = params.young * eps**2 / (1 - params.poisson)
    # P2 geometry of a h = 0.5 R mesh: the discrete sphere's area is 4π to ~1e-3, the strain of
    # its uniform state as good; 2 % on the density (quadratic in the strain) allows for it
    assert np.max(np.abs(rho["stretching"] / exact - 1)) < 0.02
    assert math.isclose(float(rho["stretching"] @ area) / area.sum(), exact, rel_tol=0.02)
