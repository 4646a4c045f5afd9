# # The octahedral shell: six four-fold disclinations
#
# Six disclinations of charge +2 (deficit 2π/3: a four-fold site of a
# triangular lattice) at the vertices of an octahedron, Σ q = 12. They are
# cone points of the rest metric; the shell, prestressed on the sphere,
# facets into an octahedron. The paper's octahedron shell shows no snap on
# loading (it stays octahedral, with eight inward triangular bulges) and a
# jump in volume on unloading.
#
# The demo: γ = 188, the sphere's rest curvature, a loading–unloading cycle,
# the P–V loop with numbered states, Q_l and |W_l| along it, renders
# coloured by the stretching and the bending energy density, and the final
# W_l beside the ideal octahedron's. Fingerprint: W_4 = +0.1593 (the cube,
# its dual, has −0.1593).
#
# Run: `.venv/bin/python demos/octahedron.py` (full size; tens of minutes),
# `--small` (or `FEM_SHELLS_DEMO_SMALL=1`): coarse, loaded to 0.3 p_c only,
# the size the test suite runs. Output in `results/demos/octahedron/` or
# `$FEM_SHELLS_DEMO_OUT`.

# +
import os
import sys
import time
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fem_shells.demo import platonic_demo  # noqa: E402

small = "--small" in sys.argv or os.environ.get("FEM_SHELLS_DEMO_SMALL") == "1"
out = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "results" / "demos" / "octahedron"))
# -

# ## The scene
# `scenes/octahedron.toml`: the octahedral layout (core a = 0.15 R), outward
# branch, γ = 188, a cycle to 1.2 p_c. The small run coarsens mesh and cores
# and loads to 0.3 p_c only.

SMALL = ["mesh.size=0.5", "defects.core=0.3", "mesh.core_size=0.2", "defects.ramp_steps=3",
         "analysis.cycle.p_max=16.5", "analysis.cycle.p_step=5.5"]     # p_c = 54.8: to 0.3 p_c
overrides = SMALL if small else []

# ## The run
# `platonic_demo` does what `fem-shells run` does with this scene, keeping
# every converged state in memory: mesh refined at the cores (the defects
# are mesh nodes), ω from the P2 Poisson problem Δ_S ω = 1/R² − Σ s_k ρ_a,
# the metric ramped in at p = 0 (ω → tω, seeded on the scene's branch),
# then the loop by pseudo-arclength continuation; where the branch loses
# stability (MUMPS inertia) the critical point is located and the shell
# jumps to the stable state of lower enthalpy at that pressure.

t0 = time.perf_counter()
demo = platonic_demo(ROOT / "scenes" / "octahedron.toml", "octahedron", out, overrides=overrides,
                     small=small)
wall = time.perf_counter() - t0

# ## What it shows
# The final W_4 beside the octahedron's +0.1593 (l = 4 is the lowest l at
# which an octahedral shape has a harmonic; its one invariant fixes |W_4|).

if MPI.COMM_WORLD.rank == 0:
    print(f"wall time {wall:.0f} s")
