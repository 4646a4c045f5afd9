"""`fem-shells run`: files written, only the requested effects built, failures reported.

Each run uses a coarse P2 sphere so that the file stays fast; the physics
numbers behind these runs are asserted in the shell and buckling tests.
"""
import json
import math

import pytest

from fem_shells import compat
from fem_shells.cli import main
from fem_shells.run import build_model as _original_build_model
from fem_shells.scene import load_scene

from conftest import MEMBRANE


def _scene(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    return path


def test_membrane_run_builds_no_bending_no_eigensolver(tmp_path, monkeypatch):
    import fem_shells.run as pipeline
    import fem_shells.solvers.eigen as eigen
    import fem_shells.stages as stages

    def forbidden(*args, **kwargs):
        raise AssertionError("called although the scene did not ask for it")

    class NoSLEPc:  # any eigensolver the run creates fails the test
        def __getattr__(self, name):
            raise AssertionError(f"SLEPc.{name} used although the scene did not ask for buckling")

    built = []

    def recording_build_model(*args, **kwargs):
        built.append(_original_build_model(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(pipeline, "build_model", recording_build_model)
    monkeypatch.setattr(eigen, "SLEPc", NoSLEPc())
    monkeypatch.setattr(stages, "_spectroscopy", forbidden)
    out = tmp_path / "out"
    assert main(["run", str(_scene(tmp_path, MEMBRANE)), "-o", str(out)]) == 0
    model = built[0]
    assert "HHJ" not in str(model.space.ufl_element()) and model.sigma is None
    assert set(model.energy) == {"stretching", "pressure_work"}
    assert not any("bending" in key for key in model.compiled)
    results = json.loads((out / "results.json").read_text())
    assert results["computed"] == ["mesh", "energy.stretching", "energy.pressure_work", "equilibrium"]
    assert "buckling" not in results and "spectroscopy" not in results
    assert results["equilibrium"]["energy"]["bending"] == 0.0
    assert results["equilibrium"]["volume_ratio"] > 1.0  # p < 0 inflates
    for key in ("fvk", "thickness", "p_c_classical"):
        assert key in results["parameters"]
    assert set(results["timings"]) >= {"setup", "equilibrium"}
    assert load_scene(out / "scene.toml").data == load_scene(_scene(tmp_path, MEMBRANE)).data
    assert (out / "log.txt").read_text().strip()
    assert (out / "shape.xdmf").exists() and (out / "shape.h5").exists()
    index = out / "shape.bp" / "md.idx"   # VTX (ADIOS2 BP4) where dolfinx has it
    assert index.exists() == compat.HAS_VTX and (not index.exists() or index.read_bytes().startswith(b"ADIOS-BP"))
    assert not list(out.glob(".*")), "temporary files left behind"


def test_koiter_run_builds_bending(tmp_path):
    out = tmp_path / "out"
    text = MEMBRANE.replace('bending_model = "none"', 'bending = 1e-3')
    assert main(["run", str(_scene(tmp_path, text)), "-o", str(out), "--set", "output.xdmf=false"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert "energy.bending" in results["computed"]
    assert not (out / "shape.xdmf").exists()


def test_solver_failure_exits_3_and_keeps_results(tmp_path, capsys):
    out = tmp_path / "out"
    text = MEMBRANE + "[solver]\nmax_iterations = 1\n"
    assert main(["run", str(_scene(tmp_path, text)), "-o", str(out)]) == 3
    err = capsys.readouterr().err
    assert "step" in err and "residual" in err
    results = json.loads((out / "results.json").read_text())
    assert results["computed"][0] == "mesh" and "equilibrium" not in results
    failure = results["failure"]
    assert failure["stage"] == "equilibrium" and failure["step"] >= 0 and failure["history"]
    assert failure["last_converged"]["pressure"] == 0.0  # nothing converged: the rest state is kept
    assert (out / "shape.xdmf").exists()


def test_spectroscopy_of_the_final_state(tmp_path):
    """A uniformly inflated membrane stays round: its spectrum is that of the mesh itself,
    so every W_l (l > 0) is undefined, and the CLI reads the same spectrum back from disk."""
    out = tmp_path / "out"
    text = MEMBRANE + "[analysis.spectroscopy]\nlmax = 6\n"
    assert main(["run", str(_scene(tmp_path, text)), "-o", str(out)]) == 0
    spectrum = json.loads((out / "results.json").read_text())["spectroscopy"]
    assert spectrum["l"] == list(range(7)) and spectrum["Q"][0] == 1.0
    assert max(spectrum["Q"][1:]) < 1e-4
    assert all(w is None for w in spectrum["W"][1:])
    import numpy as np
    from fem_shells.shapes.spectroscopy import _read_shape, shape_spectrum_from_file

    again = shape_spectrum_from_file(out, lmax=6)
    assert again["Q"] == pytest.approx(spectrum["Q"], rel=1e-9, abs=1e-15)
    x, _, u = _read_shape(out / "shape.xdmf", -1)  # the file carries the inflated shape:
    ratio = json.loads((out / "results.json").read_text())["equilibrium"]["volume_ratio"]
    # x + u = λ x + t (a uniform stretch, translated by the rigid-mode pins), λ³ = V/V0
    A = np.zeros((3 * len(x), 4))
    A[:, 0] = x.ravel()
    A[:, 1:] = np.tile(np.eye(3), (len(x), 1))
    fit, *_ = np.linalg.lstsq(A, (x + u).ravel(), rcond=None)
    # (the coarse test mesh, h = 0.35 R, is not uniform to better than ~1e-4 R)
    assert np.abs(A @ fit - (x + u).ravel()).max() < 5e-4
    assert fit[0] == pytest.approx(ratio ** (1 / 3), rel=1e-4)


def test_buckling_run_writes_levels_and_modes(tmp_path):
    """[analysis.buckling] at the rest state of a γ = 10³ sphere: the lowest level is the
    l = 5 multiplet (11 modes) at the pressure of the mode-by-mode theory, and the modes
    go to modes.xdmf."""
    from fem_shells.physics import theory

    text = """
[shell]
young = 1000.0
fvk = 1000.0
[mesh]
size = 0.3
[analysis.buckling]
modes = 11
"""
    out = tmp_path / "out"
    assert main(["run", str(_scene(tmp_path, text)), "-o", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    modes = results["buckling"]["modes"]
    assert [m["l"] for m in modes] == [5] * 11 and all(m["multiplicity"] == 11 for m in modes)
    p5 = theory.buckling_pressure_l(5, 1000.0, 1 / 3, 1.0, 1.0)
    assert [m["pressure"] for m in modes] == pytest.approx([p5] * 11, rel=0.01)
    assert modes == sorted(modes, key=lambda m: m["pressure"])
    assert (out / "modes.xdmf").exists()
    assert results["computed"][-1] == "buckling" and "equilibrium" not in results


@pytest.mark.parametrize("base_ratio, shift_ratio", [(0.0, 0.91), (0.3, 0.935)])
def test_buckling_run_takes_the_shift_it_is_given(tmp_path, base_ratio, shift_ratio):
    """analysis.buckling.shift_ratio puts the shift between the l = 5 multiplet and the next
    level, about the rest state and about the uniform state at 0.3 p_c: by the theory about
    those states (theory.buckling_levels) l = 5 lies at 0.889 and 0.908 p_c, the next level 6 %
    higher, and this mesh puts the levels 0.7 % above the theory's. With 7 modes asked, the
    inertia of the shift's one factorisation counts the 11 levels below it, the one solve asks
    and finds them all, and nothing is refactored (no edge count)."""
    text = f"""
[shell]
young = 1000.0
fvk = 1000.0
[mesh]
size = 0.3
[analysis.equilibrium]
pressure_ratio = {base_ratio}
steps = 2
[analysis.buckling]
modes = 7
shift_ratio = {shift_ratio}
"""
    out = tmp_path / "out"
    assert main(["run", str(_scene(tmp_path, text)), "-o", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    pc = 4 * math.sqrt(1000.0 * 1.0)       # 4 sqrt(κY)/R², κ = Y R²/γ = 1
    assert results["buckling"]["base_pressure"] == pytest.approx(base_ratio * pc, rel=1e-12)
    only, = results["buckling"]["eigensolves"]
    assert only["shift"] == pytest.approx((shift_ratio - base_ratio) * pc, rel=1e-12) and only["mode"] == "lean"
    assert only["levels_below_shift"] == only["found_below_shift"] == only["nev"] == 11
    assert "edge" not in only
    assert [m["l"] for m in results["buckling"]["modes"]] == [5] * 11


@pytest.mark.mpi
@pytest.mark.parametrize("text", [
    MEMBRANE + "[analysis.spectroscopy]\nlmax = 4\n",
    "[shell]\nyoung = 1000.0\nfvk = 1000.0\n[mesh]\nsize = 0.3\n[analysis.equilibrium]\n"
    "pressure_ratio = 0.5\nsteps = 2\n[analysis.buckling]\nmodes = 11\n[analysis.spectroscopy]\nlmax = 8\n",
], ids=["membrane", "koiter-buckling"])
def test_run_on_two_ranks_matches_serial(text, tmp_path):
    """`mpirun -n 2 fem-shells run` writes the serial equilibrium, buckling levels and spectrum."""
    from conftest import mpirun

    scene = _scene(tmp_path, text)
    assert main(["run", str(scene), "-o", str(tmp_path / "serial")]) == 0
    proc = mpirun(["-m", "fem_shells.cli", "run", str(scene), "-o", str(tmp_path / "parallel")])
    assert proc.returncode == 0, proc.stderr[-3000:]
    serial, parallel = (json.loads((tmp_path / d / "results.json").read_text()) for d in ("serial", "parallel"))
    for key in ("pressure", "volume", "volume_ratio"):
        assert parallel["equilibrium"][key] == pytest.approx(serial["equilibrium"][key], rel=1e-10)
    for key in ("stretching", "bending", "total"):
        assert parallel["equilibrium"]["energy"][key] == pytest.approx(serial["equilibrium"]["energy"][key],
                                                                       rel=1e-10, abs=1e-14)
    assert parallel["spectroscopy"]["Q"] == pytest.approx(serial["spectroscopy"]["Q"], rel=1e-6, abs=1e-12)
    assert parallel["mesh"] == serial["mesh"]
    if "buckling" in serial:
        assert [m["l"] for m in parallel["buckling"]["modes"]] == [m["l"] for m in serial["buckling"]["modes"]]
        assert [m["pressure"] for m in parallel["buckling"]["modes"]] == pytest.approx(
            [m["pressure"] for m in serial["buckling"]["modes"]], rel=1e-8)


def test_petsc_options_pass_through_and_bad_ones_are_refused(tmp_path, capsys):
    """Options after `--` reach the solver (PETSc's own LU gives MUMPS's answer);
    a misspelt one is refused before any work, exit 2, nothing written."""
    scene = _scene(tmp_path, MEMBRANE)
    assert main(["run", str(scene), "-o", str(tmp_path / "mumps")]) == 0
    assert main(["run", str(scene), "-o", str(tmp_path / "petsc"), "--",
                 "-pc_factor_mat_solver_type", "petsc"]) == 0
    a, b = (json.loads((tmp_path / d / "results.json").read_text())["equilibrium"] for d in ("mumps", "petsc"))
    assert b["volume"] == pytest.approx(a["volume"], rel=1e-10)
    # one unpreconditioned GMRES iteration cannot solve the Newton systems: the solver saw it
    assert main(["run", str(scene), "-o", str(tmp_path / "gmres"), "--", "-ksp_type", "gmres",
                 "-pc_type", "none", "-ksp_max_it", "1"]) == 3
    assert main(["run", str(scene), "-o", str(tmp_path / "bad"), "--", "-ksp_type", "nonsense"]) == 2
    assert "-ksp_type nonsense" in capsys.readouterr().err
    assert main(["run", str(scene), "-o", str(tmp_path / "bad"), "--", "-ksp_tipe", "gmres",
                 "-mat_mumps_icntl_14", "40"]) == 2
    err = capsys.readouterr().err
    assert "-ksp_tipe" in err and "mumps" not in err  # the misspelt name, and only it
    assert not (tmp_path / "bad").exists()


def test_mesh_degree_sets_geometry_and_displacement_degree(tmp_path):
    """degree = 1: flat triangles and P1 displacement, so a membrane has 3 dofs per vertex,
    and a closed triangulated sphere has V = F/2 + 2 vertices (Euler)."""
    out = tmp_path / "out"
    assert main(["run", str(_scene(tmp_path, MEMBRANE)), "-o", str(out), "--set", "mesh.degree=1",
                 "--set", "output.xdmf=false"]) == 0
    mesh = json.loads((out / "results.json").read_text())["mesh"]
    assert mesh["dofs"] == 3 * (mesh["cells"] // 2 + 2)


def test_volume_controlled_run_buckles_at_the_pressure_controlled_levels(tmp_path):
    """Equilibrium at V/V0 = 0.99 by volume control, then buckling on volume-preserving
    modes: the multiplier is the pressure that gives that volume, and the l ≥ 2 levels
    are those of the pressure-controlled run at that pressure."""
    base = "[shell]\nyoung = 1000.0\nfvk = 1000.0\n[mesh]\nsize = 0.3\n[analysis.buckling]\nmodes = 11\n"
    vol = base + '[load]\ncontrol = "volume"\n[analysis.equilibrium]\nvolume_ratio = 0.99\nsteps = 2\n'
    assert main(["run", str(_scene(tmp_path, vol)), "-o", str(tmp_path / "v"), "--set", "output.xdmf=false"]) == 0
    v = json.loads((tmp_path / "v" / "results.json").read_text())
    p = v["equilibrium"]["pressure"]
    assert v["equilibrium"]["volume_ratio"] == pytest.approx(0.99, rel=1e-10)
    pres = base + f"[analysis.equilibrium]\npressure = {p!r}\nsteps = 2\n"
    assert main(["run", str(_scene(tmp_path, pres)), "-o", str(tmp_path / "p"), "--set", "output.xdmf=false"]) == 0
    q = json.loads((tmp_path / "p" / "results.json").read_text())
    assert q["equilibrium"]["volume_ratio"] == pytest.approx(0.99, rel=1e-8)
    assert [m["l"] for m in v["buckling"]["modes"]] == [m["l"] for m in q["buckling"]["modes"]]
    assert [m["pressure"] for m in v["buckling"]["modes"]] == pytest.approx(
        [m["pressure"] for m in q["buckling"]["modes"]], rel=1e-6)


def test_buckling_run_path_onset(tmp_path):
    """onset = "path" in a run: results.json["buckling"] keeps "modes" and adds the onset,
    its iterations and the base state's negative count; the onset (l = 2) lies above the
    linearised one and at the exact bifurcation p* of the uniform branch, 0.2% (this coarse
    mesh, h = 0.4 at γ = 10², has its linearised levels about uniform states up to p = 0.94 p*
    within 8.5e-4 of theory's; the onset once walked onto the buckled branch, 4.5% low, before
    an overshoot past the first crossing of the split l = 2 multiplet was made a bracket)."""
    from fem_shells.physics import theory

    text = "[shell]\nyoung = 100.0\nfvk = 100.0\n[mesh]\nsize = 0.4\n[analysis.buckling]\nmodes = 5\nonset = \"path\"\n"
    out = tmp_path / "out"
    assert main(["run", str(_scene(tmp_path, text)), "-o", str(out)]) == 0
    b = json.loads((out / "results.json").read_text())["buckling"]
    (p_star, l, _), = theory.uniform_bifurcation_levels(100.0, 1 / 3, 1.0, nlevels=1)
    assert b["onset"] == "path" and b["negative_count"] == 0 and b["base_pressure"] == 0.0
    onset, linearised = b["modes"][0]["pressure"], b["iterations"][0]["critical_pressure"]
    assert b["modes"][0]["l"] == l and linearised < onset < p_star and abs(onset / p_star - 1) < 0.015, (onset, p_star)
    assert abs(b["iterations"][-1]["critical_pressure"] - b["iterations"][-1]["pressure"]) <= 1e-4 * onset
    assert set(b["modes"][0]) >= {"pressure", "l", "l_fraction", "multiplicity"}


def test_buckling_onset_name_is_checked(tmp_path, capsys):
    text = "[shell]\nyoung = 100.0\nfvk = 100.0\n[analysis.buckling]\nonset = \"nonlinear\"\n"
    assert main(["check", str(_scene(tmp_path, text))]) == 2
    assert "analysis.buckling.onset" in capsys.readouterr().err


def test_buckling_after_a_path_is_about_the_equilibrium(tmp_path):
    """A scene with an equilibrium, a path and buckling: the path moves the shell on, the
    buckling stage linearises about the equilibrium (docs/architecture.md), not about the
    path's end, and the stages after it see the path's end again (its spectrum is the one the
    path recorded at its last point)."""
    text = """
[shell]
young = 1000.0
fvk = 1000.0
[mesh]
size = 0.5
[output]
xdmf = false
[analysis.equilibrium]
pressure_ratio = 0.2
steps = 1
[analysis.path]
ds = 0.1
ds_max = 0.1
max_steps = 3
[analysis.buckling]
modes = 1
[analysis.spectroscopy]
lmax = 6
"""
    out = tmp_path / "out"
    assert main(["run", str(_scene(tmp_path, text)), "-o", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["computed"][-4:] == ["equilibrium", "path", "buckling", "spectroscopy"]
    p_eq, end = results["equilibrium"]["pressure"], results["path"]["points"][-1]
    assert end["pressure"] > 1.2 * p_eq                      # the path went on
    assert results["buckling"]["base_pressure"] == pytest.approx(p_eq, rel=1e-12)
    assert results["spectroscopy"]["Q"] == pytest.approx([end[f"Q{l}"] for l in range(7)], rel=1e-9, abs=1e-15)
