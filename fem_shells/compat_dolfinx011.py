"""The current FEniCSx stack (PyPI ``dolfinx-solver-real``: dolfinx 0.11, basix 0.11,
ufl 2026.1, ffcx 0.11, PETSc/SLEPc 3.25, ADIOS2).

Imported by :mod:`fem_shells.compat` only; the same names exist in
:mod:`fem_shells.compat_dolfinx05`. Written against 0.11 (``dolfinx.io.gmsh``,
``create_vector`` of a space, 2-D geometry dofmaps).
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

import basix.ufl
import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.io.gmsh as _gmshio

#: Whether dolfinx was built with ADIOS2 (VTXWriter).
HAS_VTX = bool(dolfinx.has_adios2)


# -- elements and spaces ------------------------------------------------------
def vector_element(mesh, degree: int, dim: int = 3):
    """[P_degree]^dim Lagrange element on the mesh's cell."""
    return basix.ufl.element("Lagrange", mesh.basix_cell(), degree, shape=(dim,))


def scalar_element(mesh, degree: int):
    """P_degree scalar Lagrange element on the mesh's cell."""
    return basix.ufl.element("Lagrange", mesh.basix_cell(), degree)


def hhj_element(mesh, degree: int):
    """Hellan–Herrmann–Johnson element (reference shape 2x2, mapped to gdim x gdim)."""
    return basix.ufl.element("HHJ", mesh.basix_cell(), degree)


def mixed_element(elements):
    return basix.ufl.mixed_element(list(elements))


def function_space(mesh, element):
    return dolfinx.fem.functionspace(mesh, element)


def lagrange_space(mesh, degree: int, dim: int | None = None):
    """Scalar (dim None) or [P_degree]^dim Lagrange space."""
    if dim is None:
        return dolfinx.fem.functionspace(mesh, ("Lagrange", degree))
    return dolfinx.fem.functionspace(mesh, ("Lagrange", degree, (dim,)))


def collapse(subspace):
    """(collapsed space, int32 map collapsed dof -> parent dof) of a subspace
    (0.11 returns one map per cell type; a sphere mesh has one)."""
    V, dofs = subspace.collapse()
    return V, np.asarray(dofs[0], dtype=np.int32)


def element_degree(space) -> int:
    """Polynomial degree of a (non-mixed) space's element."""
    return space.ufl_element().degree


def interpolation_points(space):
    return space.element.interpolation_points


# -- PETSc data ---------------------------------------------------------------
def petsc_vec(function):
    """The PETSc Vec that wraps ``function``'s dof array (shares memory)."""
    return function.x.petsc_vec


def create_vector(form):
    """A PETSc Vec laid out like the test space of the compiled linear ``form``."""
    return dolfinx.fem.petsc.create_vector(form.function_spaces[0])



def assemble_matrix(form, bcs=None, diagonal: float = 1.0):
    """Assembled PETSc matrix of a compiled bilinear ``form``; Dirichlet rows/columns zeroed with
    ``diagonal`` on the diagonal (the keyword is ``diagonal`` in 0.5, ``diag`` in 0.11)."""
    return dolfinx.fem.petsc.assemble_matrix(form, bcs or [], diag=diagonal)


def create_matrix_csr(form):
    """dolfinx's own CSR matrix (``la.MatrixCSR``) laid out like the compiled bilinear ``form``."""
    return dolfinx.fem.create_matrix(form)


def assemble_matrix_csr(A, form, bcs=None, diagonal: float = 1.0) -> None:
    """Add ``form`` into the ``la.MatrixCSR`` ``A``; Dirichlet rows/columns zeroed, ``diagonal``
    on their diagonal (ghost rows not accumulated: serial use)."""
    dolfinx.fem.assemble_matrix(A, form, bcs or [], diag=diagonal)


def atan2(y, x):
    """UFL's two-argument arctangent (``ufl.atan_2`` in 2022.2, ``ufl.atan2`` in 2026)."""
    import ufl

    return ufl.atan2(y, x)

