"""No membrane locking: the pinched sphere (a genuine bending–stretching boundary layer).

A stress-free sphere (rest_curvature "sphere", R = Y = 1, nu = 1/3) is pinched by two
opposite point forces +-P along the z axis at the poles (exact mesh nodes; the rigid-mode
pins are the "x" set, a quarter circle away).  Linear response at the rest state:
K w = f, K = model.assemble_jacobian(), solved with MUMPS.  The pinch
delta = u_z(0,0,1) - u_z(0,0,-1).

Reference: the exact linear pinch of this model's closed sphere,
theory.pole_pinch_deflection — a Legendre series over the zonal harmonics with the
per-l second-variation matrices of theory.harmonic_energy_matrix (which tests/test_theory.py
checks against a sympy expansion of the nonlinear energy), independent of the FEM.
Its thin limit is Reissner's (1946) shallow-shell point-load deflection
delta_1 = P R / (8 sqrt(kappa Y)) = sqrt(3(1-nu^2)) P R / (4 E h^2), delta -> 2 delta_1, with
a relative excess (r - 1) = 0.43 ln(gamma)/sqrt(gamma) (1 + o(1)) (the closed sphere's
global response; order (h/R) ln(R/h), as Koiter's deep-shell correction; shown by the
series itself in tests/test_theory.py): 4.04 % at gamma = 1e4, 0.60 % at 1e6.
In the same limit the energy is equipartitioned: bending/total -> 1/2.

Meshes: sphere_mesh(1, 0.2, 2, refine_points=poles, core_size=c l_b) with
l_b = R gamma^(-1/4), so the boundary layer is meshed alike at each gamma.
Measured (docs/theory.md, "No locking: the pinched sphere"): the error of delta_h
against c = l_b/32 falls as c^2.0 (gamma = 1e2), c^2.1 (1e4), c^2.0 (1e6).
"""
import math
import time

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx.fem
import dolfinx.fem.petsc

from fem_shells import compat
from fem_shells.mesh import sphere_mesh
from fem_shells.physics import theory
from fem_shells.physics.shell import ShellModel, ShellParameters, _nearest_vertex
from fem_shells.solvers.linear import LinearSolver

AXIS = np.array([0.0, 0.0, 1.0])
FRACTIONS = np.array([1 / 2, 1 / 4, 1 / 8, 1 / 16, 1 / 32])   # core size / l_b; the last is the reference


def reissner_single(params, P=1.0):
    """delta_1 = P R / (8 sqrt(kappa Y)): deflection under one point load on a thin sphere."""
    return P * params.radius / (8.0 * math.sqrt(params.bending * params.young))


def exact_ratio(params):
    """delta/(2 delta_1) of the exact linear solution (theory.pole_pinch_deflection)."""
    return theory.pole_pinch_deflection(1.0, params.young, params.poisson, params.bending,
                                        params.radius) / (2 * reissner_single(params))


