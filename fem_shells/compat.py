"""Every call that differs between the supported FEniCSx stacks, behind one set of names.

Two stacks are supported (docs/stacks.md):

* Debian 12's python3-dolfinx 0.5.2 (ffcx 0.5, ufl 2022.2, PETSc 3.18): the default;
  its calls live in :mod:`fem_shells.compat_dolfinx05`, with the ffcx/UFL patches
  only it needs (applied here, at import);
* a current release (dolfinx 0.11 from PyPI's dolfinx-solver-real, PETSc 3.25):
  :mod:`fem_shells.compat_dolfinx011`.

The stack is chosen once, from ``dolfinx.__version__``. No other module of the
package names a version: element and space construction, PETSc vector access,
vector creation, geometry dofmaps, mesh creation from gmsh
arrays, XDMF/VTX output and the plotting mesh all go through here.
"""
from __future__ import annotations

import ctypes
import functools

import numpy as np
from mpi4py import MPI  # noqa: F401  before dolfinx: the PyPI wheels find libmpi through mpi4py
from petsc4py import PETSc

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc

# gmsh is imported by import_gmsh() when a mesh is made (0.26 s to import; a cached mesh
# needs none); the stack modules import what only their stack has where they use it.

#: (major, minor) of the dolfinx in use.
DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])

if DOLFINX_VERSION < (0, 6):
    from fem_shells import compat_dolfinx05 as _stack
elif DOLFINX_VERSION >= (0, 10):
    from fem_shells import compat_dolfinx011 as _stack
else:
    raise ImportError(f"fem_shells supports dolfinx 0.5 and >= 0.10 (docs/stacks.md), found {dolfinx.__version__}")

#: Short name of the stack, for logs and results.json.
STACK = f"dolfinx {dolfinx.__version__}"
HAS_VTX = _stack.HAS_VTX


def _has_snes_newtonal() -> bool:
    return hasattr(PETSc.SNES, "setNewtonALFunction")


#: Whether PETSc has its own arc-length SNES, SNESNEWTONAL (PETSc >= 3.22; not Debian 12's 3.18).
HAS_SNES_NEWTONAL = _has_snes_newtonal()


def petsc_version() -> str:
    return ".".join(map(str, PETSc.Sys.getVersion()))

vector_element = _stack.vector_element            # [P_k]^3 on the mesh's cell
scalar_element = _stack.scalar_element            # P_k scalar Lagrange
hhj_element = _stack.hhj_element                  # HHJ(k), value shape 3x3 on a surface in 3D
mixed_element = _stack.mixed_element
function_space = _stack.function_space            # FunctionSpace / functionspace(mesh, element)
lagrange_space = _stack.lagrange_space            # (mesh, degree, dim=None)
element_degree = _stack.element_degree            # degree of a space's element
collapse = _stack.collapse                        # (V_collapsed, 1-D dof map) of a subspace
interpolation_points = _stack.interpolation_points
petsc_vec = _stack.petsc_vec                      # f.vector / f.x.petsc_vec
create_vector = _stack.create_vector              # PETSc Vec for a compiled linear form
atan2 = _stack.atan2                              # UFL atan_2 / atan2
assemble_matrix = _stack.assemble_matrix          # (form, bcs, diagonal): the bc diagonal keyword differs
create_matrix_csr = _stack.create_matrix_csr      # dolfinx's la.MatrixCSR of a bilinear form
assemble_matrix_csr = _stack.assemble_matrix_csr  # (A_csr, form, bcs, diagonal): in place
geometry_degree = _stack.geometry_degree
geometry_dofmap = _stack.geometry_dofmap          # (cells, nodes) array
cell_dofs = _stack.cell_dofs                      # (cells, dofs) array of a space
ufl_mesh = _stack.ufl_mesh                        # UFL domain of a gmsh cell type
mesh_from_arrays = _stack.mesh_from_arrays          # (comm, nodes, cells in gmsh order, gmsh cell type)
create_mesh = _stack.create_mesh                    # (comm, cells in dolfinx order, nodes, UFL domain)
vtk_mesh = _stack.vtk_mesh
write_vtx = _stack.write_vtx
petsc_option_used = _stack.petsc_option_used
wait_for_concurrent_jit = _stack.wait_for_concurrent_jit     # (seconds) JIT cache lock wait
patch_ffcx_hessian = _stack.patch_ffcx_hessian
patch_ufl_mixed_hessian = _stack.patch_ufl_mixed_hessian

