"""Mesh convergence of the discrete energy (u in [P2]^3 on P2 geometry, sigma in HHJ1).

1. A prescribed smooth non-uniform deformation (the ellipsoid phi = diag(1.1, 0.95, 1) X):
   stretching and bending energy against a fine-mesh reference; fitted rate asserted.
   Measured (reference h = 0.05, gamma = 1e3): errors fall as h^3.5 ... h^4.1 for both terms.
2. No locking: the equilibrium response to a smooth l = 2 normal dead load at
   gamma = 1e6 converges at the same rate as at gamma = 1e2 (the energy and its bending part),
   against the exact linear response of the sphere (theory.zonal_load_energies).
"""

import numpy as np
import pytest
import dolfinx.fem
import ufl
from petsc4py import PETSc

from fem_shells.mesh import sphere_mesh
from fem_shells.analyses.equilibrium import solve_moments
from fem_shells.physics import theory
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.newton import solve_equilibrium

AXES = np.array([1.1, 0.95, 1.0])


def fitted_rate(h, err):
    return np.polyfit(np.log(h), np.log(err), 1)[0]


def ellipsoid_energies(h, rest="sphere"):
    model = ShellModel(sphere_mesh(size=h), ShellParameters.from_gamma(1e3, rest_curvature=rest))
    model.set_displacement(lambda x: (AXES[:, None] - 1) * x)
    solve_moments(model)
    e = model.energies()
    return e["stretching"], e["bending"]


def _convergence(hs, h_ref, rest):
    ref = np.array(ellipsoid_energies(h_ref, rest))
    errs = np.array([np.abs(np.array(ellipsoid_energies(h, rest)) - ref) for h in hs])
    return errs, ref


@pytest.mark.parametrize("rest", ["sphere", "flat"])
def test_ellipsoid_energy_rate_degree2(rest):
    hs = np.array([0.4, 0.3, 0.2])
    errs, ref = _convergence(hs, 0.1, rest)
    rs, rb = fitted_rate(hs, errs[:, 0]), fitted_rate(hs, errs[:, 1])
    # expected h^4 (P2 geometry and displacement; HHJ1 moments); reference at h = 0.1
    # contaminates the finest error by ~6 %
    assert rs > 3.3 and rb > 3.0, (rest, rs, rb, errs, ref)
    assert errs[-1, 0] < 3e-5 * ref[0] and errs[-1, 1] < 3e-4 * ref[1]


@pytest.mark.slow
def test_ellipsoid_energy_rate_degree2_fine():
    hs = np.array([0.4, 0.3, 0.2, 0.15, 0.1])
    errs, ref = _convergence(hs, 0.05, "sphere")
    assert fitted_rate(hs, errs[:, 0]) > 3.7 and fitted_rate(hs, errs[:, 1]) > 3.5


#: amplitude of the l = 2 dead load in units of Y (R = 1): the response is linear to O(f0), so
#: the nonlinear energy departs from the exact linear one by O(1e-7), far below the smallest
#: discretisation error asserted (~1e-4 at h = 0.2); a load of 1e-3 would put it above
L2_LOAD = 1e-7


def l2_load_response(h, gamma, f0=L2_LOAD):
    """Equilibrium under the dead normal load f = f0 Y/R P_2(cos theta) N (small: linear regime)."""
    params = ShellParameters.from_gamma(gamma)

    def load(model):
        x = ufl.SpatialCoordinate(model.mesh)
        r = ufl.sqrt(ufl.dot(x, x))
        p2 = 0.5 * (3 * (x[2] / r) ** 2 - 1)
        model.load_amplitude = dolfinx.fem.Constant(model.mesh, PETSc.ScalarType(f0))
        return -model.load_amplitude * p2 * ufl.dot(x / r, model.u) * model.dx

    model = ShellModel(sphere_mesh(size=h), params, extra_terms={"load": load})
    res = solve_equilibrium(model, pressure=0.0, steps=1)
    return res.energy["total"], res.energy["bending"]


@pytest.fixture(scope="module")
def l2_study():
    """Per γ: the mesh sizes, the relative errors of (stored, bending) energy against the exact
    linear response, and the FEM's (stored, bending) energies."""
    hs = np.array([0.4, 0.3, 0.2])
    out = {}
    for gamma in (1e2, 1e6):
        params = ShellParameters.from_gamma(gamma)
        ref = np.array(theory.zonal_load_energies(2, L2_LOAD, params.young, params.poisson, params.bending))
        fem = np.array([l2_load_response(h, gamma) for h in hs])
        out[gamma] = (hs, np.abs(fem - ref) / ref, fem)
    return out


def test_no_locking_l2_load(l2_study):
    """Total energy of the response converges at the same rate (and no worse) at gamma = 1e6
    as at gamma = 1e2, at the element's energy rate h^4 (P2 geometry and displacement, HHJ1;
    3.3 allows for the coarse meshes).  A locking discretisation would be too stiff at 1e6:
    a larger error and a lower pre-asymptotic rate."""
    rates = {g: fitted_rate(hs, errs[:, 0]) for g, (hs, errs, _) in l2_study.items()}
    assert rates[1e2] > 3.3 and rates[1e6] > 3.3, rates
    assert abs(rates[1e6] - rates[1e2]) < 0.7, rates
    assert l2_study[1e6][1][-1, 0] <= 2.0 * l2_study[1e2][1][-1, 0]


def test_bending_part_converges_when_resolved(l2_study):
    """The bending part of the response: h^4 at gamma = 1e2.  At gamma = 1e6 the bending
    length R gamma^(-1/4) = 0.03 R is far below these meshes and the bending part (2.5e-5 of
    the total in the exact response) is pre-asymptotic: not asserted."""
    hs, errs, _ = l2_study[1e2]
    assert fitted_rate(hs, errs[:, 1]) > 3.3
    fem = l2_study[1e6][2][-1]
    assert fem[1] < 1e-4 * fem[0]   # membrane-dominated at 1e6 (the FEM's bending, h = 0.2)