def pinch_response(gamma, core_fraction, size=0.2, amplitude=1e-8):
    """Linear response of the sphere to +-P e_z at the poles, P chosen so that delta_1 = amplitude.

    Returns a dict: ratio = delta_h / (2 delta_1), bending, stretching, work (= 1/2 f.w),
    reaction (max |K w - f| on the pinned rows, over P), cells, dofs, wall (s)."""
    t0 = time.perf_counter()
    lb = gamma ** -0.25
    refine = dict(refine_points=[tuple(AXIS), tuple(-AXIS)], core_size=core_fraction * lb) if core_fraction else {}
    mesh = sphere_mesh(1.0, size, 2, **refine)
    params = ShellParameters.from_gamma(gamma)
    model = ShellModel(mesh, params, pins="x")
    a, b = _nearest_vertex(mesh, AXIS, 1.0), _nearest_vertex(mesh, -AXIS, 1.0)
    assert np.linalg.norm(a - AXIS) < 1e-12 and np.linalg.norm(b + AXIS) < 1e-12
    assert min(np.linalg.norm(p - q) for p in model.pin_points for q in (a, b)) > 1.0
    d1 = reissner_single(params)
    P = amplitude / d1

    # load vector: +-P in the z component of the displacement dofs at the two poles
    Wu = model.u_space[0]
    nown = model.space.dofmap.index_map.size_local * model.space.dofmap.index_map_bs
    sub = Wu.sub(2)
    load_dofs = {}
    for point, sign in ((a, 1.0), (b, -1.0)):
        dofs = compat.locate_point_dofs(sub, sub.collapse()[0], point)
        load_dofs[sign] = dofs[dofs < nown]
    assert model.comm.allreduce(len(load_dofs[1.0]) + len(load_dofs[-1.0])) == 2

    def load_vector():
        f = compat.create_vector(model.compiled["residual"])
        f.set(0.0)
        with f.localForm() as loc:
            for sign, dofs in load_dofs.items():
                loc.array[dofs] = sign * P
        return f

    A = model.assemble_jacobian()
    f = load_vector()
    dolfinx.fem.petsc.set_bc(f, model.bcs)
    w = f.duplicate()
    solver = LinearSolver(model.comm, A)
    solver.solve(f, w)
    work = 0.5 * f.dot(w)
    compat.petsc_vec(model.state).array[:] = w.array
    model.state.x.scatter_forward()
    x = model.state.x.array
    pinch = model.comm.allreduce(float(x[load_dofs[1.0]].sum() - x[load_dofs[-1.0]].sum()))
    e = model.energies()

    # the pins carry no reaction (self-equilibrated load): K_full w - f = 0 on the pinned rows
    A0 = model.assemble_jacobian(bcs=[])
    r = w.duplicate()
    A0.mult(w, r)
    r.axpy(-1.0, load_vector())
    pinned = np.concatenate([bc.dof_indices()[0] for bc in model.bcs])
    pinned = pinned[pinned < nown]
    reaction = model.comm.allreduce(float(np.abs(r.array[pinned]).max()) if len(pinned) else 0.0, op=MPI.MAX)
    for obj in (solver, A, A0, f, w, r):
        obj.destroy()
    return {"ratio": pinch / P / (2 * d1), "bending": e["bending"], "stretching": e["stretching"],
            "work": work, "reaction": reaction / P, "cells": mesh.topology.index_map(2).size_global,
            "dofs": model.space.dofmap.index_map.size_global, "wall": time.perf_counter() - t0}


def fitted_rate(h, err):
    return np.polyfit(np.log(h), np.log(err), 1)[0]


def _study(gammas, fractions):
    out = {}
    for g in gammas:
        rows = [pinch_response(g, c) for c in fractions]
        ratios = np.array([r["ratio"] for r in rows])
        errs = np.abs(ratios[:-1] - ratios[-1])
        out[g] = {"rows": rows, "ratios": ratios, "errs": errs, "rate": fitted_rate(fractions[:-1], errs)}
    return out


@pytest.fixture(scope="module")
def pinch_study():
    study = _study((1e2, 1e4, 1e6), FRACTIONS)
    if MPI.COMM_WORLD.rank == 0:
        print("\n gamma  core/l_b  cells   dofs  delta_h/2delta_1  bending/total  wall")
        for g, s in study.items():
            for c, r in zip(FRACTIONS, s["rows"]):
                print(f" {g:6.0e}  1/{1 / c:<4.0f}  {r['cells']:6d} {r['dofs']:6d}  {r['ratio']:.5f}"
                      f"  {r['bending'] / r['work']:.4f}  {r['wall']:.2f}")
            print(f"   rate {s['rate']:.2f}")
    return study


def test_reissner_formula_in_kappa_and_Y():
    """P R/(8 sqrt(kappa Y)) is Reissner's sqrt(3(1-nu^2)) P R/(4 E h^2) with Y = E h."""
    for gamma in (1e2, 1e6):
        p = ShellParameters.from_gamma(gamma)
        E = p.young / p.thickness
        classical = math.sqrt(3 * (1 - p.poisson**2)) * p.radius / (4 * E * p.thickness**2)
        assert reissner_single(p) == pytest.approx(classical, rel=1e-12)


