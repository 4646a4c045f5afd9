# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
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
# much lower pressure, is deflated further, reinflated, and pops back.
#
# It goes in five steps, one section each, with the package's own functions
# (the steps of `fem_shells.demo.platonic_demo`, which the other four Platonic
# demos call in one go):
#
# 1. **the scene**: the TOML file and the numbers that set the physics;
# 2. **the rest metric**: ω on the mesh, and the angle deficits it carries;
# 3. **the forms' energy**: the ShellModel's terms, the metric ramped in at p = 0;
# 4. **the continuation**: the volume-controlled cycle, `fem-shells run`'s own;
# 5. **reading the result**: the jumps, the W_6 fingerprint against the ideal
#    icosahedron's, the Landau picture, the pictures.
#
# Run: `.venv/bin/python demos/icosahedron.py` (full size, mesh 0.3 R and 0.1 R at the cores: 10 min;
# `KEY=VALUE` arguments override the scene, e.g. `mesh.size=0.2 mesh.core_size=0.07`),
# `--demo` (what `make demo` runs): the same loop, snap and pop-back included, on a
# coarse mesh, a few minutes; `--small` (or `FEM_SHELLS_DEMO_SMALL=1`; what the test
# suite runs): a coarse shell deflated to V/V0 = 0.93 and back, before its snap, about
# a minute. Pictures and a summary go to
# `results/demos/icosahedron/` or `$FEM_SHELLS_DEMO_OUT`.
#
# The file is in jupytext's percent format: `jupytext --to notebook demos/icosahedron.py`
# (or opening it in Jupyter with jupytext installed) makes it a notebook, run from `demos/`;
# in a notebook set `FEM_SHELLS_DEMO_SMALL=1` (or edit `small` below) for the small run.

# %%
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

try:
    ROOT = Path(__file__).resolve().parents[1]
except NameError:           # a notebook (no __file__), which Jupyter runs in its folder, demos/
    ROOT = Path.cwd().resolve().parent
sys.path.insert(0, str(ROOT))

from fem_shells.analyses.metric import measured_deficits  # noqa: E402
from fem_shells.demo import (argv_overrides, demo_loop, demo_model, demo_ramp, demo_report,  # noqa: E402
                             demo_scene)

comm = MPI.COMM_WORLD
say = print if comm.rank == 0 else (lambda *a, **k: None)
small = "--small" in sys.argv or os.environ.get("FEM_SHELLS_DEMO_SMALL") == "1"
out = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "results" / "demos" / "icosahedron"))

# %% [markdown]
# ## 1. The scene
#
# `scenes/icosahedron.toml` holds the shell: R = 1, Y = 188, γ = 188 (κ = 1),
# ν = 1/3, `rest_curvature = "sphere"`, the `icosahedral` layout with core
# a = 0.1 R (lattice ratio R/a = 10), the outward branch (cones), volume control
# (`[load] control = "volume"`) and an `[analysis.cycle]` down to V/V0 = 0.7 in arc
# steps of 0.05. The small run coarsens the mesh and the cores and stops the
# deflation at V/V0 = 0.93, before the snap: the shell is faceted already, which is
# what the test checks. `--demo` runs the whole loop, snap and pop-back included, on
# the small run's mesh, deflated to V/V0 = 0.75 (what `make demo` runs: docs/results.md,
# "The default demo"; its jumps are within 0.003 p_c of a finer mesh's, cores 0.25 R,
# 940 cells).
#
# Four numbers set the physics:
#
# * the Föppl–von Kármán number γ = Y R²/κ: stretching against bending; a large γ
#   makes stretching dear, and the shell gives it up by bending into facets;
# * h/R, the thickness of the equivalent plate (h = √(12(1 − ν²) κ/Y)), thin here;
# * R/a, the sphere's radius over the defect cores' (the lattice spacing's scale);
# * p_c = 4√(κY)/R², the classical buckling pressure of the round, stress-free
#   sphere: every pressure below is in its units.

