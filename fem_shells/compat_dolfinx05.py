"""The dolfinx 0.5 stack (Debian 12: dolfinx 0.5.2, basix 0.5.1, ufl 2022.2, ffcx 0.5, PETSc 3.18).

Imported by :mod:`fem_shells.compat` only; the same names exist in
:mod:`fem_shells.compat_dolfinx011`.
"""
from __future__ import annotations

import functools

import numpy as np
from mpi4py import MPI

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.io.gmshio as _gmshio
import ufl

#: Whether dolfinx was built with ADIOS2 (VTXWriter). Debian 12's is not.
HAS_VTX = False


# -- elements and spaces ------------------------------------------------------
def vector_element(mesh, degree: int, dim: int = 3):
    """[P_degree]^dim Lagrange element on the mesh's cell."""
    return ufl.VectorElement("Lagrange", mesh.ufl_cell(), degree, dim=dim)


def scalar_element(mesh, degree: int):
    """P_degree scalar Lagrange element on the mesh's cell."""
    return ufl.FiniteElement("Lagrange", mesh.ufl_cell(), degree)


def hhj_element(mesh, degree: int):
    """Hellan–Herrmann–Johnson element (UFL's, value shape gdim x gdim; not basix's wrapper,
    which reports the 2x2 reference shape)."""
    return ufl.FiniteElement("HHJ", mesh.ufl_cell(), degree)


def mixed_element(elements):
    return ufl.MixedElement(list(elements))


def function_space(mesh, element):
    return dolfinx.fem.FunctionSpace(mesh, element)


def lagrange_space(mesh, degree: int, dim: int | None = None):
    """Scalar (dim None) or [P_degree]^dim Lagrange space."""
    if dim is None:
        return dolfinx.fem.FunctionSpace(mesh, ("Lagrange", degree))
    return dolfinx.fem.VectorFunctionSpace(mesh, ("Lagrange", degree), dim=dim)


def collapse(subspace):
    """(collapsed space, int32 map collapsed dof -> parent dof) of a subspace."""
    V, dofs = subspace.collapse()
    return V, np.asarray(dofs, dtype=np.int32)


def element_degree(space) -> int:
    """Polynomial degree of a (non-mixed) space's element."""
    return space.ufl_element().degree()


def interpolation_points(space):
    return space.element.interpolation_points()


# -- PETSc data ---------------------------------------------------------------
def petsc_vec(function):
    """The PETSc Vec that wraps ``function``'s dof array (shares memory)."""
    return function.vector


def create_vector(form):
    """A PETSc Vec laid out like the test space of the compiled linear ``form``."""
    return dolfinx.fem.petsc.create_vector(form)



def assemble_matrix(form, bcs=None, diagonal: float = 1.0):
    """Assembled PETSc matrix of a compiled bilinear ``form``; Dirichlet rows/columns zeroed with
    ``diagonal`` on the diagonal (the keyword is ``diagonal`` in 0.5, ``diag`` in 0.11)."""
    return dolfinx.fem.petsc.assemble_matrix(form, bcs or [], diagonal=diagonal)


def create_matrix_csr(form):
    """dolfinx's own CSR matrix (``la.MatrixCSR``) laid out like the compiled bilinear ``form``."""
    import dolfinx.fem.assemble   # the CSR assembler (dolfinx.fem's names are PETSc's in 0.5)
    return dolfinx.fem.assemble.create_matrix(form)


def assemble_matrix_csr(A, form, bcs=None, diagonal: float = 1.0) -> None:
    """Add ``form`` into the ``la.MatrixCSR`` ``A``; Dirichlet rows/columns zeroed, ``diagonal``
    on their diagonal (ghost rows not accumulated: serial use)."""
    import dolfinx.fem.assemble
    dolfinx.fem.assemble.assemble_matrix(A, form, bcs or [], diagonal=diagonal)


def atan2(y, x):
    """UFL's two-argument arctangent (``ufl.atan_2`` in 2022.2, ``ufl.atan2`` in 2026)."""
    import ufl

    return ufl.atan_2(y, x)

# -- meshes ---------------------------------------------------------------------
def geometry_degree(mesh) -> int:
    return mesh.geometry.cmap.degree


