"""VTX (ADIOS2 ``.bp``) output read back: what ParaView's ADIOS2VTXReader gets is the field.

``io.write_fields`` writes VTX where dolfinx has ADIOS2 (the current stack). The
``.bp`` folder is read back with ADIOS2's own Python API in a separate
interpreter (the ``adios2`` wheel brings its own libadios2; it is kept out of the
process that has dolfinx's): every block's node coordinates x, cells and
point values. The field written is the P2 interpolant of a known smooth f, so each
value read must equal f at the coordinates read with it (exact at P2 dofs up to
round-off), the node and cell counts those of the P2 space and the mesh, and each
cell's midside nodes halfway between its vertices (VTK's Lagrange node order).
Skipped where dolfinx has no ADIOS2 (Debian 12) or no ``adios2`` module is installed.
"""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fem_shells import compat

pytestmark = pytest.mark.skipif(not compat.HAS_VTX, reason="this dolfinx has no ADIOS2 (VTX)")

READER = textwrap.dedent("""
    import json, sys
    import adios2
    out = {"blocks": []}
    with adios2.FileReader(sys.argv[1]) as f:
        names = f.available_variables()
        out["variables"] = sorted(names)
        out["steps"] = int(names["step"]["AvailableStepsCount"])
        for b in range(len(f.all_blocks_info("geometry")[0])):      # one block per writing rank
            read = lambda name: f.read(name, block_id=b)
            out["blocks"].append({"x": read("geometry").reshape(-1, 3).tolist(),
                                  "u": read(sys.argv[2]).reshape(-1, 3).tolist(),
                                  "cells": read("connectivity").reshape(-1, 7)[:, 1:].tolist(),
                                  "ghost": read("vtkGhostType").tolist()})
    print(json.dumps(out))
""")


def field(x):
    """f(x) = (x y, sin z, x²): smooth, not in P2, so the check sees the dof values, not a lucky interpolant."""
    return np.stack([x[0] * x[1], np.sin(x[2]), x[0] ** 2])


def _read_back(bp, name):
    pytest.importorskip("adios2")
    proc = subprocess.run([sys.executable, "-c", READER, str(bp), name], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


WRITER = textwrap.dedent("""
    import json, sys
    import dolfinx.fem
    from fem_shells import compat, io
    from fem_shells.mesh import sphere_mesh
    sys.path.insert(0, sys.argv[2])
    from test_vtx import field
    mesh = sphere_mesh(1.0, 0.5, 2)
    V = compat.lagrange_space(mesh, 2, 3)
    u = dolfinx.fem.Function(V, name="displacement")
    u.interpolate(field)
    io.write_fields(sys.argv[1], mesh, [u], mesh.comm)
    if mesh.comm.rank == 0:
        print(json.dumps({"nodes": V.dofmap.index_map.size_global,
                          "cells": mesh.topology.index_map(2).size_global}))
""")


def _check(bp, counts, ranks):
    """The .bp at ``bp`` holds the P2 interpolant of ``field``: one block per rank, values = field(x)."""
    data = _read_back(bp, "displacement")
    assert {"geometry", "connectivity", "types", "displacement", "vtkGhostType"} <= set(data["variables"])
    assert data["steps"] == 1 and len(data["blocks"]) == ranks
    xs = []
    for block in data["blocks"]:
        x, vals, cells = np.array(block["x"]), np.array(block["u"]), np.array(block["cells"])
        assert np.allclose(np.linalg.norm(x, axis=1), 1.0, atol=1e-12)       # P2 nodes: on the sphere
        assert np.abs(vals - field(x.T).T).max() < 1e-13
        # VTK's Lagrange triangle order: three vertices, then the nodes on edges 01, 12, 20;
        # a midside node of the curved P2 sphere cell is as far from both ends of its edge
        for a, b, m in ((0, 1, 3), (1, 2, 4), (2, 0, 5)):
            da = np.linalg.norm(x[cells[:, m]] - x[cells[:, a]], axis=1)
            db = np.linalg.norm(x[cells[:, m]] - x[cells[:, b]], axis=1)
            edge = np.linalg.norm(x[cells[:, a]] - x[cells[:, b]], axis=1)
            assert np.all(edge > 0) and np.abs(da - db).max() < 1e-8 * edge.max()
            assert np.all(da < edge)
        xs.append(x)
    # every dof of the space is written (ranks share their ghosts): distinct nodes = global dofs
    distinct = np.unique(np.round(np.concatenate(xs), 10), axis=0)
    assert len(distinct) == counts["nodes"]
    assert sum(len(b["cells"]) for b in data["blocks"]) >= counts["cells"]


def test_vtx_read_back_is_the_field(tmp_path):
    proc = subprocess.run([sys.executable, "-c", WRITER, str(tmp_path / "shape.xdmf"), str(Path(__file__).parent)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    _check(tmp_path / "shape.bp", json.loads(proc.stdout.strip().splitlines()[-1]), ranks=1)
    assert (tmp_path / "shape.xdmf").exists() and not list(tmp_path.glob(".*"))


@pytest.mark.mpi
def test_vtx_read_back_two_ranks(tmp_path, run_mpi):
    script = tmp_path / "write.py"
    script.write_text(WRITER)
    proc = run_mpi([script, tmp_path / "shape.xdmf", Path(__file__).parent])
    assert proc.returncode == 0, proc.stderr
    _check(tmp_path / "shape.bp", json.loads(proc.stdout.strip().splitlines()[-1]), ranks=2)
