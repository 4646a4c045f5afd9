# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # The tetrahedral shell: deflated to V/V0 = 0.8
#
# Four disclinations of charge +3 (deficit π: three-fold sites) at the
# vertices of a tetrahedron, Σ q = 12. The paper's tetrahedron shell shows
# no snap: it stays tetrahedral while four inward triangular bulges deepen.
# So this demo deflates it under volume control to V/V0 = 0.8 instead of
# running a pressure cycle, and reads the same things as the others: the
# P–V path with numbered states, Q_l and |W_l| along it, renders coloured
# by the stretching and the bending energy density, and the final W_l beside
# the ideal tetrahedron's.
#
# Fingerprint: Q_3 is the tetrahedron's largest harmonic — the only class
# with odd l — but W_3 vanishes identically (the Wigner 3j symbol
# (3 3 3; m1 m2 m3) is antisymmetric, so every odd-l W_l is 0 for every
# shape; the paper's "W_3 = 0 because the tetrahedron is self-dual" is not
# the reason). The lowest non-zero one is W_4, |W_4| = 0.1593: the
# tetrahedral group's one l = 4 invariant is the cubic one. Its *sign* is no
# class mark here: x → −x turns a tetrahedron into its dual and leaves every
# even-l coefficient as it is, so both signs are tetrahedral. It tells the
# flat-faced polyhedron (+0.1593) from a sphere with four bumps at its
# vertices (−0.1593, the cube's sign), and the faceted shell is the second.
#
# Run: `.venv/bin/python demos/tetrahedron.py` (full size, mesh 0.3 R and 0.1 R at the cores:
# under a minute; `KEY=VALUE` arguments override the scene), `--small` (or
# `FEM_SHELLS_DEMO_SMALL=1`): coarse, four deflation steps only, the
# size the test suite runs. Output in `results/demos/tetrahedron/` or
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
out = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "results" / "demos" / "tetrahedron"))

# %% [markdown]
# ## The scene
# `scenes/tetrahedron.toml`: the tetrahedral layout (core a = 0.15 R),
# outward branch, γ = 188, volume control, `[analysis.path]` until
# V/V0 = 0.8. V0 is the reference sphere's volume: the faceted shell at
# p = 0 already encloses less (a tetrahedron of the sphere's area holds half
# its volume; this shell, rounded by bending, about 0.89 V0 on the coarse
# mesh). The small run coarsens mesh and cores and takes four steps.

# %%
SMALL = ["mesh.size=0.5", "defects.core=0.3", "mesh.core_size=0.2", "defects.ramp_steps=3",
         "analysis.path.max_steps=4", "analysis.path.ds=0.05", "analysis.path.ds_max=0.05"]
overrides = SMALL if small else []
overrides += argv_overrides(sys.argv)   # KEY=VALUE arguments, e.g. mesh.size=0.2

# %% [markdown]
# ## The run
# `platonic_demo` does what `fem-shells run` does with this scene, keeping
# every converged state in memory: mesh refined at the cores (the defects
# are mesh nodes), ω from the P2 Poisson problem Δ_S ω = 1/R² − Σ s_k ρ_a,
# the metric ramped in at p = 0 (ω → tω, seeded on the scene's branch),
# then the loop by pseudo-arclength continuation; where the branch loses
# stability (MUMPS inertia) the critical point is located and the shell
# jumps to the stable state of lower enthalpy at that pressure.

# %%
t0 = time.perf_counter()
demo = platonic_demo(ROOT / "scenes" / "tetrahedron.toml", "tetrahedron", out, overrides=overrides,
                     small=small)
wall = time.perf_counter() - t0

# %% [markdown]
# ## What it shows
# The final W_4 beside the tetrahedron's +0.1593 (equal in size, opposite in
# sign: the shell is a sphere with four cones, not the flat-faced solid), and
# Q_3 the largest Q_l.

# %%
if MPI.COMM_WORLD.rank == 0:
    print(f"wall time {wall:.0f} s")
if demo["failure"]:
    sys.exit(3)      # 3: the loop stopped early (a solver failure, said above)