def test_pinch_is_consistent(pinch_study):
    """Self-equilibrated load: no pin reactions; 1/2 f.w = stretching + bending (linear regime)."""
    for s in pinch_study.values():
        for r in s["rows"]:
            assert r["reaction"] < 1e-8                                   # measured <= 3e-10
            assert abs(r["stretching"] + r["bending"] - r["work"]) < 1e-4 * r["work"]   # measured 1e-6


def test_no_locking_same_rate(pinch_study):
    """The error of delta_h (= the error of the energy 1/2 P delta) against core l_b/32
    falls at the same rate at gamma = 1e6 as at 1e4 and 1e2 (measured 2.0, 2.1, 2.0;
    expected c^2 from the r^2 log r point-load singularity), and is no larger at 1e6."""
    rates = {g: s["rate"] for g, s in pinch_study.items()}
    for g, p in rates.items():
        assert 1.6 < p < 2.6, rates
    assert abs(rates[1e6] - rates[1e4]) < 0.4, rates
    assert abs(rates[1e6] - rates[1e2]) < 0.4, rates
    e4, e6 = pinch_study[1e4]["errs"], pinch_study[1e6]["errs"]
    assert np.all(e6[:3] < 2.0 * e4[:3]), (e4, e6)       # measured e6/e4 = 0.82, 1.18, 0.68


def test_pinch_matches_the_exact_series(pinch_study):
    """delta_h/(2 delta_1) at core l_b/32 equals the exact series to 1e-3 at every gamma
    (measured: 1.21802 vs 1.21780 at 1e2, 1.04027 vs 1.04045 at 1e4, 1.00549 vs 1.00600 at
    1e6: 2e-4, 2e-4, 5e-4; the core sequence's own Richardson step is 1e-4, the rest is the
    global h = 0.2), and every core converges towards it: the error shrinks from l_b/2
    (4e-2 at 1e4, 2e-2 at 1e6) by more than 10.  A locking element would give << 1."""
    for g, s in pinch_study.items():
        exact = exact_ratio(ShellParameters.from_gamma(g))
        errors = np.abs(s["ratios"] - exact)
        assert errors[-1] < 1e-3, (g, s["ratios"], exact)
        assert errors[-1] < errors[0] / 10, (g, errors)


def test_pinch_energy_is_bending_dominated(pinch_study):
    """A genuine bending–stretching balance: bending/total -> 1/2 as gamma -> inf (plate on a
    Winkler foundation: equipartition).  Measured at core l_b/32: 0.4415 (1e2), 0.4847 (1e4),
    0.4973 (1e6) — unlike the smooth l = 2 load (1e-5 at 1e6)."""
    fr = {g: s["rows"][-1]["bending"] / s["rows"][-1]["work"] for g, s in pinch_study.items()}
    for g, v in fr.items():
        assert 0.2 < v < 0.8, fr
    assert abs(fr[1e6] - 0.5) < 0.01 and abs(fr[1e4] - 0.5) < 0.03, fr


@pytest.mark.slow
def test_no_locking_pinch_gamma_1e8():
    """gamma = 1e8 (l_b = 0.01 R), cores l_b/2 ... l_b/64: same rate as at 1e4; within
    1e-3 of the exact series (1.000795); bending fraction 1/2 to 1e-3.  (Measured, cores to
    l_b/32 with the finer grading of docs/theory.md: ratio 1.0008.)"""
    fractions = np.append(FRACTIONS, 1 / 64)
    s = _study((1e4, 1e8), fractions)
    assert abs(s[1e8]["rate"] - s[1e4]["rate"]) < 0.4, {g: v["rate"] for g, v in s.items()}
    assert 1.6 < s[1e8]["rate"] < 2.6
    assert abs(s[1e8]["ratios"][-1] - exact_ratio(ShellParameters.from_gamma(1e8))) < 1e-3
    last = s[1e8]["rows"][-1]
    assert abs(last["bending"] / last["work"] - 0.5) < 1e-3
