# # The dodecahedral shell: the icosahedron's dual from the same twelve defects
#
# The paper's dodecahedron shell has the same twelve five-fold disclinations
# as its icosahedron shell; only the lattice differs, (P,P) instead of
# (P,0): the lattice lines run between the defects differently, and the
# shell facets into the dual solid. An isotropic continuum has no lattice
# lines, so it cannot see that difference. What stands in for it here is
# the side to which the defects buckle: the same twelve cone points of the
# rest metric (deficit π/3 each) pushed *inward* (dimples at the icosahedron's
# vertices = the dodecahedron's face centres) instead of outward. The other
# stand-in, the dodecahedron's own cone set (20 × π/5 at its vertices,
# `layout = "dodecahedron_cones"`), is compared in docs/results.md.
#
# As in demos/icosahedron.py (γ = 188, the sphere's rest curvature): the
# shell through a loading–unloading cycle, the P–V loop with numbered states,
# Q_l and |W_l| along it, renders coloured by the stretching and the bending
# energy density, and the final W_l beside the ideal dodecahedron's. Its
# fingerprint: W_6 = +0.1698, the icosahedron's magnitude with the opposite
# sign (the two solids share their symmetry group; the sign of the one l = 6
# invariant says which of them the shape is).
#
# Run: `.venv/bin/python demos/dodecahedron.py` (full size; tens of minutes),
# `--small` (or `FEM_SHELLS_DEMO_SMALL=1`): a coarse shell loaded to 0.3 p_c
# only, the size the test suite runs. Pictures and a summary go to
# `results/demos/dodecahedron/` or `$FEM_SHELLS_DEMO_OUT`.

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
out = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "results" / "demos" / "dodecahedron"))
# -

# ## The scene
# `scenes/dodecahedron.toml`: the icosahedral layout (core a = 0.1 R) with
# `branch = "inward"` (the ramp's seed is a dimple at every defect), γ = 188,
# a cycle to 1.2 p_c. The small run coarsens mesh and cores and loads to
# 0.3 p_c only.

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
demo = platonic_demo(ROOT / "scenes" / "dodecahedron.toml", "dodecahedron", out, overrides=overrides,
                     small=small)
wall = time.perf_counter() - t0

# ## What it shows
# The summary lists the jumps and the final W_l beside the dodecahedron's;
# a positive W_6 near +0.1698 is the dodecahedron, a negative one would be
# the icosahedron (the defects went outward after all).

if MPI.COMM_WORLD.rank == 0:
    print(f"wall time {wall:.0f} s")
