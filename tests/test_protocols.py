"""The problems the solvers are given satisfy the solver protocols (fem_shells/solvers/protocols.py):
the shell (ShellModel for Newton and the descent, ShellPathProblem for the continuation) and the
PETSc toy problems of the tests, which hold a plain PETSc Vec and no dolfinx look-alike."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from arch_problem import ArchProblem  # noqa: E402
from pitchfork_problem import PitchforkProblem  # noqa: E402

from fem_shells.solvers.protocols import (ContinuationProblem, DescentProblem, LoadParameter,  # noqa: E402
                                          NewtonProblem)

PROTOCOLS = (DescentProblem, NewtonProblem, ContinuationProblem)


def test_toy_problems_satisfy_the_protocols_on_plain_petsc():
    from petsc4py import PETSc

    for prob in (ArchProblem(), PitchforkProblem()):
        assert all(isinstance(prob, proto) for proto in PROTOCOLS), type(prob).__name__
        assert isinstance(prob.pressure, LoadParameter)
        assert isinstance(prob.state_vector, PETSc.Vec)
        assert not hasattr(prob, "state"), "a toy problem needs no dolfinx Function look-alike"


def test_shell_model_and_path_problem_satisfy_the_protocols():
    from fem_shells.analyses.path import ShellPathProblem
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.shell import ShellModel, ShellParameters

    model = ShellModel(sphere_mesh(size=0.6, degree=2), ShellParameters.from_gamma(1e3))
    prob = ShellPathProblem(model)
    assert isinstance(model, NewtonProblem) and isinstance(model, DescentProblem)
    assert isinstance(prob, ContinuationProblem) and isinstance(prob.pressure, LoadParameter)
    # the Vec the solvers write is the state itself
    prob.state_vector.set(0.25)
    prob.update_ghosts()
    assert np.all(model.state.x.array == 0.25)
    model.state.x.array[:] = 0.0
    assert not prob.state_vector.getArray(readonly=True).any()
