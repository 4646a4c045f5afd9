"""Uniform states of the sphere: numbers fixed by the closed forms of the energy.

Energy of the uniform state phi = lam X (R = 1, Y = 1):
  U_s = pi R^2 Y (lam^2 - 1)^2 / (1 - nu),
  U_b = 4 pi kappa (1 + nu) (lam - c)^2   (c = H0 R = 1 'sphere', 0 'flat'),
  V = 4 pi lam^3 R^3 / 3;
dPi/dlam = 0:  4 pi R^2 Y lam (lam^2 - 1)/(1 - nu) + 8 pi kappa (1 + nu)(lam - c) + 4 pi p lam^2 R^3 = 0.
"""
import math

import dolfinx.fem
import numpy as np
import pytest
from scipy.optimize import brentq

from fem_shells import compat
from fem_shells.mesh import sphere_mesh
from fem_shells.analyses.equilibrium import solve_moments
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.newton import solve_equilibrium

NU = 1.0 / 3.0


def uniform_lambda(p, kappa=0.0, c=1.0, R=1.0, Y=1.0, nu=NU):
    f = lambda l: (4 * math.pi * R**2 * Y * l * (l * l - 1) / (1 - nu)  # noqa: E731
                   + 8 * math.pi * kappa * (1 + nu) * (l - c) + 4 * math.pi * p * l * l * R**3)
    return brentq(f, 0.3, 3.0)


@pytest.fixture(scope="module")
def mesh():
    return sphere_mesh(size=0.3, degree=2)


def test_membrane_inflation_exact_stretch(mesh):
    """Pure membrane, p < 0, up to 10 % stretch: lam = (V/V0)^(1/3) against the exact root."""
    model = ShellModel(mesh, ShellParameters(bending_model="none"))
    lam_target = 1.10
    p_end = -(lam_target**2 - 1) / ((1 - NU) * lam_target)     # exact p for lam = 1.1
    errors = []
    for p in (0.25 * p_end, 0.5 * p_end, p_end):
        res = solve_equilibrium(model, pressure=p, steps=2)
        lam = res.volume_ratio ** (1 / 3)
        errors.append(abs(lam - uniform_lambda(p)))
    assert res.volume_ratio ** (1 / 3) >= 1.0999
    assert max(errors) < 1e-4, errors
    # uniform (up to the rigid motion left by the pins): |phi_i - phi_j| = lam |X_i - X_j|
    X = model.x_ref.x.array.reshape(-1, 3)
    x = X + model.displacement().x.array.reshape(-1, 3)
    i, j = np.triu_indices(len(X), 1)
    ratio = np.linalg.norm(x[i] - x[j], axis=1) / np.linalg.norm(X[i] - X[j], axis=1)
    assert np.abs(ratio - lam_target).max() < 1e-3, np.abs(ratio - lam_target).max()


def test_deflation_half_critical_pressure(mesh):
    """Stress-free sphere, gamma = 1e4, p = p_c / 2: uniform contraction, V/V0 = lam^3."""
    params = ShellParameters.from_gamma(1e4)
    model = ShellModel(mesh, params)
    p = 0.5 * params.critical_pressure
    res = solve_equilibrium(model, pressure=p, steps=2)
    lam = uniform_lambda(p, kappa=params.bending, c=1.0)
    assert res.newton_iterations >= 1
    assert abs(res.volume_ratio - lam**3) < 1e-5, (res.volume_ratio, lam**3)
    assert set(res.energy) >= {"stretching", "bending", "total"}
    assert res.newton_iterations > 0
    # stretching energy against its closed form at the computed stretch
    lam_h = res.volume_ratio ** (1 / 3)
    us = math.pi * (lam_h**2 - 1) ** 2 / (1 - NU)
    assert abs(res.energy["stretching"] - us) < 1e-3 * us


def test_volume_control_inverts_pressure_control(mesh):
    params = ShellParameters.from_gamma(1e4)
    model = ShellModel(mesh, params)
    p = 0.5 * params.critical_pressure
    res_p = solve_equilibrium(model, pressure=p, steps=2)
    model.state.x.array[:] = 0.0
    model.state.x.scatter_forward()
    model.pressure.value = 0.0
    res_v = solve_equilibrium(model, volume_ratio=res_p.volume_ratio, steps=2)
    assert abs(res_v.volume_ratio - res_p.volume_ratio) < 1e-12
    assert abs(res_v.pressure - p) < 1e-8 * p, (res_v.pressure, p)
    assert abs(res_v.energy["total"] - res_p.energy["total"]) < 1e-9 * res_p.energy["total"]