def geometry_dofmap(mesh) -> np.ndarray:
    """(cells, nodes per cell) array of local geometry node indices."""
    adj = mesh.geometry.dofmap
    return adj.array.reshape(-1, len(adj.links(0)))


def cell_dofs(space) -> np.ndarray:
    """(cells, dofs per cell) array of a space's local (block) dofs."""
    return space.dofmap.list.array.reshape(-1, space.dofmap.dof_layout.num_dofs)


def ufl_mesh(gmsh_cell_type: int, gdim: int = 3):
    """UFL domain of gmsh element ``gmsh_cell_type`` (2: 3-node, 9: 6-node triangle) in R^gdim."""
    return _gmshio.ufl_mesh(gmsh_cell_type, gdim)


def mesh_from_arrays(comm: MPI.Comm, nodes: np.ndarray, cells: np.ndarray,
                     gmsh_cell_type: int, gdim: int = 3) -> dolfinx.mesh.Mesh:
    """Distributed dolfinx mesh from node coordinates and cells in gmsh order.

    Only ``comm.rank == 0`` needs to pass data; other ranks pass empty arrays.
    ``gmsh_cell_type`` is gmsh's element id (2: 3-node, 9: 6-node triangle).
    """
    domain = ufl_mesh(gmsh_cell_type, gdim)
    cell_name = str(domain.ufl_cell())
    num_nodes = cells.shape[1]
    perm = _gmshio.cell_perm_array(dolfinx.cpp.mesh.to_type(cell_name), num_nodes)
    return create_mesh(comm, cells[:, perm], nodes[:, :gdim], domain)


def create_mesh(comm: MPI.Comm, cells: np.ndarray, nodes: np.ndarray, domain) -> dolfinx.mesh.Mesh:
    """dolfinx mesh from cells in dolfinx node order, (n, gdim) nodes and a UFL domain;
    ghost mode shared_facet (interior-facet integrals need it in parallel)."""
    return dolfinx.mesh.create_mesh(comm, np.ascontiguousarray(cells, dtype=np.int64), nodes, domain,
                                    ghost_mode=dolfinx.mesh.GhostMode.shared_facet)


# -- output and plotting ----------------------------------------------------------
def vtk_mesh(function_space):
    """(topology, cell types, point coordinates) of a Lagrange space for pyvista."""
    import dolfinx.plot

    return dolfinx.plot.create_vtk_mesh(function_space)


def write_vtx(path, functions, comm) -> None:
    raise RuntimeError("this dolfinx has no ADIOS2 (VTXWriter); write XDMF instead")


# -- PETSc options ------------------------------------------------------------------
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


# -- patches only this stack needs (applied by fem_shells.compat at import) -------
def _once(patch):
    """``patch`` applied at most once per process (a second call does nothing)."""
    done = []

    @functools.wraps(patch)
    def apply() -> None:
        if not done:
            patch()
            done.append(True)
    return apply


@_once
def patch_ffcx_hessian() -> None:
    """Let ffcx 0.5 compile second derivatives on a surface mesh (tdim 2, gdim 3).

    ``ffcx.ir.elementtables.get_modified_terminal_element`` counts the
    reference (local) derivatives of a terminal in the *geometric* dimension;
    reference derivatives live in the *topological* dimension, so a Hessian on
    a manifold indexes past the end of the table (``IndexError: index 7``).
    The replacement below is the ffcx 0.5.0 function with that one count
    changed to the topological dimension.  Idempotent.
    """
    import ufl
    import ffcx.ir.elementtables as et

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


@_once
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


def wait_for_concurrent_jit(seconds: int) -> None:
    """Let this process wait up to ``seconds`` for a form that another process is compiling.

    ffcx 0.5 locks a form by creating its ``.c`` file in the JIT cache; any other process
    that needs the same form waits ``timeout`` seconds (default 10) and then raises
    TimeoutError, which concurrent sweep points hit on a busy machine.
    """
    import dolfinx.jit

    value, doc = dolfinx.jit.DOLFINX_DEFAULT_JIT_PARAMETERS["timeout"]
    dolfinx.jit.DOLFINX_DEFAULT_JIT_PARAMETERS["timeout"] = (max(value, seconds), doc)
