"""Solver robustness: a scale-free Newton test, residual blocks, singular tangents reported."""
import pytest
from mpi4py import MPI

from fem_shells.mesh import sphere_mesh
from fem_shells.physics.shell import PIN_TOLERANCE, ShellModel, ShellParameters, min_edge_length, pin_dofs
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


@pytest.fixture(scope="module")
def unit_run(mesh):
    params = ShellParameters.from_gamma(1e3)
    return solve_equilibrium(ShellModel(mesh, params), pressure=0.5 * params.critical_pressure, steps=2)


@pytest.mark.parametrize("radius, young", [(1e-7, 1.0), (1e7, 1.0), (1.0, 1e-6), (1.0, 1e6)])
def test_equilibrium_is_unit_free(unit_run, radius, young):
    """Changing the units of length or force changes no equilibrium: at the same γ and
    p/p_c, V/V0 and the Newton iterations are those of R = Y = 1.  (Before: absolute
    tolerances failed at R = 1e-7, gmsh merged nodes of a small sphere and the pins
    caught three nodes each; at R = 1e7 a pin missed its node.)"""
    mesh = sphere_mesh(radius, 0.4 * radius, 2, comm=MPI.COMM_WORLD)
    params = ShellParameters.from_gamma(1e3, radius=radius, young=young)
    model = ShellModel(mesh, params)
    assert all(model.comm.allreduce(len(bc.dof_indices()[0][:bc.dof_indices()[1]])) == 1 for bc in model.bcs)
    res = solve_equilibrium(model, pressure=0.5 * params.critical_pressure, steps=2)
    assert res.volume_ratio == pytest.approx(unit_run.volume_ratio, rel=1e-10)
    assert res.newton_iterations == unit_run.newton_iterations
    last = res.history[-1]
    assert last["residual_u"] <= 1e-10 and last["residual_sigma"] <= 1e-10


def test_a_pin_must_find_exactly_one_dof(mesh):
    """A pin point that is no mesh node (or a tolerance that catches several) is refused."""
    model = ShellModel(mesh, ShellParameters(bending_model="none"))
    sub = model.u_space[0].sub(0)
    tol = PIN_TOLERANCE * min_edge_length(mesh)
    good = model.pin_points[0]
    assert len(pin_dofs(model.space, sub, good, tol, "pin")) == 1
    with pytest.raises(ValueError, match="found 0 dofs"):
        pin_dofs(model.space, sub, good * 1.01, tol, "pin")
    with pytest.raises(ValueError, match="exactly one expected"):
        pin_dofs(model.space, sub, good, 10.0, "pin")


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


def test_a_failed_factorisation_names_the_mumps_error():
    """A MUMPS factorisation that fails says MUMPS's own code, not only the KSP reason: with
    ICNTL(23) = 1 (1 MB of working memory) the LU of a 150 × 150 five-point Laplacian
    (22 500 unknowns, factors of several MB) fails with INFOG(1) = -19, which MUMPS documents as
    "ICNTL(23) too small"."""
    from petsc4py import PETSc

    n = 150
    A = PETSc.Mat().createAIJ([n * n, n * n], nnz=5, comm=MPI.COMM_WORLD)
    for i in range(*A.getOwnershipRange()):
        x, y = divmod(i, n)
        A[i, i] = 4.0
        for j, inside in ((i - n, x > 0), (i + n, x < n - 1), (i - 1, y > 0), (i + 1, y < n - 1)):
            if inside:
                A[i, j] = -1.0
    A.assemble()
    b, x = A.createVecs()
    b.set(1.0)
    solver = LinearSolver(A.getComm(), A, {"mat_mumps_icntl_23": 1})
    with pytest.raises(SolverError, match=r"KSP reason -11, MUMPS INFOG\(1\) = -19"):
        solver.solve(b, x)
    for o in (solver, A, b, x):
        o.destroy()
