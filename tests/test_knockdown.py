"""The knockdown of a dimpled sphere and the probe's stiffness, against independent references.

* ``[analysis.knockdown]`` (the FEM's first critical point under pressure control) against
  ``physics.axisymmetric.imperfect_knockdown``: the same energy on states of revolution, C¹
  Hermite elements in θ, its fold located to round-off and converged to 4e-6 p_c
  (docs/axisymmetric.md); no FEM code.
* that reference against the shallow-shell boundary-value problem
  (``physics.shallow_dimple``, Hutchinson's equations, no code shared): they agree where the
  shallow theory applies, to O(γ^{-1/2}).
* ``[analysis.probe]``'s initial stiffness against the exact linear compliance of the
  prestressed sphere under the same self-equilibrated probe load
  (``theory.point_probe_compliance``, a Legendre series of this energy's second variation).
"""
import json
import math

import pytest

from fem_shells.physics.axisymmetric import imperfect_knockdown
from fem_shells.physics.shallow_dimple import knockdown as shallow_knockdown

DIMPLED = """
[shell]
fvk = {gamma}
young = 1e4
[mesh]
size = {size}
[[imperfection]]
kind = "dimple"
amplitude = {amplitude}
width = {width}
mesh_size = {zone}
[analysis.knockdown]
[output]
xdmf = false
"""


def _dimpled(amplitude, width, gamma=1e3, size=0.4, across=4):
    """The dimpled scene with ``across`` elements across β0 = λ γ^(-1/4) in the dimple's zone
    (γ = 10³, mesh 0.4, β0/4: 21k dofs, 31 s alone; γ = 10², mesh 0.6, β0/3: 10k dofs, 17 s)."""
    return DIMPLED.format(gamma=gamma, size=size, amplitude=amplitude, width=width,
                          zone=width * gamma ** -0.25 / across)


def _run(tmp_path, text, name="out"):
    from fem_shells.run import run_scene     # dolfinx: imported by the tests that run the FEM
    from fem_shells.scene import load_scene
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return run_scene(load_scene(path), tmp_path / name)


def test_fem_knockdown_of_a_dimpled_sphere_is_the_axisymmetric_fold(tmp_path):
    """γ = 10³, λ = 1.5, δ/h = 1, mesh 0.4 with the dimple's zone at β0/4: the FEM's first critical
    point is a fold at the reference's p_max/p_c (measured +7.8e-5 here; +1.4e-5 at mesh 0.3 and
    β0/6, at most 1.3e-4 there over λ = 1, 1.5, 2 and δ/h = 0.2 … 2: docs/imperfections.md,
    "Knockdown curves"); its mode is the dimple's, so no earlier non-axisymmetric bifurcation."""
    res = _run(tmp_path, _dimpled(1.0, 1.5))["knockdown"]
    ref = imperfect_knockdown(1e3, 1.0, width=1.5)
    assert res["found"] and res["type"] == "fold" and ref["kind"] == "fold"
    assert res["ratio"] == pytest.approx(ref["p"], rel=5e-4)
    assert res["volume_ratio"] == pytest.approx(ref["volume_ratio"], abs=2e-4)


@pytest.mark.slow
@pytest.mark.parametrize("width", [1.0, 2.0])
@pytest.mark.parametrize("amplitude", [0.2, 0.5, 2.0])
def test_fem_knockdown_curve_follows_the_axisymmetric_reference(tmp_path, width, amplitude):
    """Two more widths, three amplitudes: the same fold to 5e-4 (measured ≤ 1.3e-4:
    docs/imperfections.md, benchmarks/fem_knockdown.py)."""
    res = _run(tmp_path, _dimpled(amplitude, width))["knockdown"]
    ref = imperfect_knockdown(1e3, amplitude, width=width)
    assert res["type"] == ref["kind"] == "fold"
    assert res["ratio"] == pytest.approx(ref["p"], rel=5e-4)


def test_complete_sphere_reference_meets_the_shallow_shell_theory():
    """At γ = 10⁵ (R/h = 97) the complete sphere's knockdown and the shallow shell's agree to 1 %
    (measured 0.01–0.9 %) for λ = 1, 1.5 and δ/h = 0.2, 1; their difference is the shallow
    theory's O(γ^{-1/2}): from γ = 10⁴ to 10⁵ it falls by √10 (measured 3.0 and 3.1) within 20 %."""
    for width in (1.0, 1.5):
        for amplitude in (0.2, 1.0):
            shallow = shallow_knockdown(amplitude, lam=width, nu=1 / 3).knockdown
            diff = {g: imperfect_knockdown(g, amplitude, width=width)["p"] / shallow - 1 for g in (1e4, 1e5)}
            assert abs(diff[1e5]) < 0.01, (width, amplitude, diff)
            if amplitude == 1.0:
                assert diff[1e4] / diff[1e5] == pytest.approx(math.sqrt(10), rel=0.2), (width, diff)


PROBE = """
[shell]
fvk = 1000
young = 1e4
[mesh]
size = 0.25
[analysis.probe]
pressure_ratio = {ratio}
direction = [0.0, 0.0, -1.0]
max_steps = 1
[output]
xdmf = false
"""


