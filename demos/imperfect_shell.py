# %% [markdown]
# # The knockdown of a dimpled sphere
#
# A spherical shell with a small dent buckles far below the classical pressure
# p_c = 4√(κY)/R². This demo builds the dented shell, loads it by a growing pressure to the
# first critical point of its path (`[analysis.knockdown]`) for a few dent depths, and sets the
# knockdown factor κ_d = p_max/p_c beside the independent axisymmetric reference of the same
# energy (`physics.axisymmetric.imperfect_knockdown`, no FEM code).
#
#     .venv/bin/python demos/imperfect_shell.py
#         (FEM_SHELLS_DEMO_SMALL=1: γ = 10², a coarse mesh, δ/h = 0 and 0.05)
#
# ## 1. The scene
#
# A Gaussian dimple w̄(β) = −δ exp(−(β/β0)²) at the north pole, δ = amplitude·h with the plate
# thickness h = √(12(1−ν²)κ/Y), width λ = γ^{1/4} β0. The shell is stress-free in its dented
# shape: the run moves the mesh's nodes onto it, so the rest metric and curvature are the
# dent's (docs/imperfections.md).

# %%
import os
import sys
from pathlib import Path

try:
    ROOT = Path(__file__).resolve().parents[1]
except NameError:           # a notebook (no __file__), which Jupyter runs in its folder, demos/
    ROOT = Path.cwd().resolve().parent
sys.path.insert(0, str(ROOT))

from fem_shells.analyses.knockdown import knockdown  # noqa: E402
from fem_shells.physics.axisymmetric import imperfect_knockdown  # noqa: E402
from fem_shells.physics.theory import uniform_bifurcation_levels  # noqa: E402
from fem_shells.run import build_model  # noqa: E402
from fem_shells.scene import load_scene  # noqa: E402

SMALL = os.environ.get("FEM_SHELLS_DEMO_SMALL") == "1"
OUT = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "results" / "demos" / "imperfect_shell"))
SCENE = ROOT / "scenes" / "dimpled_knockdown.toml"
AMPLITUDES = [0.0, 0.05] if SMALL else [0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0]
GAMMA = 100 if SMALL else 1000
WIDTH = 1.5
MESH = 0.6 if SMALL else 0.2
ZONE = 3 if SMALL else 6          # elements across the dimple's half-width β0

# %% [markdown]
# ## 2. The knockdown, FEM and reference
#
# Each depth is the scene with `--set` overrides. `build_model` meshes the sphere (refined in
# the dimple's zone), moves the nodes onto the dented surface and builds the shell on it, at
# rest and stress-free; `knockdown` (what `fem-shells run` calls for `[analysis.knockdown]`)
# traces its pressure-controlled path to the first critical point and leaves the shell at the
# last point, one step past it. The reference traces the same shell's axisymmetric path and
# locates its fold to round-off. At δ = 0 the reference is the
# perfect sphere's exact first bifurcation p* (`theory.uniform_bifurcation_levels`), the limit
# of every dimple's fold as δ → 0 (Koiter). The FEM's δ = 0 keeps the dimple's refined zone:
# a mesh graded about one axis is itself a small imperfection, and its fold lies a little
# below p* (docs/imperfections.md, "The near-perfect limit").

# %%
rows = []
for amplitude in AMPLITUDES:
    beta0 = WIDTH * GAMMA ** -0.25          # λ = γ^(1/4) β0
    scene = load_scene(SCENE, [f"shell.fvk={GAMMA}", f"imperfection.0.amplitude={amplitude}",
                               f"imperfection.0.width={WIDTH}", f"mesh.size={MESH}",
                               f"imperfection.0.mesh_size={beta0 / ZONE}"])
    model = build_model(scene)
    (OUT / f"amplitude_{amplitude:g}").mkdir(parents=True, exist_ok=True)
    fem = knockdown(model, scene["analysis.knockdown"], OUT / f"amplitude_{amplitude:g}",
                    scene.parameters().critical_pressure, xdmf=False)
    if amplitude > 0:
        ref = imperfect_knockdown(GAMMA, amplitude, width=WIDTH)
        ref_kind, ref_p = ref["kind"], ref["p"]
    else:
        par = scene.parameters()
        (p_star, l_star, _), = uniform_bifurcation_levels(par.young, par.poisson, par.bending, par.radius)
        ref_kind, ref_p = f"bifurcation (l = {l_star})", p_star / par.critical_pressure
    rows.append((amplitude, fem["ratio"], fem["type"], ref_p))
    print(f"delta/h = {amplitude:g}: FEM {fem['type']} at {fem['ratio']:.5f} p_c, "
          f"reference {ref_kind} at {ref_p:.5f} p_c ({fem['ratio'] / ref_p - 1:+.2e})")

# %% [markdown]
# ## 3. The curve
#
# κ_d falls steeply for small dents (Koiter: as a power of δ set by the kind of the perfect
# sphere's bifurcation) and levels off for deep ones (the plateau of Lee et al. 2016).

# %%
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, ax = plt.subplots(figsize=(5, 3.5))
ax.plot([r[0] for r in rows], [r[3] for r in rows], "k-", label="axisymmetric reference")
ax.plot([r[0] for r in rows], [r[1] for r in rows], "o", label="FEM")
ax.set_xlabel("dimple depth δ/h")
ax.set_ylabel("knockdown p_max/p_c")
ax.set_title(f"λ = {WIDTH:g}, γ = {GAMMA:g}")
ax.legend()
fig.tight_layout()
OUT.mkdir(parents=True, exist_ok=True)
fig.savefig(OUT / "knockdown.png", dpi=120)
print(f"knockdown curve: {OUT / 'knockdown.png'}")

# %% [markdown]
# ## 4. The dimple as it buckles
#
# The deepest dimple's shell just past its fold: its displacement from the dented rest shape
# less its mean (a translation, which the pins decide) and less the mean of its normal part
# (the uniform shrinking under the pressure): what is left is the dimple's own deflection,
# scaled to 0.15 R at its largest and coloured by its normal component.

# %%
import numpy as np  # noqa: E402
from mpi4py import MPI  # noqa: E402

from fem_shells.io.plots import render_modes  # noqa: E402

if MPI.COMM_WORLD.size == 1:
    amplitude, ratio, kind, _ = rows[-1]
    u = model.displacement()
    x = u.function_space.tabulate_dof_coordinates()
    values = u.x.array.reshape(-1, 3)
    values -= values.mean(axis=0)
    normal = x / np.linalg.norm(x, axis=1)[:, None]
    values -= np.mean(np.einsum("ij,ij->i", values, normal)) * normal
    render_modes([(f"past the {kind} at {ratio:.4f} p_c", u)], OUT / "buckled_dimple.png",
                 title=f"delta/h = {amplitude:g}, lambda = {WIDTH:g}, gamma = {GAMMA:g}")
    print(f"the buckled dimple: {OUT / 'buckled_dimple.png'}")

