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
