"""Mesh convergence of the discrete energy (u in [P2]^3 on P2 geometry, sigma in HHJ1).

1. A prescribed smooth non-uniform deformation (the ellipsoid phi = diag(1.1, 0.95, 1) X):
   stretching and bending energy against a fine-mesh reference; fitted rate asserted.
   Measured (reference h = 0.05, gamma = 1e3): errors fall as h^3.5 ... h^4.1 for both terms.
2. No locking: the equilibrium response to a smooth l = 2 normal dead load at
   gamma = 1e6 converges at the same rate as at gamma = 1e2 (the energy and its bending part).
"""
import math

import numpy as np
import pytest
import ufl

from fem_shells.mesh import sphere_mesh
from fem_shells.shell import ShellModel, ShellParameters
from fem_shells.solvers.newton import solve_equilibrium

AXES = np.array([1.1, 0.95, 1.0])


def fitted_rate(h, err):
    return np.polyfit(np.log(h), np.log(err), 1)[0]


def ellipsoid_energies(h, rest="sphere"):
    model = ShellModel(sphere_mesh(size=h), ShellParameters.from_gamma(1e3, rest_curvature=rest))
    model.set_displacement(lambda x: (AXES[:, None] - 1) * x)
    model.solve_moments()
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


def l2_load_response(h, gamma, f0=1e-4):
    """Equilibrium under the dead normal load f = f0 (kappa/R^3) P_2(cos theta) N (linear regime)."""
    params = ShellParameters.from_gamma(gamma)

    def load(model):
        x = ufl.SpatialCoordinate(model.mesh)
        r = ufl.sqrt(ufl.dot(x, x))
        p2 = 0.5 * (3 * (x[2] / r) ** 2 - 1)
        model.load_amplitude = model.constants["young"] * 0 + f0 * params.bending
        return -model.load_amplitude * p2 * ufl.dot(x / r, model.u) * model.dx

    model = ShellModel(sphere_mesh(size=h), params, extra_terms={"load": load})
    res = solve_equilibrium(model, pressure=0.0, steps=1)
    return res.energy["total"], res.energy["bending"]


@pytest.mark.parametrize("gamma", [1e2, 1e6])
def test_no_locking_l2_load(gamma, request):
    hs = np.array([0.4, 0.3, 0.2])
    ref = np.array(l2_load_response(0.1, gamma))
    errs = np.array([np.abs(np.array(l2_load_response(h, gamma)) - ref) for h in hs])
    rates = (fitted_rate(hs, errs[:, 0]), fitted_rate(hs, errs[:, 1]))
    request.config.cache.set(f"fem_shells/no_locking/{gamma:g}", [list(rates), errs[-1].tolist(), ref.tolist()])
    assert rates[0] > 3.0 and rates[1] > 2.5, (gamma, rates, errs, ref)
    assert errs[-1, 0] < 1e-3 * ref[0]
