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

import numpy as np
from mpi4py import MPI  # noqa: F401  before dolfinx: the PyPI wheels find libmpi through mpi4py
from petsc4py import PETSc

import dolfinx
import dolfinx.fem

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
