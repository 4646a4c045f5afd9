"""PETSc options from the command line: parsed, and refused before any work when a solver
like the run's rejects them or never reads them (a misspelt name is one PETSc never queried).

Used by ``fem-shells run`` (fem_shells.run) and ``fem-shells sweep`` (fem_shells.sweep), both
before anything is written, so a typo costs a 4×4 trial solve, not a run.
"""
from __future__ import annotations

from mpi4py import MPI
from petsc4py import PETSc
from slepc4py import SLEPc

from fem_shells import compat
from fem_shells.scene import SceneError
from fem_shells.solvers.eigen import SLEPC_OPTION_PREFIXES
from fem_shells.solvers.linear import DEFAULT_LU


def petsc_options_dict(options) -> dict:
    """The command-line words after ``--`` as a dict; SceneError for a value with no name.

    ['-ksp_type', 'preonly', '-pc_type', 'lu'] → {'ksp_type': 'preonly', 'pc_type': 'lu'};
    a negative number is a value, not a name."""
    out, key = {}, None
    for item in options:
        if item.startswith("-") and not _is_number(item):
            key = item.lstrip("-")
            out[key] = ""
        elif key is not None:
            out[key] = item
            key = None
        else:
            raise SceneError(f"PETSc option {item!r}: expected -name [value]")
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def check_petsc_options(options: dict) -> None:
    """Refuse, before any work, PETSc options that a solver like the run's rejects or never reads.

    KSP/PC/MUMPS options are tried on a KSP like the linear solvers' (preonly + LU/MUMPS
    by default), SLEPc's (``eps_*``, ``st_*``, ...) on an EPS like the buckling one; a
    misspelt name is one that PETSc never queried (SceneError names it).  ``snes_*`` options
    are not tried: they go to the continuation's corrector, a SNES that reads them at its
    own set-up.
    """
    options = {k: v for k, v in options.items() if not k.startswith("snes_")}
    slepc = {k: v for k, v in options.items() if k.startswith(SLEPC_OPTION_PREFIXES)}
    ksp = {k: v for k, v in options.items() if k not in slepc}
    _check_options(ksp, DEFAULT_LU, _trial_ksp, "PETSc", "the linear solver (KSP/PC/MUMPS options only)")
    if slepc:
        _check_options(slepc, {}, _trial_eps, "SLEPc", "the eigensolver (EPS/ST options)")


def _trial_ksp(prefix: str):
    """A 2×2 KSP solve under ``prefix`` (the options' first reader); returns what to destroy."""
    A = PETSc.Mat().createAIJ([2, 2], nnz=1, comm=MPI.COMM_SELF)
    A.setValue(0, 0, 1.0)
    A.setValue(1, 1, 1.0)
    A.assemble()
    ksp = PETSc.KSP().create(MPI.COMM_SELF)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setFromOptions()
    b, x = A.createVecs()
    b.set(1.0)
    ksp.solve(b, x)
    return [ksp, A, b, x]


def _trial_eps(prefix: str):
    """A 4×4 shift-and-invert EPS solve under ``prefix``; returns what to destroy."""
    A = PETSc.Mat().createAIJ([4, 4], nnz=1, comm=MPI.COMM_SELF)
    for i in range(4):
        A.setValue(i, i, float(i + 1))
    A.assemble()
    eps = SLEPc.EPS().create(MPI.COMM_SELF)
    eps.setOperators(A)
    eps.setProblemType(SLEPc.EPS.ProblemType.NHEP)
    eps.setDimensions(nev=1, ncv=3)
    eps.getST().setType(SLEPc.ST.Type.SINVERT)
    eps.setOptionsPrefix(prefix)
    eps.setFromOptions()
    eps.solve()
    return [eps, A]


def _check_options(options: dict, defaults: dict, trial, library: str, reader: str) -> None:
    """Put ``options`` (over ``defaults``) under a scratch prefix, run ``trial(prefix)`` (a
    small solve by the solver that reads them) and refuse the options it rejects or never read."""
    prefix = "fem_shells_check_"
    db = PETSc.Options()
    for key, value in {**defaults, **options}.items():
        db[prefix + key] = value
    made = []
    try:
        made = trial(prefix)
        unused = [key for key in options if not compat.petsc_option_used(prefix + key)]
    except PETSc.Error as err:
        given = " ".join(f"-{k} {v}".strip() for k, v in options.items())
        raise SceneError(f"{library} options after '--' ({given}): rejected by {library} (error {err.ierr}); "
                         "check the spelling and the value") from None
    finally:
        for obj in made:
            obj.destroy()
        for key in {**defaults, **options}:
            db.delValue(prefix + key)
    if unused:
        raise SceneError(f"{library} options after '--': {' '.join('-' + k for k in unused)} not recognised by "
                         f"{reader}; check the spelling")
