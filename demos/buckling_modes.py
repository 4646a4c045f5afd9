# # Buckling modes of a stress-free spherical shell
#
# This demo computes the linear buckling levels of a perfect sphere under
# a follower pressure, classifies each mode by the spherical harmonic
# content of its normal displacement, compares the critical pressures with
# the mode-by-mode theory of `fem_shells.physics.theory` and renders one mode of
# each of the first levels, coloured by its normal displacement.
#
# Run it serially (`.venv/bin/python demos/buckling_modes.py`); `--small`
# (or `FEM_SHELLS_DEMO_SMALL=1`) uses a coarse mesh for the tests; the
# picture and a text summary go to `docs/` or `$FEM_SHELLS_DEMO_OUT`.

# +
import os
import sys
import time
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fem_shells.physics import theory  # noqa: E402
from fem_shells.analyses.buckling import linear_buckling  # noqa: E402
from fem_shells.mesh import sphere_mesh  # noqa: E402
from fem_shells.physics.shell import ShellModel, ShellParameters  # noqa: E402

small = "--small" in sys.argv or os.environ.get("FEM_SHELLS_DEMO_SMALL") == "1"
# -

# ## Parameters
# Föppl–von Kármán number γ = Y R²/κ = 1000 (h/R ≈ 0.1), ν = 1/3, R = 1,
# rest curvature = the sphere's (stress free at p = 0).

gamma = 1e3
size = 0.3 if small else 0.15
params = ShellParameters.from_gamma(gamma)
pc = params.critical_pressure
levels_th = theory.buckling_levels(params.young, params.poisson, params.bending, 1.0, nlevels=3)
nmodes = sum(m for _, _, m in levels_th)

# ## Model and linear buckling
# The rest state is the equilibrium at p = 0, so no Newton solve is needed.

t0 = time.perf_counter()
mesh = sphere_mesh(1.0, size, 2, comm=MPI.COMM_WORLD)
model = ShellModel(mesh, params)
result = linear_buckling(model, nmodes)
wall = time.perf_counter() - t0

lines = []
for p, l, mult, frac in result.multiplets():
    p_l = theory.buckling_pressure_l(l, params.young, params.poisson, params.bending, 1.0)
    lines.append(f"l = {l:2d}  x{mult:2d}  p/p_c = {p / pc:.5f}  theory {p_l / pc:.5f}  "
                 f"error {p / p_l - 1:+.2e}  l-fraction {frac:.4f}")
summary = (f"h/R = {size}, {result.dofs} dofs, wall {wall:.1f} s "
           f"(eigen-solve {result.timings['eigensolve']:.1f} s)")
if MPI.COMM_WORLD.rank == 0:
    print(summary)
    print("\n".join(lines))

# ## Rendering
# One mode per level, rendered off screen with pyvista
# (`fem_shells.io.plots.render_modes`): the reference sphere displaced by
# 0.15 R × mode / max|mode|, coloured by the normal displacement u·N.

# +
from fem_shells.io.plots import render_modes  # noqa: E402

shown = {}
for m, u in zip(result.levels, result.mode_functions):
    shown.setdefault(m["l"], (m, u))
panels = [(f"l = {l} (x{m['multiplicity']}), p_l/p_c = {m['pressure'] / pc:.4f}", u)
          for l, (m, u) in sorted(shown.items(), key=lambda kv: kv[1][0]["pressure"])]
if MPI.COMM_WORLD.size == 1:
    out = Path(os.environ.get("FEM_SHELLS_DEMO_OUT", ROOT / "docs")) / "buckling_modes.png"
    render_modes(panels, out, title=f"stress-free sphere, gamma = {gamma:g}; colour: u.N")
    out.with_suffix(".txt").write_text(summary + "\n" + "\n".join(lines) + "\n")
    print("wrote", out)
# -
