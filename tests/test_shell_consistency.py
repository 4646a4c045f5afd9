"""Consistency of the discrete equations.

Taylor tests: the residual is the derivative of the Lagrangian and the Jacobian that
of the residual (remainders decay as eps^2), under pressure control and for the
bordered volume-control system.  Rigid-mode pins: two different 3-2-1 sets give the
same energy, pressure and shape.
"""
import numpy as np
import pytest
from petsc4py import PETSc

from fem_shells import compat
from fem_shells.mesh import sphere_mesh
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.newton import solve_equilibrium


@pytest.fixture(scope="module")
def mesh():
    return sphere_mesh(size=0.4, degree=2)


def _random_state(model, seed=1, amp=0.02):
    rng = np.random.default_rng(seed)
    model.set_displacement(lambda x: np.vstack([0.05 * np.sin(2 * x[1]) * x[2], 0.04 * x[0] * x[1],
                                                0.03 * np.cos(x[0])]))
    model.state.x.array[:] += amp * rng.standard_normal(model.state.x.array.shape)
    model.state.x.scatter_forward()
    return rng


def _rates(remainders, eps):
    r = np.array(remainders)
    return np.log(r[1:] / r[:-1]) / np.log(eps[1:] / eps[:-1])


@pytest.mark.parametrize("bending_model", ["koiter", "none"])
def test_taylor_pressure_control(mesh, bending_model):
    model = ShellModel(mesh, ShellParameters.from_gamma(1e3, bending_model=bending_model))
    rng = _random_state(model)
    model.pressure.value = 0.7
    w0 = compat.petsc_vec(model.state).copy()
    d = w0.duplicate()
    d.array[:] = 1e-2 * rng.standard_normal(d.array.shape)
    d.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    Pi0 = model.lagrangian_value()
    R0 = model.assemble_residual(bcs=[])
    J0 = model.assemble_jacobian(bcs=[])
    Jd = R0.duplicate()
    J0.mult(d, Jd)
    dPi = R0.dot(d)
    eps = np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])
    rem_e, rem_r = [], []
    Rt = R0.duplicate()
    for e in eps:
        w0.copy(compat.petsc_vec(model.state))
        compat.petsc_vec(model.state).axpy(e, d)
        model.state.x.scatter_forward()
        rem_e.append(abs(model.lagrangian_value() - Pi0 - e * dPi))
        model.assemble_residual(Rt, bcs=[])
        Rt.axpy(-1.0, R0)
        Rt.axpy(-e, Jd)
        rem_r.append(Rt.norm())
    re, rr = _rates(rem_e, eps), _rates(rem_r, eps)
    assert np.all(re > 1.9) and np.all(rr > 1.9), (rem_e, rem_r, re, rr)
    # first-order terms are not small (the test is not vacuous)
    assert abs(dPi) * eps[-1] > 10 * rem_e[-1]


def test_taylor_volume_control(mesh):
    """Bordered system G(w, p) = (R(w) + p dV(w), V(w) - V*) with Jacobian [[J, dV], [dV^T, 0]]."""
    model = ShellModel(mesh, ShellParameters.from_gamma(1e3))
    rng = _random_state(model, seed=3)
    vstar = 0.9 * model.reference_volume
    p0 = 0.4
    model.pressure.value = p0
    w0 = compat.petsc_vec(model.state).copy()
    d = w0.duplicate()
    d.array[:] = 1e-2 * rng.standard_normal(d.array.shape)
    d.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    dp = 0.3
    R0 = model.assemble_residual(bcs=[])
    g0 = model.volume() - vstar
    J0 = model.assemble_jacobian(bcs=[])
    dV0 = model.assemble_dvolume(bcs=[])
    Jd = R0.duplicate()
    J0.mult(d, Jd)
    Jd.axpy(dp, dV0)                        # J d + dV dp
    gd = dV0.dot(d)                          # dV . d
    eps = np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])
    rem = []
    Rt = R0.duplicate()
    for e in eps:
        w0.copy(compat.petsc_vec(model.state))
        compat.petsc_vec(model.state).axpy(e, d)
        model.state.x.scatter_forward()
        model.pressure.value = p0 + e * dp
        model.assemble_residual(Rt, bcs=[])
        Rt.axpy(-1.0, R0)
        Rt.axpy(-e, Jd)
        gr = model.volume() - vstar - g0 - e * gd
        rem.append(np.hypot(Rt.norm(), gr))
    r = _rates(rem, eps)
    assert np.all(r > 1.9), (rem, r)


def test_pin_choice_changes_nothing(mesh):
    params = ShellParameters.from_gamma(1e3)
    out = {}
    for pins in ("z", "x"):
        model = ShellModel(mesh, params, pins=pins)
        res_p = solve_equilibrium(model, pressure=0.6 * params.critical_pressure, steps=2)
        X = model.x_ref.x.array.reshape(-1, 3)
        x = X + model.displacement().x.array.reshape(-1, 3)
        res_v = solve_equilibrium(model, volume_ratio=0.95, steps=2)
        out[pins] = (res_p, res_v, x, model.pin_points)
    (pz, vz, xz, pinz), (px, vx, xx, pinx) = out["z"], out["x"]
    assert not np.allclose(pinz[0], pinx[0])
    for a, b in ((pz, px), (vz, vx)):
        for k in ("stretching", "bending", "total"):
            assert abs(a.energy[k] - b.energy[k]) <= 1e-9 * abs(a.energy[k]), (k, a.energy[k], b.energy[k])
        assert abs(a.pressure - b.pressure) <= 1e-9 * abs(a.pressure)
        assert abs(a.volume - b.volume) <= 1e-12 * a.volume
    # same shape up to a rigid motion: all pairwise node distances agree
    i, j = np.triu_indices(len(xz), 1)
    dz = np.linalg.norm(xz[i] - xz[j], axis=1)
    dx = np.linalg.norm(xx[i] - xx[j], axis=1)
    assert np.abs(dz - dx).max() < 1e-9
    # and it is not the trivial uniform shape only: the two pinned solutions differ by a motion
    assert np.abs(xz - xx).max() > 1e-6
