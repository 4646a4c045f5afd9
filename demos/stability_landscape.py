# %% [markdown]
# # The stability landscape of a dented sphere
#
# How close is a pressurised shell to buckling? Push one point in by a prescribed
# displacement d and read the force F(d) (Virot et al. 2017 on cylinders, Hutchinson &
# Thompson 2017 on spheres): F rises, passes a maximum F_max and comes back to 0 at d*, where
# the probed shell is an equilibrium of the unprobed one, the mountain pass between the
# unbuckled and the buckled shell, with one negative direction. The work ΔE = ∫F dd to get
# there is the energy barrier; both vanish as the pressure reaches the knockdown.
#
#     .venv/bin/python demos/stability_landscape.py
#         (FEM_SHELLS_DEMO_SMALL=1: γ = 10², a coarse mesh, the two pressures nearest the knockdown)
#
# ## 1. The scene
#
# `scenes/probe_landscape.toml`: γ = 10³, a dimple δ/h = 0.2, λ = 1.5 at the south pole,
# probed at its centre (`[analysis.probe]`, displacement control, docs/imperfections.md).
# The dented shell's knockdown p_k, where the landscape must vanish, comes from the
# axisymmetric reference of the same energy (`physics.axisymmetric.imperfect_knockdown`).

# %%
import os
import sys
from pathlib import Path

try:
    ROOT = Path(__file__).resolve().parents[1]
except NameError:           # a notebook (no __file__), which Jupyter runs in its folder, demos/
    ROOT = Path.cwd().resolve().parent
sys.path.insert(0, str(ROOT))

from fem_shells.physics.axisymmetric import imperfect_knockdown  # noqa: E402
from fem_shells.run import run_scene  # noqa: E402
from fem_shells.scene import load_scene  # noqa: E402

SMALL = os.environ.get("FEM_SHELLS_DEMO_SMALL") == "1"
OUT = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "results" / "demos" / "stability_landscape"))
SCENE = ROOT / "scenes" / "probe_landscape.toml"
# small: γ = 10² (ℓ = γ^(-1/4) R = 0.32, β0 = 0.47), mesh 0.6, three elements across β0, the
# probe node's elements ℓ/5: 11 478 dofs
COARSE = ["shell.fvk=100", "mesh.size=0.6", "imperfection.0.mesh_size=0.16",
          "analysis.probe.mesh_size=0.06"] if SMALL else []
scene = load_scene(SCENE, COARSE)
dimple = scene["imperfection"][0]
KNOCKDOWN = imperfect_knockdown(scene.parameters().gamma, dimple["amplitude"], width=dimple["width"])["p"]
NEAR = [round(KNOCKDOWN * (1 - eps), 5) for eps in (0.05, 0.02)]   # 5 % and 2 % below p_k
RATIOS = NEAR if SMALL else [0.3, 0.4, 0.5, *NEAR]
print(f"knockdown of the dented shell (axisymmetric reference): p_k = {KNOCKDOWN:.5f} p_c")

# %% [markdown]
# ## 2. F(d) at each pressure
#
# Each pressure is one run; `results.json["probe"]` holds the path and its summary.

# %%
landscapes = []
for ratio in RATIOS:
    scene = load_scene(SCENE, [f"analysis.probe.pressure_ratio={ratio}", *COARSE])
    probe = run_scene(scene, OUT / f"p_{ratio:g}")["probe"]
    landscapes.append((ratio, probe))
    line = f"p0 = {ratio:g} p_c: F_max = {probe['force_max']:.5g} at d = {probe['displacement_at_max']:.4g}"
    if probe["stop"] == "force_zero":
        line += (f"; mountain pass at d* = {probe['displacement_at_zero']:.4g} with {probe['negative_at_zero']} "
                 f"negative direction(s), barrier {probe['barrier']:.5g} (trapezoid {probe['barrier_trapezoid']:.5g})")
    else:
        line += f"; ended: {probe['stop']}"
    print(line)

# %% [markdown]
# ## 3. Near the knockdown: the fold's normal form
#
# Just below the fold p_k the energy along the critical mode's amplitude a is a cubic,
# Π(a) = α(p_k − p)a − βa³/3 (the other directions are stiff): the stable state and the
# mountain pass are a = ∓a0, a0 = √(α(p_k − p)/β), and the force that holds a is
# F = Π′(a) up to the constant factor c = da/dd of the probe, largest at a = 0. So
#
# * F_max = cα(p_k − p) vanishes linearly, d* = 2a0/c as (p_k − p)^(1/2),
# * ΔE = Π(a0) − Π(−a0) = (4/3)α(p_k − p)a0 as (p_k − p)^(3/2), and
# * ΔE/(F_max d*) = 2/3, a number without parameters.
#
# The two pressures nearest p_k test all three: F_max and ΔE^(2/3), extrapolated linearly
# to zero, must vanish at p_k, and the ratio must be 2/3 (corrections O(p_k − p)).

# %%
(p1, a), (p2, b) = [(r, landscapes[RATIOS.index(r)][1]) for r in NEAR]
zero_f = p2 + b["force_max"] * (p2 - p1) / (a["force_max"] - b["force_max"])
e1, e2 = a["barrier"] ** (2 / 3), b["barrier"] ** (2 / 3)
zero_e = p2 + e2 * (p2 - p1) / (e1 - e2)
print(f"normal form: F_max vanishes at {zero_f:.5f} p_c and barrier^(2/3) at {zero_e:.5f} p_c; "
      f"the knockdown is {KNOCKDOWN:.5f} p_c")
for ratio, probe in ((p1, a), (p2, b)):
    invariant = probe["barrier"] / (probe["force_max"] * probe["displacement_at_zero"])
    print(f"normal form at {ratio:g} p_c: barrier/(F_max d*) = {invariant:.5f} (2/3 at the fold)")

# %% [markdown]
# ## 4. The landscape
#
# Left: the force against the probe's displacement; right: F_max and the barrier against the
# pressure.

# %%
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
for ratio, probe in landscapes:
    a.plot([p["displacement"] for p in probe["points"]], [p["force"] for p in probe["points"]], ".-",
           label=f"{ratio:g} p_c")
a.axhline(0.0, color="k", lw=0.5)
a.set_xlabel("probe displacement d")
a.set_ylabel("probe force F")
a.legend()
b.plot(RATIOS, [p["force_max"] for _, p in landscapes], "o-", label="F_max")
b.plot(RATIOS, [p.get("barrier", float("nan")) for _, p in landscapes], "s-", label="barrier ΔE")
b.set_xlabel("p0/p_c")
b.legend()
fig.tight_layout()
OUT.mkdir(parents=True, exist_ok=True)
fig.savefig(OUT / "landscape.png", dpi=120)
print(f"landscape: {OUT / 'landscape.png'}")
