"""Newton solver: PETSc options pass through; a failure is reported and the last good state kept."""

import pytest
from petsc4py import PETSc

from fem_shells.mesh import sphere_mesh
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.errors import SolverError
from fem_shells.solvers.newton import solve_equilibrium


@pytest.fixture(scope="module")
def mesh():
    return sphere_mesh(size=0.4, degree=2)


def test_petsc_options_pass_through(mesh):
    params = ShellParameters(bending_model="none")
    out = []
    for opts, prefix in ((None, None), ({"pc_factor_mat_solver_type": "superlu_dist"}, "shelltest_a_"),
                         ({"ksp_type": "gmres", "ksp_rtol": 1e-14, "ksp_atol": 1e-20}, "shelltest_b_")):
        model = ShellModel(mesh, params)
        seen = []
        res = solve_equilibrium(model, pressure=-0.1, steps=1, petsc_options=opts, options_prefix=prefix,
                                progress=seen.append)
        out.append(res)
        assert seen and res.newton_iterations >= 1
        if prefix:
            assert PETSc.Options().hasName(prefix + next(iter(opts)))
    for r in out[1:]:
        assert abs(r.volume_ratio - out[0].volume_ratio) < 1e-12
        assert abs(r.energy["total"] - out[0].energy["total"]) < 1e-12 * out[0].energy["total"]


def test_failure_is_reported_and_last_state_kept(mesh):
    """A pure membrane has no bending stiffness: compressing it fails (it buckles at once)."""
    model = ShellModel(mesh, ShellParameters(bending_model="none"))
    with pytest.raises(SolverError) as info:
        solve_equilibrium(model, pressure=0.05, steps=4, max_it=12, max_cutbacks=3)
    err = info.value
    assert err.step is not None and err.load is not None and err.history
    assert "residual" in str(err) and "step" in str(err)
    # the state is the last converged one: it is in equilibrium at the kept pressure
    p = float(model.pressure.value)
    assert p == pytest.approx(err.last_good["pressure"])
    assert model.volume() / model.reference_volume == pytest.approx(err.last_good["volume_ratio"], abs=1e-14)
    b = model.assemble_residual()
    assert b.norm() < 1e-8
    b.destroy()


def test_a_failed_step_names_the_cause_of_its_last_attempt(mesh):
    """The error of a step that failed after its cutbacks says why its last attempt failed, not
    only its residuals: here MUMPS's own code, INFOG(1) = -19 ("ICNTL(23) too small": the LU
    gets 1 MB of working memory, the tangent's factors need several)."""
    model = ShellModel(mesh, ShellParameters.from_gamma(1e3))
    with pytest.raises(SolverError, match=r"the last attempt: Newton did not converge \(linear solve failed "
                                          r"\(KSP reason -11, MUMPS INFOG\(1\) = -19"):
        solve_equilibrium(model, pressure=0.1, steps=1, max_cutbacks=1, petsc_options={"mat_mumps_icntl_23": 1})
