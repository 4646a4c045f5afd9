"""Equilibrium energies and pressure on the current communicator, printed as JSON (rank 0).

Used by tests/test_shell_mpi.py: run serially and under ``mpirun -n 2``.
"""
import json
import sys

from mpi4py import MPI

from fem_shells.mesh import sphere_mesh
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.newton import solve_equilibrium

size = float(sys.argv[1]) if len(sys.argv) > 1 else 0.4
mesh = sphere_mesh(size=size, degree=2, comm=MPI.COMM_WORLD)
params = ShellParameters.from_gamma(1e3)
model = ShellModel(mesh, params)
out = {}
res = solve_equilibrium(model, pressure=0.5 * params.critical_pressure, steps=2)
out["pressure_control"] = {"energy": res.energy, "volume_ratio": res.volume_ratio, "pressure": res.pressure}
res = solve_equilibrium(model, volume_ratio=0.97, steps=2)
out["volume_control"] = {"energy": res.energy, "volume_ratio": res.volume_ratio, "pressure": res.pressure}
if MPI.COMM_WORLD.rank == 0:
    print("RESULT " + json.dumps(out))
