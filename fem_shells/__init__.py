"""fem_shells: thin elastic shells with frozen disclinations on FEniCSx."""

__version__ = "0.1.0"


def _check_numpy() -> None:
    """Stop, in one line with the fix, when the numpy imported is not the numpy installed beside
    petsc4py (Debian's, or the venv's on the PyPI stack), the one it and dolfinx were built
    against (e.g. a ``pip install --user`` numpy 2 in ~/.local shadowing Debian's: petsc4py
    then dies with "numpy.dtype size changed")."""
    import importlib.metadata
    import importlib.util
    import os
    import sys

    spec = importlib.util.find_spec("petsc4py")
    beside = [os.path.dirname(os.path.dirname(spec.origin))] if spec and spec.origin else []
    system_dirs = [p for p in sys.path if p.startswith(sys.base_prefix + "/") and p.endswith("-packages")]
    built = [d.version for d in importlib.metadata.distributions(name="numpy", path=beside)] or \
        [d.version for d in importlib.metadata.distributions(name="numpy", path=system_dirs)]
    if not built:
        return
    import numpy

    if numpy.__version__ not in built:
        raise SystemExit(f"fem_shells: numpy {numpy.__version__} ({numpy.__file__}) is not the numpy "
                         f"{built[0]} that petsc4py/dolfinx are built against; fix: run with PYTHONNOUSERSITE=1 "
                         "or remove it (pip uninstall numpy; `make setup` keeps .venv out of ~/.local)")


_check_numpy()
