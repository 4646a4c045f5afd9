"""Every demo runs, small, and what it prints is physically right."""
import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run_demo(name, tmp_path):
    env = dict(os.environ, FEM_SHELLS_DEMO_SMALL="1", FEM_SHELLS_DEMO_OUT=str(tmp_path))
    proc = subprocess.run([sys.executable, str(ROOT / "demos" / name)], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


#: the sections of the literate icosahedral demo, in order (its "## k. …" markdown headings)
NOTEBOOK_SECTIONS = ("The scene", "The rest metric", "The forms' energy", "The continuation", "Reading the result")


def _icosahedron_notebook():
    """demos/icosahedron.py converted to a notebook by jupytext (percent format -> ipynb -> back)."""
    import jupytext

    text = jupytext.writes(jupytext.read(ROOT / "demos" / "icosahedron.py"), fmt="ipynb")
    return jupytext.reads(text, fmt="ipynb")


def _run_notebook(tmp_path):
    """Run the icosahedral notebook's code cells in order in a fresh interpreter as Jupyter
    would (no __file__, in demos/), small; return what it printed."""
    code = "\n\n".join(c.source for c in _icosahedron_notebook().cells if c.cell_type == "code")
    script = tmp_path / "icosahedron_notebook.py"
    script.write_text(code)
    run = "import sys; exec(compile(open(sys.argv[1]).read(), sys.argv[1], 'exec'), {'__name__': '__main__'})"
    env = dict(os.environ, FEM_SHELLS_DEMO_SMALL="1", FEM_SHELLS_DEMO_OUT=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", run, str(script)], capture_output=True, text=True, env=env,
                          cwd=ROOT / "demos", timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_icosahedron_demo_is_a_notebook():
    """jupytext makes demos/icosahedron.py a notebook whose markdown sections come in the order
    scene, rest metric, energy, continuation, result, each followed by its code."""
    cells = _icosahedron_notebook().cells
    assert cells[0].cell_type == "markdown" and cells[0].source.startswith("# The icosahedral shell")
    headings = [(i, c.source.splitlines()[0]) for i, c in enumerate(cells)
                if c.cell_type == "markdown" and c.source.startswith("## ")]
    assert [h for _, h in headings] == [f"## {k}. {name}" for k, name in enumerate(NOTEBOOK_SECTIONS, 1)]
    for i, _ in headings:
        assert cells[i + 1].cell_type == "code" and cells[i + 1].source.strip()


def test_buckling_modes_demo(tmp_path):
    """The demo's levels agree with the mode-by-mode theory to 1% even on its small mesh."""
    out = _run_demo("buckling_modes.py", tmp_path)
    errors = [float(e) for e in re.findall(r"error ([+-][0-9.e+-]+)", out)]
    assert len(errors) == 3 and max(abs(e) for e in errors) < 0.01
    assert (tmp_path / "buckling_modes.png").stat().st_size > 10_000


def test_shape_spectroscopy_demo(tmp_path):
    """A sphere bumped by the icosahedron's l = 6 harmonic carries the icosahedron's W_6
    and no other l; an added cubic l = 4 bump brings the cube's W_4 and leaves W_6."""
    out = _run_demo("shape_spectroscopy.py", tmp_path)
    w6 = [float(v) for v in re.search(r"W_6: icosahedron (\S+), icosahedral bump (\S+), mixed (\S+)", out).groups()]
    w4 = [float(v) for v in re.search(r"W_4: cube (\S+), mixed (\S+)", out).groups()]
    assert w6[1] == pytest.approx(w6[0], abs=1e-6) and w6[2] == pytest.approx(w6[0], abs=1e-6)
    assert w4[1] == pytest.approx(w4[0], abs=1e-6)
    q = [float(v) for v in re.search(r"Q_l: (.*)", out).group(1).split()]
    assert q[5] > 1e-3 and max(q[:5] + q[6:]) < 1e-3 * q[5]  # Q_6 only


#: the solid each Platonic demo must end in, with its fingerprint l (the lowest even l at which
#: the solid has a harmonic: W_l of odd l vanishes identically)
PLATONIC_DEMOS = {"icosahedron": 6, "dodecahedron": 6, "cube": 4, "octahedron": 4, "tetrahedron": 4}

#: |W_l / W_l(solid) − 1| allowed. For a shape with the solid's point group, |W_l| at the
#: fingerprint l is fixed by symmetry alone: the invariant harmonics of that l span one
#: dimension (icosahedral l = 6, octahedral and tetrahedral l = 4), so W_l = ±W_l(solid) exactly
#: and the sign says which of two dual solids it is. What is left is the symmetry the coarse,
#: unstructured test mesh breaks, relative to the faceting amplitude; 10 % allows for that (the
#: measured ratios are in docs/results.md) and still separates a solid from its dual (ratio −1).
FINGERPRINT_TOLERANCE = 0.10

#: S / A_l allowed along a small loop: S = the amplitude of the l ≥ 2 modes the solid's point
#: group forbids, A_l the dominant allowed mode's (analyses/landau.py). A shape with the
#: solid's symmetry has S = 0 exactly; the unstructured mesh's asymmetry leaves
#: S/A ≈ 4e-3 on the icosahedral shell (docs/results.md, "The Landau picture"), and any mode
#: the symmetry forbids that grew to a tenth of the faceting would show.
SYMMETRY_BREAKING_TOLERANCE = 0.10


@pytest.fixture(scope="module")
def icosahedron_run(tmp_path_factory):
    """The small icosahedral demo run once as its notebook: (what it printed, its folder), for
    the fingerprint test and as the serial run the two-rank test compares with."""
    folder = tmp_path_factory.mktemp("icosahedron")
    return _run_notebook(folder), folder


@pytest.mark.parametrize("solid", sorted(PLATONIC_DEMOS))
def test_platonic_demo_fingerprint(solid, tmp_path, request):
    """The small defected shell ends in its solid: the sign and size of its lowest non-zero W_l
    are the ideal solid's (computed from geometry). W_l is a number only where Q_l exceeds ten
    times the undeformed mesh's own Q_l (spectroscopy's noise floor), so the shell is faceted.
    The icosahedral demo runs as its notebook (jupytext's conversion, code cells in order), whose
    steps also print the rest metric's deficits (π/3 each) and the energies at p = 0."""
    if solid == "icosahedron":
        out, tmp_path = request.getfixturevalue("icosahedron_run")
        deficits = [float(s) for s in re.search(r"angle deficits / \(π/3\): (.*)", out).group(1).split()]
        assert len(deficits) == 12 and max(abs(s - 1) for s in deficits) < 0.02
        us, ub = (float(v) for v in re.search(r"stretching U_s = (\S+), bending U_b = (\S+)", out).groups())
        assert us > 0 and ub > 0
    else:
        out = _run_demo(f"{solid}.py", tmp_path)
    m = re.search(r"fingerprint: W_(\d+) = (\S+), (\w+) (\S+)", out)
    assert m, out[-2000:]
    l, w, name, ideal = int(m.group(1)), float(m.group(2)), m.group(3), float(m.group(4))
    assert name == solid and l == PLATONIC_DEMOS[solid]
    if solid == "tetrahedron":
        # x -> -x maps the tetrahedron onto its dual and keeps every even-l a_lm: the sign of W_4
        # is no class mark (a sphere with four vertex bumps has the cube's sign, -0.1593, the
        # flat-faced solid +0.1593); the class mark is the odd l: Q_3 the largest harmonic
        q = json.loads((tmp_path / "summary.json").read_text())["final"]["Q"]
        assert max(range(1, len(q)), key=lambda k: q[k]) == 3
        w = abs(w) * ideal / abs(ideal)
    assert w / ideal == pytest.approx(1.0, abs=FINGERPRINT_TOLERANCE)
    landau = json.loads((tmp_path / "summary.json").read_text())["landau"]
    assert landau["dominant_l"] in landau["allowed_l"]
    a = landau["branch_maximum"]["amplitude"]
    assert max(landau["symmetry_breaking"]) < SYMMETRY_BREAKING_TOLERANCE * a     # the solid's symmetry kept
    for name in ("loop.png", "states.png", "landau.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def _assert_same_points(rows_a, rows_b):
    """Two runs' cycle.csv rows, point by point: p/p_c, V/V0 and the energy to the solvers' 1e-6
    relative tolerance, and the same negative counts."""
    for pa, pb in zip(rows_a, rows_b):
        for key in ("pressure_ratio", "volume_ratio", "total_energy"):
            assert float(pb[key]) == pytest.approx(float(pa[key]), rel=1e-6, abs=1e-9), key
        assert pb["negative"] == pa["negative"]


@pytest.mark.mpi
def test_icosahedron_demo_on_two_ranks_matches_serial(tmp_path, monkeypatch, icosahedron_run):
    """The small icosahedral loop on 2 ranks: the same points (p/p_c, V/V0, energy to the
    solvers' 1e-9 relative tolerance, the same negative counts), the same fingerprint and the
    same Landau numbers as serially (the notebook's run, the same cells as the script). (The
    renders are serial only.)"""
    from conftest import mpirun

    serial, ranks = icosahedron_run[1], tmp_path / "ranks"
    monkeypatch.setenv("FEM_SHELLS_DEMO_SMALL", "1")
    monkeypatch.setenv("FEM_SHELLS_DEMO_OUT", str(ranks))
    proc = mpirun([ROOT / "demos" / "icosahedron.py"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    a, b = (json.loads((d / "summary.json").read_text()) for d in (serial, ranks))
    assert a["points"] == b["points"] and len(a["jumps"]) == len(b["jumps"])
    rows_a, rows_b = (list(csv.DictReader((d / "cycle.csv").open())) for d in (serial, ranks))
    assert len(rows_a) == len(rows_b) == a["points"]
    _assert_same_points(rows_a, rows_b)
    assert b["fingerprint"]["W"] == pytest.approx(a["fingerprint"]["W"], rel=1e-6)
    assert b["landau"]["dominant_l"] == a["landau"]["dominant_l"]
    assert b["landau"]["branch_maximum"]["amplitude"] == pytest.approx(a["landau"]["branch_maximum"]["amplitude"], rel=1e-6)


@pytest.mark.mpi
def test_helfrich_loop_on_two_ranks_matches_serial(tmp_path, monkeypatch):
    """The small icosahedral loop with the paper's bending energy (`shell.bending_model =
    "helfrich"`, κ_E∫(H − H0)² dA on the current surface) on 2 ranks: the same points, energies
    and negative counts as serially."""
    from conftest import mpirun

    demo = [ROOT / "demos" / "icosahedron.py", "shell.bending_model=helfrich"]
    monkeypatch.setenv("FEM_SHELLS_DEMO_SMALL", "1")
    runs = {}
    for name in ("serial", "ranks"):
        monkeypatch.setenv("FEM_SHELLS_DEMO_OUT", str(tmp_path / name))
        proc = (subprocess.run([sys.executable, *map(str, demo)], capture_output=True, text=True, cwd=ROOT,
                               timeout=900) if name == "serial" else mpirun(demo))
        assert proc.returncode == 0, proc.stderr[-3000:]
        runs[name] = list(csv.DictReader((tmp_path / name / "cycle.csv").open()))
    assert len(runs["serial"]) == len(runs["ranks"]) > 3
    _assert_same_points(runs["serial"], runs["ranks"])


def test_imperfect_shell_demo_matches_its_reference_and_tends_to_the_bifurcation(tmp_path):
    """demos/imperfect_shell.py, small (γ = 10², mesh 0.6, three elements across β0, 10 278
    dofs): the FEM's knockdown at δ/h = 0.05 is a fold at the axisymmetric reference's (measured
    −1e-4; 1e-3 asserted), and at δ = 0 the fold lies between it and the perfect sphere's exact
    bifurcation p*, within 2 % of p* (measured −0.84 %: the refined zone, graded about one axis,
    is the mesh's own imperfection, and l = 2 is an asymmetric bifurcation whose knockdown grows
    as the imperfection's square root)."""
    out = _run_demo("imperfect_shell.py", tmp_path)
    found = re.findall(r"delta/h = ([0-9.]+): FEM (\w+) at ([0-9.]+) p_c, reference (\w+)[^\n]* at ([0-9.]+) p_c", out)
    rows = {float(a): (kind, float(fem), ref_kind, float(ref)) for a, kind, fem, ref_kind, ref in found}
    assert sorted(rows) == [0.0, 0.05], out
    kind, fem, ref_kind, ref = rows[0.05]
    assert kind == ref_kind == "fold" and fem == pytest.approx(ref, rel=1e-3)
    kind, fem0, ref_kind, p_star = rows[0.0]
    assert ref_kind == "bifurcation" and fem < fem0 < p_star and fem0 == pytest.approx(p_star, rel=0.02)
    assert (tmp_path / "knockdown.png").exists() and (tmp_path / "buckled_dimple.png").stat().st_size > 10_000


def test_stability_landscape_demo_vanishes_at_the_knockdown_as_a_fold(tmp_path):
    """demos/stability_landscape.py, small (γ = 10², 11 478 dofs, 5 % and 2 % below the dented
    shell's knockdown p_k from the axisymmetric reference): at both pressures F(d) comes back to
    0 at an equilibrium with exactly one negative direction (the mountain pass), and the
    landscape is the fold's normal form Π(a) = α(p_k − p)a − βa³/3 (the demo derives it):
    F_max and ΔE^(2/3), extrapolated linearly, vanish at p_k (measured 1.0e-3 and 1.4e-3 below
    it: the extrapolation's O(p_k − p) curvature and the mesh; 3e-3 asserted), and
    ΔE/(F_max d*) = 2/3 (measured 2e-4 and 7e-4 off, corrections O(p_k − p) = 2–5 %: 2e-3
    asserted)."""
    out = _run_demo("stability_landscape.py", tmp_path)
    knockdown = float(re.search(r"p_k = ([0-9.]+) p_c", out).group(1))
    passes = re.findall(r"mountain pass at d\* = [0-9.e+-]+ with (\d+) negative direction", out)
    assert passes == ["1", "1"], out
    zero_f, zero_e = (float(v) for v in re.search(
        r"F_max vanishes at ([0-9.]+) p_c and barrier\^\(2/3\) at ([0-9.]+) p_c", out).groups())
    assert zero_f == pytest.approx(knockdown, rel=3e-3) and zero_e == pytest.approx(knockdown, rel=3e-3)
    invariants = [float(v) for v in re.findall(r"barrier/\(F_max d\*\) = ([0-9.]+)", out)]
    assert len(invariants) == 2 and invariants == pytest.approx([2 / 3, 2 / 3], rel=2e-3)
    assert (tmp_path / "landscape.png").exists()