# %%
SMALL = ["mesh.size=0.5", "defects.core=0.3", "mesh.core_size=0.2", "defects.ramp_steps=3",
         "analysis.cycle.v_min=0.93", "analysis.cycle.p_step=5.48"]    # arc steps of 0.1
DEMO = ["mesh.size=0.5", "defects.core=0.3", "mesh.core_size=0.2", "defects.ramp_steps=3",
        "analysis.cycle.v_min=0.75", "analysis.cycle.p_step=5.48"]   # arc steps of 0.1 (jumps located to 10⁻³ of one)
overrides = SMALL if small else DEMO if "--demo" in sys.argv else []
overrides += argv_overrides(sys.argv)   # KEY=VALUE arguments, e.g. mesh.size=0.2

scene, log = demo_scene(ROOT / "scenes" / "icosahedron.toml", "icosahedron", out, overrides)
derived = scene.derived()
pc = derived["p_c_classical"]
say(f"  γ = Y R²/κ = {derived['fvk']:.4g}: stretching against bending (√γ = {math.sqrt(derived['fvk']):.3g})")
say(f"  h/R = {derived['aspect_ratio']:.3g}: the equivalent plate's thickness over the radius")
say(f"  R/a = {derived['lattice_ratio']:.3g}: the radius over the defect cores' a = {scene['defects']['core']:g}")
say(f"  p_c = {pc:.4g}: the round shell's classical buckling pressure, the pressure unit below")

# %% [markdown]
# ## 2. The rest metric
#
# The twelve +1 disclinations sit at an icosahedron's vertices. Each is a cone
# point of the rest metric ḡ = e^{2ω} g, g the round sphere's: the rest Gaussian
# curvature K̄ = e^{−2ω}(1/R² − Δ_S ω) vanishes away from the cores and carries
# the angle deficit s_k = π/3 inside core k, Σ s_k = 4π as Gauss–Bonnet asks.
# So ω solves the Poisson problem on the sphere
#
#     Δ_S ω = 1/R² − Σ_k s_k ρ_a(·, x_k),
#
# ρ_a a unit-mass core profile of radius a (fem_shells.physics.metric), its
# constant fixed by the rest area ∫e^{2ω} dA = 4πR². `demo_model` builds the mesh,
# refined at the cores (the defects are mesh nodes), solves for ω in P2
# (fem_shells.analyses.metric) and builds the ShellModel with it. We read the
# deficits back from ω by Gauss–Bonnet on discs around each core: each should be π/3.

# %%
t0 = time.perf_counter()
model = demo_model(scene)
disclinations = scene.disclinations()
omega = model.omega.x.array
w_min, w_max = comm.allreduce(omega.min(), op=MPI.MIN), comm.allreduce(omega.max(), op=MPI.MAX)
say(f"rest metric: {len(disclinations)} cone points, ω from {w_min:+.3f} to {w_max:+.3f} (its maxima at the cores)")
deficits = measured_deficits(model.omega, disclinations, scene["defects"]["core"], scene["shell"]["radius"])
read = [s for s in deficits if s is not None]
say("angle deficits / (π/3): " + " ".join("n/a" if s is None else f"{s / (math.pi / 3):.3f}" for s in deficits))
if read:
    say(f"  mean {np.mean(read) / (math.pi / 3):.4f}, total {sum(read) / math.pi:.3f} π "
        f"(Gauss–Bonnet: 4π over the twelve)")

