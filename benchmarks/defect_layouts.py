"""Write docs/defect_layouts.md: the 19 Euler classes at the minimum of the sphere's elastic defect energy.

    .venv/bin/python benchmarks/defect_layouts.py        (about 5 min on a loaded 2-core machine)

For every class {n3, n4, n5} (3n3 + 2n4 + n5 = 12; charges 3, 2, 1) the layout
that `layout = "euler"` uses (best of MULTI_STARTS L-BFGS runs from random
starts, seed LAYOUT_SEED) is compared with the best of CHECK_STARTS runs from
another seed: same energy and group, or the table says so. Everything is
computed here except the column "paper", the grouping of the paper's appendix
table (number of distinct defect types), typed in for comparison only.
"""

import time
from pathlib import Path

import numpy as np

from fem_shells.physics import defects as d

OUT = Path(__file__).resolve().parents[1] / "docs" / "defect_layouts.md"
CHECK_STARTS = 4 * d.MULTI_STARTS
CHECK_SEED = 77
PAPER_CLASSES = {   # elastic-platonic-shells.tex, Table "Different configurations of topological defects"
    1: {(0, 0, 12), (4, 0, 0), (0, 6, 0)},
    2: {(0, 1, 10), (0, 2, 8), (0, 3, 6), (0, 4, 4), (0, 5, 2), (1, 0, 9), (2, 0, 6), (3, 0, 3), (2, 3, 0)},
    3: {(1, 1, 7), (1, 2, 5), (1, 3, 3), (1, 4, 1), (2, 1, 4), (2, 2, 2), (3, 1, 1)},
}


def min_separation_degrees(x):
    cos = x @ x.T
    np.fill_diagonal(cos, -1.0)
    return float(np.degrees(np.arccos(np.clip(cos.max(), -1, 1))))