patch_ffcx_hessian()
patch_ufl_mixed_hessian()

JIT_WAIT = 900
"""Seconds a process waits for a form that another process is compiling into the shared JIT
cache. ffcx locks a form by creating its ``.c`` file, and the other processes poll for the
compiled module for dolfinx's ``timeout`` (10 s by default) before raising TimeoutError, less
than the shell's Hessian forms take to compile on a busy machine: two runs, sweep workers, MPI
groups or test processes started together on a cold cache need the longer wait, so it is set
here, at import, for every entry point."""
wait_for_concurrent_jit(JIT_WAIT)


@functools.lru_cache(maxsize=None)
def _seqaij_array_functions():
    """PETSc's ``MatSeqAIJGetArray`` and ``MatSeqAIJRestoreArray`` (ctypes, through petsc4py's
    extension module, which links libpetsc), or None where they cannot be found or PetscScalar
    is not a double."""
    if np.dtype(PETSc.ScalarType) != np.float64:
        return None
    try:
        lib = ctypes.CDLL(PETSc.__file__)
        get, restore = lib.MatSeqAIJGetArray, lib.MatSeqAIJRestoreArray
    except (OSError, AttributeError):
        return None
    for f in (get, restore):
        f.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.POINTER(ctypes.c_double))]
        f.restype = ctypes.c_int
    return get, restore