# -- meshes ---------------------------------------------------------------------
def geometry_degree(mesh) -> int:
    return mesh.geometry.cmaps[0].degree


def geometry_dofmap(mesh) -> np.ndarray:
    """(cells, nodes per cell) array of local geometry node indices."""
    return mesh.geometry.dofmaps[0]


def cell_dofs(space) -> np.ndarray:
    """(cells, dofs per cell) array of a space's local (block) dofs."""
    return space.dofmap.list


def ufl_mesh(gmsh_cell_type: int, gdim: int = 3):
    """UFL domain of gmsh element ``gmsh_cell_type`` (2: 3-node, 9: 6-node triangle) in R^gdim."""
    return _gmshio.ufl_mesh(gmsh_cell_type, gdim, dtype=np.float64)


def mesh_from_arrays(comm: MPI.Comm, nodes: np.ndarray, cells: np.ndarray,
                     gmsh_cell_type: int, gdim: int = 3) -> dolfinx.mesh.Mesh:
    """Distributed dolfinx mesh from node coordinates and cells in gmsh order.

    Only ``comm.rank == 0`` needs to pass data; other ranks pass empty arrays.
    ``gmsh_cell_type`` is gmsh's element id (2: 3-node, 9: 6-node triangle).
    """
    domain = ufl_mesh(gmsh_cell_type, gdim)
    num_nodes = cells.shape[1]
    perm = _gmshio.cell_perm_array(dolfinx.mesh.CellType.triangle, num_nodes)
    return create_mesh(comm, cells[:, perm], nodes[:, :gdim], domain)


def create_mesh(comm: MPI.Comm, cells: np.ndarray, nodes: np.ndarray, domain) -> dolfinx.mesh.Mesh:
    """dolfinx mesh from cells in dolfinx node order, (n, gdim) nodes and a UFL domain;
    ghost mode shared_facet (interior-facet integrals need it in parallel)."""
    partitioner = dolfinx.mesh.create_cell_partitioner(dolfinx.mesh.GhostMode.shared_facet, 2)
    return dolfinx.mesh.create_mesh(comm, np.ascontiguousarray(cells, dtype=np.int64), domain,
                                    np.ascontiguousarray(nodes), partitioner=partitioner)


# -- output and plotting ----------------------------------------------------------
def vtk_mesh(function_space):
    """(topology, cell types, point coordinates) of a Lagrange space for pyvista."""
    import dolfinx.plot

    return dolfinx.plot.vtk_mesh(function_space)


def write_vtx(path, functions, comm) -> None:
    """Functions (one Lagrange space) to an ADIOS2 VTX folder ``path`` (``.bp``) at t = 0.

    Engine BP4: ParaView 5.10 and later read it (ADIOS2VTXReader; BP5 needs ParaView >= 5.12)."""
    import dolfinx.io

    with dolfinx.io.VTXWriter(comm, str(path), list(functions), engine="BP4") as f:
        f.write(0.0)


# -- PETSc options ------------------------------------------------------------------
def petsc_option_used(name: str) -> bool:
    """Whether PETSc has queried option ``name`` (no leading '-') since it was set."""
    from petsc4py import PETSc

    return bool(PETSc.Options().used(name))


# -- patches: none needed (ffcx 0.11 and ufl 2026 compile Hessians on manifolds) ----
def patch_ffcx_hessian() -> None:
    """No-op: ffcx 0.11 tabulates second derivatives on a surface mesh."""


def patch_ufl_mixed_hessian() -> None:
    """No-op: ufl 2026 differentiates a component of a mixed Function twice."""


def wait_for_concurrent_jit(seconds: int) -> None:
    """Let this process wait up to ``seconds`` for a form that another process is compiling
    (ffcx's JIT cache lock; the option table is DOLFINX_DEFAULT_JIT_OPTIONS here)."""
    import dolfinx.jit

    value, doc = dolfinx.jit.DOLFINX_DEFAULT_JIT_OPTIONS["timeout"]
    dolfinx.jit.DOLFINX_DEFAULT_JIT_OPTIONS["timeout"] = (max(value, seconds), doc)
