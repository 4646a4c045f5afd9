"""Every call that depends on the dolfinx 0.5 / ffcx 0.5 / gmsh 4.8 versions.

Porting fem_shells to a newer FEniCSx release should touch this file only.
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

import dolfinx
import dolfinx.io.gmshio as _gmshio


def import_gmsh():
    """Return the gmsh module (Debian's python3-gmsh 4.8)."""
    import gmsh

    return gmsh


def mesh_from_arrays(comm: MPI.Comm, nodes: np.ndarray, cells: np.ndarray,
                     gmsh_cell_type: int, gdim: int = 3) -> dolfinx.mesh.Mesh:
    """Distributed dolfinx mesh from node coordinates and cells in gmsh order.

    Only ``comm.rank == 0`` needs to pass data; other ranks pass empty arrays.
    ``gmsh_cell_type`` is gmsh's element id (2: 3-node, 9: 6-node triangle).
    """
    domain = _gmshio.ufl_mesh(gmsh_cell_type, gdim)
    cell_name = str(domain.ufl_cell())
    num_nodes = cells.shape[1]
    perm = _gmshio.cell_perm_array(dolfinx.cpp.mesh.to_type(cell_name), num_nodes)
    cells = np.ascontiguousarray(cells[:, perm], dtype=np.int64)
    return dolfinx.mesh.create_mesh(comm, cells, nodes[:, :gdim], domain)


# ---------------------------------------------------------------------------
# ffcx 0.5: second derivatives on manifolds (tdim < gdim)
# ---------------------------------------------------------------------------
_FFCX_HESSIAN_PATCHED = False


def patch_ffcx_hessian() -> None:
    """Let ffcx 0.5 compile second derivatives on a surface mesh (tdim 2, gdim 3).

    ``ffcx.ir.elementtables.get_modified_terminal_element`` counts the
    reference (local) derivatives of a terminal in the *geometric* dimension;
    reference derivatives live in the *topological* dimension, so a Hessian on
    a manifold indexes past the end of the table (``IndexError: index 7``).
    The replacement below is the ffcx 0.5.0 function with that one count
    changed to the topological dimension.  Idempotent; a no-op on other ffcx
    versions (where the upstream function is kept).
    """
    global _FFCX_HESSIAN_PATCHED
    if _FFCX_HESSIAN_PATCHED:
        return
    import ffcx
    import ufl
    import ffcx.ir.elementtables as et

    if not ffcx.__version__.startswith("0.5"):
        _FFCX_HESSIAN_PATCHED = True
        return

    def get_modified_terminal_element(mt):
        gd = mt.global_derivatives
        ld = mt.local_derivatives
        if isinstance(mt.terminal, ufl.classes.FormArgument):
            if gd and mt.reference_value:
                raise RuntimeError("Global derivatives of reference values not defined.")
            elif ld and not mt.reference_value:
                raise RuntimeError("Local derivatives of global values not defined.")
            element = et.convert_element(mt.terminal.ufl_function_space().ufl_element())
            fc = mt.flat_component
        elif isinstance(mt.terminal, ufl.classes.SpatialCoordinate):
            if mt.reference_value:
                raise RuntimeError("Not expecting reference value of x.")
            if gd:
                raise RuntimeError("Not expecting global derivatives of x.")
            element = et.convert_element(mt.terminal.ufl_domain().ufl_coordinate_element())
            fc = mt.flat_component
            if ld:
                assert len(mt.component) == 1
                assert mt.component[0] == mt.flat_component
        elif isinstance(mt.terminal, ufl.classes.Jacobian):
            if mt.reference_value:
                raise RuntimeError("Not expecting reference value of J.")
            if gd:
                raise RuntimeError("Not expecting global derivatives of J.")
            element = et.convert_element(mt.terminal.ufl_domain().ufl_coordinate_element())
            assert len(mt.component) == 2
            fc, d = mt.component
            ld = tuple(sorted((d, ) + ld))
        else:
            return None
        assert (mt.averaged is None) or not (ld or gd)
        tdim = mt.terminal.ufl_domain().topological_dimension()   # the fix (was gdim)
        local_derivatives = ufl.utils.derivativetuples.derivative_listing_to_counts(ld, tdim)
        return et.ModifiedTerminalElement(element, mt.averaged, local_derivatives, fc)

    et.get_modified_terminal_element = get_modified_terminal_element
    _FFCX_HESSIAN_PATCHED = True


def locate_point_dofs(space, collapsed, point, tol=1e-10):
    """Dofs of (sub)space ``space`` (with its collapsed space) located at ``point``.

    dolfinx 0.5: ``locate_dofs_geometrical((V_sub, V_collapsed), marker)``
    returns ``[parent_dofs, collapsed_dofs]``; the parent dofs are returned.
    """
    import dolfinx.fem

    point = np.asarray(point, dtype=float).reshape(3, 1)

    def marker(x):
        return np.linalg.norm(x - point, axis=0) < tol

    dofs = dolfinx.fem.locate_dofs_geometrical((space, collapsed), marker)
    return dofs[0]


def petsc_options(prefix: str, options: dict | None):
    """Write ``options`` into the PETSc options database under ``prefix``."""
    from petsc4py import PETSc

    opts = PETSc.Options()
    for key, value in (options or {}).items():
        opts[f"{prefix}{key}"] = value
    return opts


_UFL_GRAD_PATCHED = False


def patch_ufl_mixed_hessian() -> None:
    """Let UFL 2022.2 take a second derivative of a component of a mixed Function
    whose other components have a Jacobian-dependent (Piola) mapping, e.g.
    ``grad(grad(split(w)[0]))`` for w in [P2]^3 x HHJ.

    UFL applies ``grad`` to the whole pulled-back mixed value; the HHJ part
    contains ``ReferenceGrad(Jacobian)`` after the first derivative, and
    ``GradRuleset.reference_grad`` refuses a Jacobian operand ("ReferenceGrad
    can only wrap a reference frame type!").  The rule
    grad(rgrad(J)) = rgrad(rgrad(J)) K is valid (second derivatives of the
    geometry map; ffcx, with :func:`patch_ffcx_hessian`, tabulates them), so
    the operand check is widened to admit the Jacobian.  Idempotent.
    """
    global _UFL_GRAD_PATCHED
    if _UFL_GRAD_PATCHED:
        return
    import ufl
    from ufl.algorithms import apply_derivatives as ad
    from ufl.classes import Jacobian, JacobianInverse, SpatialCoordinate

    def reference_grad(self, o):
        f = o.ufl_operands[0]
        valid = f._ufl_is_in_reference_frame_ or isinstance(f, (JacobianInverse, SpatialCoordinate, Jacobian))
        if not valid:
            ufl.log.error("ReferenceGrad can only wrap a reference frame type!")
        K = JacobianInverse(f.ufl_domain())
        return ad.grad_to_reference_grad(o, K)

    ad.GradRuleset.reference_grad = reference_grad
    _UFL_GRAD_PATCHED = True


def vtk_mesh(function_space):
    """(topology, cell types, point coordinates) of a Lagrange space for pyvista (dolfinx 0.5)."""
    import dolfinx.plot

    return dolfinx.plot.create_vtk_mesh(function_space)


def petsc_option_used(name: str) -> bool:
    """Whether PETSc has queried option ``name`` (no leading '-') since it was set.

    petsc4py 3.18 does not wrap PetscOptionsUsed; call it from libpetsc.
    """
    import ctypes

    from petsc4py import PETSc

    major, minor, _ = PETSc.Sys.getVersion()
    lib = ctypes.CDLL(f"libpetsc_real.so.{major}.{minor}")
    used = ctypes.c_int(0)
    lib.PetscOptionsUsed.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    if lib.PetscOptionsUsed(None, name.encode(), ctypes.byref(used)):
        raise RuntimeError(f"PetscOptionsUsed failed for {name!r}")
    return bool(used.value)


def wait_for_concurrent_jit(seconds: int) -> None:
    """Let this process wait up to ``seconds`` for a form that another process is compiling.

    dolfinx 0.5 / ffcx 0.5 lock a form by creating its ``.c`` file in the JIT cache; any
    other process that needs the same form waits for it ``timeout`` seconds (default 10)
    and then raises TimeoutError, which concurrent sweep points hit on a busy machine.
    Newer dolfinx names the table DOLFINX_DEFAULT_JIT_OPTIONS.
    """
    import dolfinx.jit

    value, doc = dolfinx.jit.DOLFINX_DEFAULT_JIT_PARAMETERS["timeout"]
    dolfinx.jit.DOLFINX_DEFAULT_JIT_PARAMETERS["timeout"] = (max(value, seconds), doc)
