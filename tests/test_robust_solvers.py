"""Solver robustness: a scale-free Newton test, residual blocks, singular tangents reported."""
import math

import pytest
from mpi4py import MPI

from fem_shells.mesh import sphere_mesh
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.linear import LinearSolver
from fem_shells.solvers.newton import solve_equilibrium


@pytest.fixture(scope="module")
def mesh():
    return sphere_mesh(1.0, 0.4, 2, comm=MPI.COMM_WORLD)


def test_stiff_shell_at_rest_is_an_equilibrium(mesh):
    """Y = 1e6, κ = 1 (γ = 1e6), p = 0: the stress-free rest state is the solution; its
    residual is round-off of the size of the stiffness, which the test must accept."""
    model = ShellModel(mesh, ShellParameters(young=1e6, bending=1.0))
    res = solve_equilibrium(model, pressure=0.0, steps=1)
    assert res.volume_ratio == pytest.approx(1.0, abs=1e-12)
    assert res.newton_iterations <= 1


@pytest.mark.parametrize("unit", [1e-6, 1e6])
def test_convergence_test_is_scale_free(mesh, unit):
    """Multiplying Y, κ (and so p) by one factor changes no equilibrium: same V/V0 and the
    same Newton iterations, with the residual of each block measured against its scale."""
    runs = []
    for scale in (1.0, unit):
        params = ShellParameters.from_gamma(1e3, young=scale)
        model = ShellModel(mesh, params)
        res = solve_equilibrium(model, pressure=0.5 * params.critical_pressure, steps=2)
        runs.append(res)
        last = [h for h in res.history if "residual_u" in h][-1]
        assert last["residual_u"] <= 1e-10 and last["residual_sigma"] <= 1e-10
    assert runs[1].volume_ratio == pytest.approx(runs[0].volume_ratio, rel=1e-9)
    assert runs[1].newton_iterations == runs[0].newton_iterations


def test_singular_tangent_is_reported_not_solved(mesh):
    """Without the pins the tangent at rest has the six rigid modes as its kernel: MUMPS
    counts null pivots (INFOG(28); measured 3 here: how many of the six its threshold
    catches depends on round-off) and the solve refuses, naming it."""
    model = ShellModel(mesh, ShellParameters.from_gamma(1e3))
    A = model.assemble_jacobian(bcs=[])
    b = model.assemble_dvolume(bcs=[])
    x = b.duplicate()
    solver = LinearSolver(model.comm, A)
    with pytest.raises(SolverError, match=r"INFOG\(28\)"):
        solver.solve(b, x)
    assert solver.null_pivots() >= 1
    solver.destroy()
    # the pinned tangent is regular: no null pivot
    K = model.assemble_jacobian()
    solver = LinearSolver(model.comm, K)
    solver.solve(model.assemble_dvolume(), x)
    assert solver.null_pivots() == 0
    for o in (A, b, x, K):
        o.destroy()
    solver.destroy()
