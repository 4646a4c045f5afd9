"""The defected rest metric and a shell energy on the current communicator, printed as JSON (rank 0).

Used by tests/test_defects_run.py: run serially and under ``mpirun -n 2``. The
defect points are mesh nodes (size 0.35, core_size 0.15). ``dof0_shared`` says
whether global dof 0 of the ω space (the Poisson solve's fixed dof) is a ghost on
the other rank: then that rank must constrain it too (it did not, and the
2-rank ω and deficits came out wrong: 2.81 instead of 3.14 for one site). The
partition of this mesh varies from run to run (both cases were seen).
"""
import json

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx

from fem_shells import compat
from fem_shells.analyses.defects import branch_indicator, seed_displacement
from fem_shells.analyses.metric import measured_deficits, rest_conformal_factor
from fem_shells.mesh import sphere_mesh
from fem_shells.physics.defects import layout_disclinations
from fem_shells.physics.shell import ShellModel, ShellParameters

comm = MPI.COMM_WORLD
d = layout_disclinations("tetrahedral")
core = 0.3
mesh = sphere_mesh(1.0, 0.35, 2, refine_points=[x.position for x in d], core_size=0.15, comm=comm,
                   node_points=True)
imap = compat.lagrange_space(mesh, 2).dofmap.index_map
dof0_shared = comm.allreduce(int(imap.size_local > 0 and imap.local_range[0] != 0
                                 and 0 in np.asarray(imap.ghosts)), op=MPI.SUM)
out = {"dof0_shared": bool(dof0_shared)}
dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 6})
integral = lambda f: comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(f)), op=MPI.SUM)  # noqa: E731
for method in ("fem", "closed_form"):
    omega = rest_conformal_factor(mesh, d, core, 1.0, method)
    out[method] = {"measured_deficits": measured_deficits(omega, d, core, 1.0),
                   "dirichlet": integral(ufl.inner(ufl.grad(omega), ufl.grad(omega)) * dx),
                   "mean_square": integral(omega * omega * dx)}
# the shell with the FEM ω, displaced by an outward seed of 5% R: energies and branch indicator
model = ShellModel(mesh, ShellParameters.from_gamma(1e3, rest_curvature="flat"), omega=omega)
model.set_displacement(seed_displacement(d, 1.0, 0.05))
out["shell"] = {"energy": model.energies(), "volume": model.volume(), "indicator": branch_indicator(model, d)}
if comm.rank == 0:
    print("RESULT " + json.dumps(out))