@pytest.mark.parametrize("ratio", [0.0, 0.5])
def test_probe_initial_stiffness_is_the_prestressed_spheres(tmp_path, ratio):
    """dF/dd at the unprobed state, from the path's first tangent, against 1/compliance of
    theory.point_probe_compliance at p0 = ratio·p_c: measured 6e-5 (p = 0) and 5e-4 (0.5 p_c) with
    the probe node's elements ℓ/16 (the error falls as their size², as the pinched sphere's);
    the issue asks 1 %, 2e-3 is asserted.  At p = 0 this is Reissner's 8√(κY)/R to the closed
    sphere's O(γ^{-1/2} ln γ)."""
    from fem_shells.physics import theory
    res = _run(tmp_path, PROBE.format(ratio=ratio))["probe"]
    Y, kappa = 1e4, 10.0
    pc = 4 * math.sqrt(kappa * Y)
    exact = 1 / theory.point_probe_compliance(Y, 1 / 3, kappa, 1.0, ratio * pc)
    assert res["stiffness"] == pytest.approx(exact, rel=2e-3) and res["stop"] == "max_steps"


PERFECT_PROBE = """
[shell]
fvk = 100
young = 1e4
[mesh]
size = 0.6
[analysis.probe]
pressure_ratio = 0.5
direction = [0.0, 0.0, -1.0]
mesh_size = 0.06
[output]
xdmf = false
"""


@pytest.fixture(scope="module")
def perfect_probe(tmp_path_factory):
    """The perfect sphere probed at 0.5 p_c (γ = 10², mesh 0.6): (scene file, output folder)."""
    from fem_shells.cli import main
    folder = tmp_path_factory.mktemp("perfect_probe")
    scene = folder / "probe.toml"
    scene.write_text(PERFECT_PROBE)
    assert main(["run", str(scene), "-o", str(folder / "out")]) == 0
    return scene, folder / "out"


def test_probe_of_the_perfect_sphere_lets_go_as_its_dent_slides_off(perfect_probe):
    """On the perfect sphere (γ = 10², 0.5 p_c) the probed path turns back in d before F comes
    back to 0: every rotation of the probed dent is an equilibrium of the unprobed sphere, so
    as F falls the probe's hold on the dent's position goes and the mode that takes over moves
    it sideways, azimuthal order m = 1 about the probe's axis (measured: 99 % of the normal
    displacement's azimuthal power within 3ℓ; the dented shell, whose dent fixes its position,
    reaches F = 0 instead: tests/test_demos.py)."""
    res = json.loads((perfect_probe[1] / "results.json").read_text())["probe"]
    assert res["stop"] == "displacement_fold" and res["displacement_fold"]["force"] > 0
    assert res["displacement_fold"]["m"] == 1 and res["displacement_fold"]["m_fraction"] > 0.9


def test_probe_killed_and_resumed_traces_the_same_landscape(perfect_probe, tmp_path):
    """kill -9 after the third probe point, then ``fem-shells run --resume``: the landscape of the
    uninterrupted run, point for point, and the same end (the perfect sphere's displacement fold)."""
    import csv
    import os
    import signal
    import subprocess
    import sys
    import time

    from fem_shells.cli import main
    scene, whole = perfect_probe
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "fem_shells.cli", "run", str(scene), "-o", str(out)],
                            env=dict(os.environ, PYTHONPATH=os.getcwd()), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)

    def rows(folder):
        with open(folder / "probe.csv") as f:
            return list(csv.DictReader(f))
    deadline = time.time() + 300
    while time.time() < deadline and not ((out / "probe.csv").exists() and len(rows(out)) >= 3):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 3 <= len(rows(out)) < len(rows(whole)), "the run finished before it could be killed"
    assert main(["run", "--resume", str(out)]) == 0
    resumed, reference = rows(out), rows(whole)
    assert [r["step"] for r in resumed] == [r["step"] for r in reference]
    for key in ("displacement", "force", "barrier"):
        assert [float(r[key]) for r in resumed] == pytest.approx([float(r[key]) for r in reference], rel=1e-9,
                                                                 abs=1e-12)
    a, b = (json.loads((f / "results.json").read_text())["probe"] for f in (out, whole))
    assert a["stop"] == b["stop"] and a["force_max"] == pytest.approx(b["force_max"], rel=1e-9)


@pytest.mark.mpi
def test_knockdown_and_probe_on_two_ranks(tmp_path):
    """A knockdown run (γ = 10², δ/h = 1, λ = 1.5 on mesh 0.6: serially −5e-5 from the reference)
    and the probe's first tangent under mpirun -n 2: the fold at the reference's p_max to 1e-3,
    the stiffness at the exact compliance's to 2e-3."""
    from conftest import mpirun
    from fem_shells.physics import theory
    for name, text in (("knockdown", _dimpled(1.0, 1.5, gamma=1e2, size=0.6, across=3)),
                       ("probe", PROBE.format(ratio=0.5))):
        scene = tmp_path / f"{name}.toml"
        scene.write_text(text)
        proc = mpirun(["-m", "fem_shells.cli", "run", str(scene), "-o", str(tmp_path / name)])
        assert proc.returncode == 0, proc.stderr[-3000:]
    results = {n: json.loads((tmp_path / n / "results.json").read_text()) for n in ("knockdown", "probe")}
    assert results["knockdown"]["knockdown"]["ratio"] == pytest.approx(
        imperfect_knockdown(1e2, 1.0, width=1.5)["p"], rel=1e-3)
    exact = 1 / theory.point_probe_compliance(1e4, 1 / 3, 10.0, 1.0, 0.5 * 4 * math.sqrt(1e5))
    assert results["probe"]["probe"]["stiffness"] == pytest.approx(exact, rel=2e-3)
