# # Shape spectroscopy: reading symmetry off a shell
#
# The paper reads the symmetry of a buckled shell from rotational
# invariants of the spherical-harmonic coefficients a_lm of its radius
# r(Ω): the power Q_l and the cubic invariant W_l. This demo shows the
# instrument at work on shapes whose answer is known:
#
# 1. the ideal Platonic solids (reference values computed from geometry);
# 2. a sphere mesh bumped by the l = 6 harmonic of the icosahedron, which
#    must carry the icosahedron's W_6 (the l = 6 icosahedral invariant is
#    unique up to scale) and nothing at other l;
# 3. the same sphere with an added l = 4 bump of the cube, which brings in
#    the cube's W_4 while W_6 keeps its icosahedral value.
#
# Run: `.venv/bin/python demos/shape_spectroscopy.py` (`--small` or
# `FEM_SHELLS_DEMO_SMALL=1`: a coarser mesh, for the tests).

# +
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fem_shells.shapes import platonic, spectroscopy  # noqa: E402

small = "--small" in sys.argv or os.environ.get("FEM_SHELLS_DEMO_SMALL") == "1"
# -

# ## 1. The ideal solids
# `solid_spectrum` integrates the polyhedron's radial function r(Ω) face
# by face (the `surface` estimator); W_l is `None` where Q_l vanishes by
# symmetry (it is 0/0 there).

# +
solids = ("icosahedron", "dodecahedron", "cube", "octahedron", "tetrahedron")
reference = {name: platonic.solid_spectrum(name, lmax=10) for name in solids}


def show(w):
    return "   undef." if w is None else f"{w:+9.5f}"


print(f"{'shape':<28}" + "".join(f"{'W_' + str(l):>10}" for l in (4, 6, 8, 10)))
for name in solids:
    print(f"{name:<28}" + "".join(f" {show(reference[name]['W'][l])}" for l in (4, 6, 8, 10)))
# -

# ## 2. A sphere with an icosahedral bump
# The l = 6 coefficients of the icosahedron define a real function
# f6(Ω) = Σ_m a_6m Y_6m(Ω). A P2 sphere mesh (an icosphere) displaced
# radially by ε f6 / max|f6| has a_lm = ε a_6m (up to the mesh's own
# asphericity), so its W_6 is the icosahedron's and its other Q_l vanish.

# +
x, cells = platonic.icosphere(3 if small else 5, p2=True)
directions = x / np.linalg.norm(x, axis=1)[:, None]
theta, phi = np.arccos(directions[:, 2]), np.arctan2(directions[:, 1], directions[:, 0])


def harmonic_bump(name, l):
    """f_l(Ω) = Σ_m a_lm Y_lm(Ω) of a solid's surface, scaled to max |f_l| = 1 at the nodes."""
    a = platonic.solid_alm(name, "surface", l)[l]
    f = sum(a[l + m] * spectroscopy.sph_harm_cs(l, m, theta, phi) for m in range(-l, l + 1)).real
    return f / np.abs(f).max()


eps = 0.02
f6 = harmonic_bump("icosahedron", 6)
bumped = spectroscopy.spectrum_of_mesh(x, cells, eps * f6[:, None] * x, lmax=10)
print(f"\nsphere + {eps} x icosahedral l=6 bump")
print(f"{'':<28}" + "".join(f" {show(bumped['W'][l])}" for l in (4, 6, 8, 10)))
print("Q_l:", " ".join(f"{q:.2e}" for q in bumped["Q"][1:]))
# -

# ## 3. Adding a cubic l = 4 bump
# W_l is a property of each l alone: the l = 4 bump brings the cube's W_4,
# W_6 stays icosahedral. (A shell mid-way between symmetries, like the
# paper's snap-through states, shows such mixed fingerprints.)

# +
f4 = harmonic_bump("cube", 4)
mixed = spectroscopy.spectrum_of_mesh(x, cells, (eps * f6 + eps * f4)[:, None] * x, lmax=10)
print("\nsphere + icosahedral l=6 + cubic l=4 bumps")
print(f"{'':<28}" + "".join(f" {show(mixed['W'][l])}" for l in (4, 6, 8, 10)))
print(f"\nW_6: icosahedron {reference['icosahedron']['W'][6]:+.6f}, icosahedral bump {bumped['W'][6]:+.6f}, "
      f"mixed {mixed['W'][6]:+.6f}")
print(f"W_4: cube {reference['cube']['W'][4]:+.6f}, mixed {mixed['W'][4]:+.6f}")
# -
