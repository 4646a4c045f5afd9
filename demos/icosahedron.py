# # The icosahedral shell: a deflation loop
#
# A crystalline shell made of a triangular lattice cannot close on a sphere
# without topological defects: Euler's theorem asks for twelve five-fold
# disclinations (charge q = +1, angle deficit π/3) on a lattice of the
# paper's (P,0) type, placed at the vertices of an icosahedron. In the
# continuum they are cone points of the shell's *rest metric*
# ḡ = e^{2ω} g_sphere, flat away from the defects, and the shell, pressed
# onto a round sphere, is prestressed: it facets into an icosahedron.
#
# This demo follows the paper's Fig. 3: the defected shell (γ = Y R²/κ = 188,
# the paper's quoted γ — in our bending convention its shells have γ = 376, see
# docs/evolver.md and scenes/icosahedral_deflation.toml — rest curvature of the sphere) is
# deflated under volume control, the pressure its Lagrange multiplier, until its
# icosahedral branch loses stability; it snaps at fixed volume to a buckled state of
# much lower pressure, is deflated further, reinflated, and pops back. We read
#
# 1. the pressure–volume loop with numbered states, the two jumps (volume, and
#    pressure before and after, in units of p_c);
# 2. the shape spectrum Q_l and |W_l| along the loop: W_6 is the icosahedral
#    fingerprint, l = 2 and 4 appear at the snap;
# 3. renders of the shell at the numbered states coloured by the stretching
#    and by the bending energy density (ridges and vertices light up);
# 4. the final W_l beside the ideal icosahedron's, computed from geometry.
#
# Run: `.venv/bin/python demos/icosahedron.py` (full size, mesh 0.3 R and 0.1 R at the cores: 10 min;
# `KEY=VALUE` arguments override the scene, e.g. `mesh.size=0.2 mesh.core_size=0.07`),
# `--demo` (what `make demo` runs): the same loop, snap and pop-back included, on a
# coarse mesh, a few minutes; `--small` (or `FEM_SHELLS_DEMO_SMALL=1`; what the test
# suite runs): a coarse shell deflated to V/V0 = 0.93 and back, before its snap, about
# a minute. Pictures and a summary go to
# `results/demos/icosahedron/` or `$FEM_SHELLS_DEMO_OUT`.

# +
import os
import sys
import time
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fem_shells.demo import argv_overrides, platonic_demo  # noqa: E402

small = "--small" in sys.argv or os.environ.get("FEM_SHELLS_DEMO_SMALL") == "1"
out = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "results" / "demos" / "icosahedron"))
# -

# ## The scene
# `scenes/icosahedron.toml` holds the shell: R = 1, Y = 188, γ = 188 (κ = 1),
# ν = 1/3, `rest_curvature = "sphere"`, the `icosahedral` layout with core
# a = 0.1 R (lattice ratio R/a = 10), the outward branch (cones), volume control
# (`[load] control = "volume"`) and an `[analysis.cycle]` down to V/V0 = 0.7 in arc
# steps of 0.05. The small run coarsens the mesh and the cores and stops the
# deflation at V/V0 = 0.93, before the snap: the shell is faceted already, which is
# what the test checks.

SMALL = ["mesh.size=0.5", "defects.core=0.3", "mesh.core_size=0.2", "defects.ramp_steps=3",
         "analysis.cycle.v_min=0.93", "analysis.cycle.p_step=5.48"]    # arc steps of 0.1
# `--demo`: the whole loop, snap and pop-back included, on the small run's mesh, deflated to
# V/V0 = 0.75 (what `make demo` runs: docs/results.md, "The default demo"; its jumps are
# within 0.003 p_c of a finer mesh's, cores 0.25 R, 940 cells).
DEMO = ["mesh.size=0.5", "defects.core=0.3", "mesh.core_size=0.2", "defects.ramp_steps=3",
        "analysis.cycle.v_min=0.75", "analysis.cycle.p_step=5.48"]   # arc steps of 0.1 (jumps located to 10⁻³ of one)
overrides = SMALL if small else DEMO if "--demo" in sys.argv else []
overrides += argv_overrides(sys.argv)   # KEY=VALUE arguments, e.g. mesh.size=0.2

# ## The run
# `platonic_demo` does what `fem-shells run` does with this scene, keeping
# every converged state in memory: mesh refined at the cores (the defects
# are mesh nodes), ω from the P2 Poisson problem Δ_S ω = 1/R² − Σ s_k ρ_a,
# the metric ramped in at p = 0 (ω → tω, seeded on the scene's branch),
# then the loop by pseudo-arclength continuation; where the branch loses
# stability (MUMPS inertia, on dV·δw = 0 under volume control) the critical
# point is located and the shell jumps, at that volume, to the stable state of
# lower energy (a descent that pushes off any saddle it meets).

t0 = time.perf_counter()
demo = platonic_demo(ROOT / "scenes" / "icosahedron.toml", "icosahedron", out, overrides=overrides,
                     small=small)
wall = time.perf_counter() - t0

# ## What it shows
# The summary printed above lists the jumps (upper and lower snap pressures
# in units of p_c), the final W_l beside the icosahedron's, and where the
# pictures are. The icosahedron's W_6 = −0.1698 is fixed by symmetry: the
# l = 6 harmonics invariant under the icosahedral group span one dimension,
# so *any* icosahedral shape with Q_6 ≠ 0 has |W_6| = 0.1698, and its sign
# says whether the vertices point out (icosahedron, W_6 < 0) or in (its
# dual, the dodecahedron, W_6 > 0). Departures measure the mesh's broken
# symmetry, and after the snap the broken icosahedral symmetry itself.

if MPI.COMM_WORLD.rank == 0:
    print(f"wall time {wall:.0f} s")
sys.exit(3 if demo["failure"] else 0)      # 3: the loop stopped early (a solver failure, said above)
