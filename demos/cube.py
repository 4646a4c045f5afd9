# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # The cubic shell: the octahedron's dual, from the cube's own cone set
#
# The paper's cube shell carries the six four-fold disclinations (charge +2,
# deficit 2π/3) of its octahedron shell on a (P,P) instead of a (P,0)
# lattice. An isotropic continuum has no lattice orientation, so the same six
# cone points give the same rest metric and the same octahedron. Two
# stand-ins were tried (docs/results.md): the six defects seeded *inward*
# (dimples at the cube's face centres) — here they turn outward again during
# the metric ramp and the shell is an octahedron (W_4 = +0.1593) — and the
# cube's own cone set, eight cone points of deficit π/2 at its vertices
# (`layout = "cube_cones"`; not a lattice defect, Σ s = 4π still). The
# second gives the cube, and this demo runs it.
#
# The demo: γ = 188, the sphere's rest curvature, a deflation–reinflation
# cycle under volume control (the paper's protocol), the P–V loop with numbered states, Q_l and |W_l| along it, renders
# coloured by the stretching and the bending energy density, and the final
# W_l beside the ideal cube's. Fingerprint: W_4 = −0.1593 (the octahedron
# has +0.1593: the one cubic l = 4 invariant, with the sign saying which).
#
# Run: `.venv/bin/python demos/cube.py` (full size, mesh 0.3 R and 0.1 R at the cores: 10 min;
# `KEY=VALUE` arguments override the scene, e.g. `mesh.size=0.2 mesh.core_size=0.07`),
# `--demo`: the same loop on a coarse mesh, a few minutes; `--small` (or
# `FEM_SHELLS_DEMO_SMALL=1`): a coarse shell deflated to V/V0 = 0.93 and back, the size the
# test suite runs. Output in `results/demos/cube/` or
# `$FEM_SHELLS_DEMO_OUT`.
#
# The file is in jupytext's percent format: it runs as a script and opens as a notebook
# (`jupytext --to notebook`, run from `demos/`); demos/icosahedron.py goes through the same
# steps one section each.

# %%
import os
import sys
import time
from pathlib import Path

from mpi4py import MPI

try:
    ROOT = Path(__file__).resolve().parents[1]
except NameError:           # a notebook (no __file__), which Jupyter runs in its folder, demos/
    ROOT = Path.cwd().resolve().parent
sys.path.insert(0, str(ROOT))

from fem_shells.demo import argv_overrides, platonic_demo  # noqa: E402

small = "--small" in sys.argv or os.environ.get("FEM_SHELLS_DEMO_SMALL") == "1"
out = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "results" / "demos" / "cube"))

# %% [markdown]
# ## The scene
# `scenes/cube.toml`: the `cube_cones` layout (core a = 0.15 R), outward
# branch, γ = 188, volume control, a cycle down to V/V0 = 0.76 and back in arc steps of 0.05. The small
# run coarsens mesh and cores and stops the deflation at V/V0 = 0.93.

# %%
SMALL = ["mesh.size=0.5", "defects.core=0.3", "mesh.core_size=0.2", "defects.ramp_steps=3",
         "analysis.cycle.v_min=0.93", "analysis.cycle.p_step=5.48"]    # arc steps of 0.1
# `--demo`: the whole loop on a coarse mesh (docs/results.md, "The other Platonic loops").
DEMO = ["mesh.size=0.5", "defects.core=0.25", "mesh.core_size=0.15", "defects.ramp_steps=3",
        "analysis.cycle.p_step=5.48", "analysis.cycle.v_min=0.77"]   # this mesh's second fold: 0.763
overrides = SMALL if small else DEMO if "--demo" in sys.argv else []
overrides += argv_overrides(sys.argv)   # KEY=VALUE arguments, e.g. mesh.size=0.2

# %% [markdown]
# ## The run
# `platonic_demo` does what `fem-shells run` does with this scene, keeping
# every converged state in memory: mesh refined at the cores (the defects
# are mesh nodes), ω from the P2 Poisson problem Δ_S ω = 1/R² − Σ s_k ρ_a,
# the metric ramped in at p = 0 (ω → tω, seeded on the scene's branch),
# then the loop by pseudo-arclength continuation; where the branch loses
# stability (MUMPS inertia, on dV·δw = 0 under volume control) the critical
# point is located and the shell jumps, at that volume, to the stable state of
# lower energy (a descent that pushes off any saddle it meets).

# %%
t0 = time.perf_counter()
demo = platonic_demo(ROOT / "scenes" / "cube.toml", "cube", out, overrides=overrides,
                     small=small)
wall = time.perf_counter() - t0

# %% [markdown]
# ## What it shows
# The final W_4 beside the cube's −0.1593: a negative W_4 is the cube, a
# positive one the octahedron.

# %%
if MPI.COMM_WORLD.rank == 0:
    print(f"wall time {wall:.0f} s")
if demo["failure"]:
    sys.exit(3)      # 3: the loop stopped early (a solver failure, said above)