@pytest.mark.parametrize("rest, c", [("sphere", 1.0), ("flat", 0.0)])
def test_bending_energy_scaled_sphere(mesh, rest, c):
    """phi = lam X: the HHJ bending energy against 4 pi kappa (1 + nu)(lam - c)^2."""
    params = ShellParameters.from_gamma(1e3, rest_curvature=rest)
    model = ShellModel(mesh, params)
    for lam in (0.9, 1.2):
        model.set_displacement(lambda x: (lam - 1) * x)
        solve_moments(model)
        e = model.energies()
        exact = 4 * math.pi * params.bending * (1 + NU) * (lam - c) ** 2
        assert abs(e["bending"] - exact) < 2e-4 * exact, (lam, e["bending"], exact)
        # at sigma-stationarity the Lagrangian equals the bending energy
        assert abs(e["bending_lagrangian"] - e["bending"]) < 1e-10 * exact
        # exact on the discrete surface: C = lam^2 P pointwise, W_s = Y (lam^2 - 1)^2 / (4 (1 - nu))
        area = mesh.comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * model.dx)))
        us = area * (lam**2 - 1) ** 2 / (4 * (1 - NU))
        assert abs(e["stretching"] - us) < 1e-10 * us


def test_rest_state_and_rigid_motion_have_zero_energy_and_residual(mesh):
    params = ShellParameters.from_gamma(1e4)
    model = ShellModel(mesh, params)
    e = model.energies()
    assert abs(e["total"]) < 1e-20
    b = model.assemble_residual(bcs=[])
    assert b.norm() < 1e-12
    b.destroy()
    a = 0.7
    Q = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    Q = Q @ np.array([[1, 0, 0], [0, math.cos(0.4), -math.sin(0.4)], [0, math.sin(0.4), math.cos(0.4)]])
    t = np.array([0.3, -0.2, 0.5])
    model.set_displacement(lambda x: (Q @ x) - x + t[:, None])
    solve_moments(model)
    e = model.energies()
    assert abs(e["stretching"]) < 1e-20 and abs(e["bending"]) < 1e-20, e
    assert abs(model.volume() - model.reference_volume) < 1e-12
    b = model.assemble_residual(bcs=[])
    assert b.norm() < 1e-12, b.norm()
    b.destroy()


def test_bending_energy_scaled_sphere_other_rest_curvature(mesh):
    """rest_mean_curvature H0 = 1.5/R: U_b = 4 pi kappa (1 + nu)(lam - H0 R)^2."""
    params = ShellParameters.from_gamma(1e3, rest_mean_curvature=1.5)
    model = ShellModel(mesh, params)
    model.set_displacement(lambda x: 0.1 * x)
    solve_moments(model)
    exact = 4 * math.pi * params.bending * (1 + NU) * (1.1 - 1.5) ** 2
    assert abs(model.energies()["bending"] - exact) < 2e-4 * exact


def test_constant_conformal_factor_rest_state():
    """omega = const: the rest metric is e^{2 omega} g, i.e. a sphere of radius e^omega R with
    H0 = e^{-omega}/R; phi = e^omega X is then stress free (energy and residual vanish)."""
    import dolfinx.fem
    from petsc4py import PETSc

    mesh = sphere_mesh(size=0.4, degree=2)
    w0 = 0.1
    omega = dolfinx.fem.Constant(mesh, PETSc.ScalarType(w0))
    params = ShellParameters.from_gamma(1e3, rest_mean_curvature=math.exp(-w0))
    model = ShellModel(mesh, params, omega=omega)
    model.set_displacement(lambda x: (math.exp(w0) - 1) * x)
    solve_moments(model)
    e = model.energies()
    assert abs(e["stretching"]) < 1e-24 and abs(e["bending"]) < 1e-24, e
    b = model.assemble_residual(bcs=[])
    assert b.norm() < 1e-12
    b.destroy()
    # and the equilibrium solver finds it from the reference state at p = 0
    model.state.x.array[:] = 0.0
    model.state.x.scatter_forward()
    res = solve_equilibrium(model, pressure=0.0, steps=1)
    assert abs(res.volume_ratio - math.exp(3 * w0)) < 1e-10


def test_conformal_factor_as_function():
    """omega given as a P2 Function (the defects module's form): constant value -> stress-free
    scaled sphere; a non-uniform omega -> a converged, prestressed equilibrium."""
    import dolfinx.fem

    mesh = sphere_mesh(size=0.4, degree=2)
    om = dolfinx.fem.Function(compat.lagrange_space(mesh, 2))
    w0 = 0.1
    om.x.array[:] = w0
    model = ShellModel(mesh, ShellParameters.from_gamma(1e3, rest_mean_curvature=math.exp(-w0)), omega=om)
    model.set_displacement(lambda x: (math.exp(w0) - 1) * x)
    solve_moments(model)
    e = model.energies()
    assert abs(e["stretching"]) < 1e-24 and abs(e["bending"]) < 1e-24, e
    om.interpolate(lambda x: 0.05 * x[2])
    model.state.x.array[:] = 0.0
    model.state.x.scatter_forward()
    res = solve_equilibrium(model, pressure=0.0, steps=1)
    assert res.energy["total"] > 1e-6