# %% [markdown]
# ## 3. The forms' energy
#
# The ShellModel (fem_shells.physics.shell) is a nonlinear Koiter shell on the
# sphere mesh; the deformed surface φ = X + u carries, in the rest metric ḡ,
#
# * the **stretching** energy U_s = ∫ W_s(ε) e^{2ω} dA, ε = (e^{−2ω} C − P)/2 the
#   strain against ḡ, W_s = Y/(2(1 − ν²)) [(1 − ν) tr ε² + ν (tr ε)²];
# * the **bending** energy U_b = ∫ κ/2 e^{−2ω} [(1 − ν)|b − b̄|² + ν tr(b − b̄)²] dA
#   in the Hellan–Herrmann–Johnson mixed form (the moment tensor σ an unknown,
#   the Hessian of φ taken distributionally), b̄ the sphere's rest curvature;
# * the **pressure** term p V(φ): under volume control p is the Lagrange multiplier
#   of the enclosed volume.
#
# At t = 0 the metric is the sphere's and the shell sits at rest; the metric is
# ramped in at p = 0, ω → tω, t = 0 → 1 (seeded on the outward branch: the cones
# point out). The flat-cone metric cannot be embedded as a round sphere: the shell
# buckles out at the cores, trading stretching for bending.

# %%
say("the ShellModel's terms: " + ", ".join(sorted(model.energy)))
ramp = demo_ramp(model, scene)
e = model.energies()
say(f"at p = 0, t = 1: stretching U_s = {e['stretching']:.4g}, bending U_b = {e['bending']:.4g} "
    f"(U_s/U_b = {e['stretching'] / e['bending']:.3g}), V/V0 = {model.volume() / model.reference_volume:.4f}")

# %% [markdown]
# ## 4. The continuation
#
# The volume-controlled cycle is `fem-shells run`'s own (`trace_loop`, on the
# `CycleTracer` of fem_shells.analyses.loop), which keeps here every converged state
# in memory: pseudo-arclength continuation deflates the shell (V/V0 falls, p rises);
# where the branch loses stability (MUMPS inertia, on dV·δw = 0 under volume control)
# the critical point is located and the shell **snaps**, at that volume, to the stable
# state of lower energy (a descent that pushes off any saddle it meets), far down in
# pressure; the **buckled branch** is deflated to v_min, then reinflated, until it
# loses stability in turn and **pops back** onto the faceted icosahedral branch.
# The bar shows the leg, p/p_c, V/V0 and W_6.

# %%
t1 = time.perf_counter()
loop = demo_loop(model, scene, "icosahedron", out, log)

# %% [markdown]
# ## 5. Reading the result
#
# `demo_report` prints the jumps (upper and lower snap pressures in units of p_c,
# the volumes before and after), the final W_l beside the ideal icosahedron's
# (computed from geometry by fem_shells.shapes.platonic) and the Landau picture, and
# writes `loop.png` (P–V loop with numbered states, Q_l and |W_l| along it),
# `states.png` (the shell at the numbered states coloured by the stretching and by the
# bending energy density: ridges and vertices light up) and `landau.png`.
#
# The icosahedron's W_6 = −0.1698 is fixed by symmetry: the l = 6 harmonics invariant
# under the icosahedral group span one dimension, so *any* icosahedral shape with
# Q_6 ≠ 0 has |W_6| = 0.1698, and its sign says whether the vertices point out
# (icosahedron, W_6 < 0) or in (its dual, the dodecahedron, W_6 > 0). Departures
# measure the mesh's broken symmetry, and after the snap the broken icosahedral
# symmetry itself: l = 2 and 4 appear at the snap.
#
# The Landau picture (fem_shells.analyses.landau) reads the loading branch as a
# single-mode expansion in the amplitude of the l = 6 icosahedral mode: its cubic
# invariant selects the icosahedral shape, the fitted expansion predicts where the
# branch folds (the snap), and the modes outside the icosahedral set, S, stay at the
# mesh's noise until mode coupling sets in and they jump at the snap.

# %%
demo = demo_report(model, scene, "icosahedron", loop, out, small=small,
                   wall_seconds={"setup_and_ramp": t1 - t0, "loop": time.perf_counter() - t1})
say(f"wall time {time.perf_counter() - t0:.0f} s")
if demo["failure"]:
    sys.exit(3)      # 3: the loop stopped early (a solver failure, said above)