class MatrixAssembler:
    """Repeated assembly of one compiled bilinear form into PETSc matrices of its own layout.

    ``create_matrix()`` makes the PETSc matrix (``dolfinx.fem.petsc.create_matrix``);
    ``assemble(A, bcs, diagonal)`` zeroes it and assembles the form into it, Dirichlet rows
    and columns zeroed with ``diagonal`` on their diagonal, finalised: the matrix
    ``dolfinx.fem.petsc.assemble_matrix`` makes, bit for bit.

    In serial (real scalars, unblocked dofmaps), a matrix ``create_matrix`` made is filled
    through dolfinx's own CSR matrix (``la.MatrixCSR``, the same sparsity pattern, so the same column order row by row): the
    element tensors go into it, then its value array is copied into the PETSc matrix's
    (``MatSeqAIJGetArray``; row by row where that is not at hand). PETSc's ``MatSetValuesLocal``
    of every element tensor, dolfinx's default, searches each entry's column in its row: on the
    shell's Jacobian (P2 × HHJ1, 54 × 54 interior-facet tensors: 3.9 entries inserted per
    matrix entry) that is most of the assembly (docs/benchmarks.md, "Jacobian assembly").
    Any other matrix (one made elsewhere, a copy, one whose pattern has grown since), and
    every matrix in parallel, is assembled by ``dolfinx.fem.petsc.assemble_matrix``.
    """

    _TAG = "fem_shells_matrix_assembler"

    def __init__(self, form):
        self.form = form
        self._csr = None
        self._tag = None

    def _fast(self) -> bool:
        """Serial, real, and unblocked dofmaps (dolfinx 0.5's CSR matrix has no block size:
        the membrane's plain [P2]³ is assembled the plain way)."""
        return (self.form.mesh.comm.size == 1 and np.dtype(PETSc.ScalarType) == np.float64
                and all(V.dofmap.index_map_bs == 1 for V in self.form.function_spaces))

    def create_matrix(self) -> PETSc.Mat:
        A = dolfinx.fem.petsc.create_matrix(self.form)
        if self._fast():
            if self._csr is None:
                self._csr = create_matrix_csr(self.form)
                # the row pointer and columns as PETSc's integers (0.11's CSR has int64 ones)
                self._indptr = np.asarray(self._csr.indptr, dtype=PETSc.IntType)
                self._indices = np.asarray(self._csr.indices, dtype=PETSc.IntType)
                self._tag = PETSc.IS().createGeneral(np.zeros(0, dtype=PETSc.IntType), comm=PETSc.COMM_SELF)
            # dolfinx preallocates the pattern without entering it: enter it (zeros) from the CSR
            self._copy(A, np.zeros_like(self._csr.data))
            indptr, indices, _ = A.getValuesCSR()
            if np.array_equal(indptr, self._indptr) and np.array_equal(indices, self._indices):
                A.compose(self._TAG, self._tag)
        return A

    def _copy(self, A, values) -> None:
        """``values`` (the CSR's layout, which is A's) into A, finalised: a copy into A's value
        array where PETSc's C API is at hand (``MatSeqAIJGetArray``), else row by row (each
        row's columns in order, so PETSc's search per entry is short). ``MAT_SORTED_FULL`` is
        not used: PETSc 3.18 adds the row length to the matrix's nonzero count on every call,
        past its allocation (a later MUMPS conversion of such a matrix crashed)."""
        c = _seqaij_array_functions()
        if c is not None and A.getType() == PETSc.Mat.Type.SEQAIJ and A.isAssembled():
            get, restore = c
            ptr = ctypes.POINTER(ctypes.c_double)()
            if get(A.handle, ctypes.byref(ptr)) == 0:
                np.ctypeslib.as_array(ptr, shape=(len(values),))[:] = values
                restore(A.handle, ctypes.byref(ptr))      # (the object's state goes up)
                A.assemble()
                return
        A.setValuesCSR(self._indptr, self._indices, values)
        A.assemble()

    def _owns(self, A) -> bool:
        """A is a matrix made here, its pattern still the CSR's (a pattern can only grow)."""
        if self._tag is None or not self._fast():
            return False
        tag = A.query(self._TAG)
        return (tag is not None and tag.handle == self._tag.handle
                and int(A.getInfo()["nz_used"]) == len(self._indices))

    def assemble(self, A: PETSc.Mat, bcs=(), diagonal: float = 1.0) -> PETSc.Mat:
        bcs = list(bcs)
        if not self._owns(A):
            A.zeroEntries()
            dolfinx.fem.petsc.assemble_matrix(A, self.form, bcs, diagonal)   # (diagonal= / diag=)
            A.assemble()
            return A
        csr = self._csr
        data = csr.data
        data[:] = 0.0
        assemble_matrix_csr(csr, self.form, bcs, diagonal)
        self._copy(A, data)
        return A


def import_gmsh():
    """Return the gmsh module (Debian's python3-gmsh 4.8, or the gmsh wheel)."""
    import gmsh

    return gmsh


def gmsh_version() -> str:
    """Version of the gmsh that meshes (4.8.0 on Debian 12; the wheel's on the current stack)."""
    return import_gmsh().__version__


def locate_point_dofs(space, collapsed, point, tol=1e-10):
    """Dofs of (sub)space ``space`` (with its collapsed space) located at ``point``.

    ``locate_dofs_geometrical((V_sub, V_collapsed), marker)`` returns
    ``[parent_dofs, collapsed_dofs]`` (0.5 and 0.11 alike); the parent dofs are returned.
    """
    point = np.asarray(point, dtype=float).reshape(3, 1)

    def marker(x):
        return np.linalg.norm(x - point, axis=0) < tol

    return dolfinx.fem.locate_dofs_geometrical((space, collapsed), marker)[0]


def petsc_options(prefix: str, options: dict | None):
    """Write ``options`` into the PETSc options database under ``prefix``."""
    opts = PETSc.Options()
    for key, value in (options or {}).items():
        opts[f"{prefix}{key}"] = value
    return opts
