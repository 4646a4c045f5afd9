"""The XDMF time series written step by step (io.append_series_step), serially or under mpirun -n 2.

Step k holds u_k(x) = k·x (a P2 vector field on a sphere of radius 1, exact in P2);
rank 0 reads the committed series back with meshio and prints, as one RESULT line, the
number of steps, the largest |u - k·x| over the nodes of every step, and the files left.
"""
import json
import sys
import tempfile
from pathlib import Path

import dolfinx.fem
import numpy as np
from mpi4py import MPI

from fem_shells import compat, io
from fem_shells.mesh import sphere_mesh

STEPS = 4
comm = MPI.COMM_WORLD
mesh = sphere_mesh(size=0.5, comm=comm)
u = dolfinx.fem.Function(compat.lagrange_space(mesh, 2, 3), name="displacement")
folder = Path(comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None))
series = folder / "path.xdmf"
for k in range(STEPS):
    u.interpolate(lambda x, k=k: k * x)
    io.append_series_step(series, mesh, u, k, comm)
    assert comm.rank > 0 or io.series_steps(series) == k + 1

if comm.rank == 0:
    import meshio

    with meshio.xdmf.TimeSeriesReader(str(series)) as reader:
        points, _ = reader.read_points_cells()
        errors = []
        for k in range(reader.num_steps):
            t, data, _ = reader.read_data(k)
            errors.append(float(np.abs(np.asarray(data["displacement"])[:, :3] - k * points[:, :3]).max())
                          + abs(t - k))
        steps = reader.num_steps
    print("RESULT " + json.dumps({"steps": steps, "nodes": len(points), "error": max(errors),
                                  "files": sorted(p.name for p in folder.iterdir())}), flush=True)
sys.exit(0)