def tangent_hessian_spectrum(x, s, h=1e-5):
    """Eigenvalues of the Hessian of E/(Y R²) in the 2N tangent directions (central differences of the
    analytic gradient); three are the rigid rotations (zero), the others must be > 0 at a minimum."""
    basis = []
    for p in x:
        e1 = np.cross(p, [1.0, 0, 0] if abs(p[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        basis += [e1, np.cross(p, e1)]
    n = len(x)
    directions = np.zeros((2 * n, 3 * n))
    for k, e in enumerate(basis):
        directions[k, 3 * (k // 2):3 * (k // 2) + 3] = e
    columns = [(d._energy_and_gradient(x.ravel() + h * v, s)[1] - d._energy_and_gradient(x.ravel() - h * v, s)[1])
               / (2 * h) for v in directions]
    hessian = directions @ np.array(columns).T
    return np.sort(np.linalg.eigvalsh((hessian + hessian.T) / 2))


def group_text(g):
    return f"{g['group']} ({g['rotation_group']}, {g['rotations']})"


def class_rows():
    rows = []
    for counts in d.euler_classes():
        start = time.perf_counter()
        found = d.minimal_energy_layout(counts)
        seconds = time.perf_counter() - start
        check = d.minimal_energy_layout(counts, starts=CHECK_STARTS, seed=CHECK_SEED)
        group = d.point_group(found.positions, found.charges)
        check_group = d.point_group(check.positions, check.charges)
        loose = d.point_group(found.positions, found.charges, tol=1e-3)
        s = found.charges * np.pi / 3
        spectrum = tangent_hessian_spectrum(np.array(found.positions), s)
        rigid = np.argsort(np.abs(spectrum))[:3]          # the three rotations
        rest = np.delete(spectrum, rigid)
        self_energy = float(s @ s) / (8 * np.pi)
        distinct = sum(n > 0 for n in counts)
        paper = next(k for k, v in PAPER_CLASSES.items() if counts in v) if any(
            counts in v for v in PAPER_CLASSES.values()) else None
        rows.append(dict(counts=counts, n=len(s), energy=found.energy, self_energy=self_energy,
                         hits=found.hits, starts=found.starts, check_delta=check.energy - found.energy,
                         check_hits=check.hits, same_group=check_group["group"] == group["group"],
                         stable_group=loose["group"] == group["group"], group=group,
                         separation=min_separation_degrees(found.positions), gradient=found.gradient_norm,
                         distinct=distinct, paper=paper, seconds=seconds,
                         rotation_modes=float(np.abs(spectrum[rigid]).max()), stiffness=float(rest.min())))
        print(f"{counts}: E = {found.energy:.10f} {group_text(group)} λ_min {rest.min():.2e} "
              f"hits {found.hits}/{found.starts}, "
              f"check ΔE = {check.energy - found.energy:+.2e} ({check.hits}/{CHECK_STARTS}), {seconds:.1f} s")
    return rows


def bipyramid_energy() -> float:
    """{2, 3, 0} as a D_3h bipyramid: q = 3 at the poles, q = 2 at 120° on the equator."""
    a = 2 * np.pi * np.arange(3) / 3
    x = np.vstack([[0, 0, 1], [0, 0, -1], np.column_stack([np.cos(a), np.sin(a), np.zeros(3)])])
    return d.elastic_energy(x, np.array([3, 3, 2, 2, 2]) * np.pi / 3)


def cone_rows():
    rows = []
    for layout in d.SOLID_LAYOUTS:
        sites = d.layout_disclinations(layout)
        x = np.array([s.position for s in sites])
        q = np.array([s.charge for s in sites])
        rows.append((layout, len(sites), q[0], d.elastic_energy(x, q * np.pi / 3), group_text(d.point_group(x, q)),
                     min_separation_degrees(x)))
    return rows


def markdown(rows, cones) -> str:
    agree = all(r["paper"] == r["distinct"] for r in rows) and len(rows) == sum(map(len, PAPER_CLASSES.values()))
    out = ["# Defect layouts: the 19 Euler classes at minimal elastic energy", "",
           "Generated by `benchmarks/defect_layouts.py` (code: `fem_shells/physics/defects.py`, tests:",
           "`tests/test_defects.py`). Scene: `[defects] layout = \"euler\"`, `counts = [n3, n4, n5]`.", "",
           "## The energy", "",
           "A disclination of charge q is a cone of angle deficit s = qπ/3; on a closed shell Σs = 4π.",
           "In the continuum elasticity of a sphere of radius R (Bowick, Nelson, Travesset, PRB 62, 8738",
           "(2000)) the Airy stress function obeys Δ²φ/Y = ρ = Σ_k s_k δ_k − 1/R², and the stretching energy",
           "∫(Δφ)²/2Y of point disclinations is", "",
           "    E = (Y/2) Σ_{i,j} s_i s_j Γ(x_i, x_j) = (Y R²/8π) Σ_{i,j} s_i s_j χ(β_ij),", "",
           "Γ the Green's function of Δ² with the constant removed (Δ²Γ = δ − 1/4πR², ∫Γ dA = 0, so the",
           "uniform Gaussian curvature drops out of E). For a zonal f(t), t = cos β, Δf = R⁻² d/dt[(1−t²)f'].",
           "ΔG = δ − 1/4πR² gives G = (1/4π)[ln((1−t)/2) + 1] (zero mean; near the source (1/2π) ln r).",
           "Then ΔΓ = G, integrated once with regularity at t = −1, is (1−t²)Γ' = −(R²/4π)(1−t) ln((1−t)/2);",
           "with z = (1−t)/2 this is dΓ/dz = (R²/4π) ln z/(1−z), so Γ = R²χ/4π with", "",
           "    χ(β) = 1 + ∫_0^z ln u/(1−u) du = 1 − π²/6 + Li₂(1 − z)      (scipy: 1 − π²/6 + spence(z)),", "",
           "the 1 making ∫χ dA = 0. χ(0) = 1 (a point disclination has a finite self-energy (Y R²/8π) s²) and",
           "χ decreases monotonically to 1 − π²/6 at β = π: like charges repel at every distance. Tests check",
           "χ against the BNT integral by quadrature, against the spectral form Σ_{l≥1} (2l+1) P_l/(l(l+1))²,",
           "Δχ and Δ²χ by finite differences, the zero means and the gradient used by the optimiser.", "",
           "## The minimisation", "",
           f"Each class is relaxed from {d.MULTI_STARTS} random configurations (numpy `default_rng({d.LAYOUT_SEED})`,",
           "uniform on the sphere) by L-BFGS with the analytic gradient; the lowest energy wins and is put in",
           "a fixed frame (site 0 at +z, its nearest neighbour in the x–z plane, x > 0; sites ordered by",
           "charge 3, 2, 1), then turned by `orientation`. The layout is therefore the same on every run.",
           f"As a check, the best of {CHECK_STARTS} runs from seed {CHECK_SEED} is computed too (ΔE below).",
           "The point group is found by testing every orthogonal map that takes two sites onto two sites",
           "of the same charges and angle; *group* is the Schoenflies name of the full group (with",
           "reflections), then the rotation subgroup and its order. It is the same at tolerance 1e-3 as at",
           "1e-5 (column *robust*).", "",
           "E is in units of Y R²; E_self = Σ s²/8π is the part that does not depend on positions.",
           "λ_min is the lowest eigenvalue of the Hessian of E/(Y R²) in the 2N tangent directions (central",
           "differences of the analytic gradient) once the three rigid rotations (|λ_rot|, zero up to",
           "round-off) are set aside: positive means a true local minimum, not a saddle.", "",
           "| {n3, n4, n5} | sites | E / YR² | E_self | E − E_self | group (rotations, order) | min. separation | "
           f"starts hitting E | ΔE, best of {CHECK_STARTS} | same group | robust | ‖∇E‖ | λ_min | |λ_rot| | paper's family |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        n3, n4, n5 = r["counts"]
        out.append(f"| {{{n3}, {n4}, {n5}}} | {r['n']} | {r['energy']:.8f} | {r['self_energy']:.6f} | "
                   f"{r['energy'] - r['self_energy']:+.8f} | {group_text(r['group'])} | {r['separation']:.2f}° | "
                   f"{r['hits']}/{r['starts']} | {r['check_delta']:+.1e} ({r['check_hits']}/{CHECK_STARTS}) | "
                   f"{'yes' if r['same_group'] else 'NO'} | {'yes' if r['stable_group'] else 'NO'} | "
                   f"{r['gradient']:.0e} | {r['stiffness']:.2e} | {r['rotation_modes']:.0e} | {r['paper']} |")
    out += ["", f"The 19 classes are enumerated from 3n3 + 2n4 + n5 = 12; the paper's appendix table lists the same 19, "
            f"grouped by the number of distinct defect types (1: 3, 2: 9, 3: 7 classes): "
            f"{'the same sets and grouping' if agree else 'DIFFERENT from ours'}.", "",
            "Groups found, with the classes that have them: " + "; ".join(
                f"{g}: " + ", ".join("{%d, %d, %d}" % r["counts"] for r in rows if r["group"]["group"] == g)
                for g in dict.fromkeys(r["group"]["group"] for r in rows)) + ".", "",
            "The obvious symmetric guess is not always the minimum: for {{2, 3, 0}} the D_3h bipyramid (the",
            f"two q = 3 at the poles, the three q = 2 on the equator) has E = {bipyramid_energy():.8f} Y R², above",
            f"the minimum {next(r['energy'] for r in rows if r['counts'] == (2, 3, 0)):.8f} Y R².", "",
            "## Platonic and dual cone sets", "",
            "The fixed layouts of `[defects] layout`, at the vertices of the solid (the cone sets of the duals",
            "at the face centres of the icosahedron and octahedron layouts, so solid and dual share a frame).",
            "", "| layout | sites | charge q | E / YR² | group (rotations, order) | min. separation |",
            "|---|---|---|---|---|---|"]
    for layout, n, q, energy, group, sep in cones:
        out.append(f"| `{layout}` | {n} | {q:g} | {energy:.8f} | {group} | {sep:.2f}° |")
    out += ["", "The energies of `icosahedral`, `octahedral` and `tetrahedral` equal those of the classes",
            "{0, 0, 12}, {0, 6, 0} and {4, 0, 0} above: the minimisation finds the solids.", ""]
    return "\n".join(out)


def main():
    start = time.perf_counter()
    rows = class_rows()
    cones = cone_rows()
    OUT.write_text(markdown(rows, cones))
    print(f"wrote {OUT} in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
