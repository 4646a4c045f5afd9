"""A run that fails says where and why (exit 3), keeps its results; its files never mix.

Coarse membrane scenes keep this fast; the failing stage is forced by replacing the
analysis with one that fails as the real one would.
"""
import json
import os

import numpy as np
import pytest

from fem_shells import compat
from petsc4py import PETSc

from fem_shells import io
from fem_shells.cli import main

MEMBRANE = """
[shell]
young = 1.0
bending_model = "none"
[mesh]
size = 0.4
[analysis.equilibrium]
pressure = -0.05
steps = 1
"""


def _scene(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _Levels(levels):
    """A linear_buckling result holding just ``levels`` (no modes, a base state with no
    negative eigenvalue, one eigensolve, no shift probe)."""
    from fem_shells.analyses.buckling import BucklingResult

    return BucklingResult(levels, [], 0.0, solve={"negative_count": 0, "negative_count_from": "test",
                                                  "eigensolves": 1, "shift_probe": None,
                                                  "max_backward_error": 0.0})


def _level(l, fraction=1.0, group=0, mult=None):
    return {"pressure": 1.0 + l, "l": l, "l_fraction": fraction, "multiplicity": mult or 2 * l + 1, "group": group}


FAILURES = {
    "refused base state": lambda *a, **k: (_ for _ in ()).throw(
        ValueError("linear_buckling: the state is not an equilibrium")),
    "PETSc error": lambda *a, **k: (_ for _ in ()).throw(PETSc.Error(76)),
    "singular matrix": lambda *a, **k: (_ for _ in ()).throw(
        __import__("fem_shells.solvers.errors", fromlist=["SolverError"]).SolverError(
            "singular matrix: MUMPS found 3 null pivot(s) (INFOG(28)...)")),
    "too few eigenpairs": lambda model, nmodes, **k: _Levels([_level(2)] * (nmodes - 1)),
}


@pytest.mark.parametrize("kind", FAILURES)
def test_a_failing_stage_exits_3_and_keeps_the_earlier_stages(tmp_path, monkeypatch, capsys, kind):
    import fem_shells.analyses.buckling as buckling

    monkeypatch.setattr(buckling, "linear_buckling", FAILURES[kind])
    out = tmp_path / "out"
    text = MEMBRANE + "[analysis.buckling]\nmodes = 4\n"
    assert main(["run", str(_scene(tmp_path, text)), "-o", str(out)]) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err and "buckling" in err
    results = json.loads((out / "results.json").read_text())
    assert results["failure"]["stage"] == "buckling" and results["failure"]["reason"]
    assert set(results["failure"]) >= {"stage", "reason", "step", "load", "history"}
    assert "equilibrium" in results and results["computed"][-1] == "equilibrium"
    assert (out / "shape.xdmf").exists() and (out / "shape.h5").exists()
    log = (out / "log.txt").read_text()
    assert "failed" in log and "Traceback" in log   # the traceback is for developers, in log.txt only


def test_unresolved_modes_are_warned_about(tmp_path, monkeypatch):
    """l-fractions 0.44–0.86 and a 2-fold and 8-fold 'multiplet' (the default shell at
    mesh.size 0.2, modes = 10): warned in results.json and the log."""
    import fem_shells.analyses.buckling as buckling

    levels = [_level(9, 0.44, 0, 2)] * 2 + [_level(9, 0.86, 1, 8)] * 8
    monkeypatch.setattr(buckling, "linear_buckling", lambda *a, **k: _Levels(levels))
    out = tmp_path / "out"
    assert main(["run", str(_scene(tmp_path, MEMBRANE + "[analysis.buckling]\nmodes = 10\n")), "-o", str(out)]) == 0
    warnings = json.loads((out / "results.json").read_text())["warnings"]
    assert any("l-fraction" in w and "0.44" in w for w in warnings)
    assert any("2l+1" in w and "(l = 9: 2)" in w for w in warnings)
    assert "l-fraction" in (out / "log.txt").read_text()


def test_default_shell_buckling_mesh_is_warned_about():
    """γ = 1e4 (the default shell), mesh.size 0.2: λ_c = 2π γ^(-1/4) R = 0.63, 3.1 elements
    per wavelength: warned; mesh.size = "auto" picks λ_c/6 and is not warned about."""
    import math

    from fem_shells.scene import load_scene

    scene = load_scene(None, ["analysis.buckling.modes=10"])
    (text,) = scene.resolution_warnings()
    assert "3.1 elements per critical wavelength" in text
    auto = load_scene(None, ["analysis.buckling.modes=10", "mesh.size=auto"])
    assert auto.mesh_size == pytest.approx(2 * math.pi * 1e4 ** -0.25 / 6, rel=1e-12)
    assert auto.resolution_warnings() == []
    soft = load_scene(None, ["mesh.size=auto", "shell.fvk=10.0"])   # λ_c/6 > R/5: R/5
    assert soft.mesh_size == pytest.approx(0.2)
    cores = load_scene(None, ['defects.layout="icosahedral"', "defects.core=0.1", "mesh.core_size=0.08"])
    assert any("elements across a defect core" in w for w in cores.resolution_warnings())


def test_rerun_into_a_previous_output_leaves_none_of_its_files(tmp_path):
    out = tmp_path / "out"
    scene = _scene(tmp_path, MEMBRANE)
    assert main(["run", str(scene), "-o", str(out)]) == 0
    for stale in ("modes.xdmf", "modes.h5", "path.csv"):
        (out / stale).write_text("from an earlier run")
    assert main(["run", str(scene), "-o", str(out), "--set", "output.xdmf=false"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["log.txt", "results.json", "scene.toml"]


def test_a_foreign_folder_is_refused_untouched(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert main(["run", str(_scene(tmp_path, MEMBRANE)), "-o", str(out)]) == 2
    assert "not a previous fem-shells output" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_xdmf_pair_is_never_mixed(tmp_path, monkeypatch):
    """A crash while the new pair moves in leaves no .xdmf (never an old .xdmf over a new .h5)."""
    from mpi4py import MPI

    from fem_shells.mesh import sphere_mesh
    import dolfinx.fem

    mesh = sphere_mesh(1.0, 0.5, 2, comm=MPI.COMM_SELF)
    V = compat.lagrange_space(mesh, 2, 3)
    u = dolfinx.fem.Function(V, name="displacement")
    path = tmp_path / "shape.xdmf"
    io.write_xdmf(path, mesh, [u], MPI.COMM_SELF)
    old = path.read_text()
    real_replace = os.replace

    def crash_on_xdmf(src, dst):
        if str(dst).endswith(".xdmf"):
            raise OSError("disk full")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crash_on_xdmf)
    u.x.array[:] = 1.0
    with pytest.raises(OSError):
        io.write_xdmf(path, mesh, [u], MPI.COMM_SELF)
    assert not path.exists() or path.read_text() != old
    monkeypatch.setattr(os, "replace", real_replace)
    io.write_xdmf(path, mesh, [u], MPI.COMM_SELF)   # the next write succeeds and cleans up
    assert path.exists() and path.with_suffix(".h5").exists()


def test_corrupt_mesh_cache_is_rebuilt(tmp_path, monkeypatch):
    from fem_shells import mesh as meshmod

    monkeypatch.setenv("FEM_SHELLS_MESH_CACHE", str(tmp_path))
    spec = meshmod.SphereMeshSpec(1.0, 0.5, 2)
    nodes, cells = meshmod.sphere_arrays(spec)
    (path,) = tmp_path.glob("sphere-*.npz")
    path.write_bytes(path.read_bytes()[:200])            # truncated: not a zip any more
    again, cells2 = meshmod.sphere_arrays(spec)
    assert np.array_equal(again, nodes) and np.array_equal(cells2, cells)
    with np.load(path) as data:                           # rebuilt on disk, with its hash
        assert str(data["sha256"]) == meshmod.content_hash(nodes, cells)
        stored = dict(data)
    stored["nodes"] = stored["nodes"] * 1.5              # valid file, wrong content
    np.savez(path, **stored)
    again, _ = meshmod.sphere_arrays(spec)
    assert np.array_equal(again, nodes)


@pytest.mark.mpi
def test_rank0_write_error_reaches_every_rank():
    from conftest import ROOT, mpirun

    proc = mpirun([ROOT / "tests" / "scripts" / "io_rank0_failure.py"], timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = sorted(line for line in proc.stdout.splitlines() if line.startswith("rank"))
    assert len(lines) == 2 and all("OSError" in line and "Permission denied" in line for line in lines), lines


@pytest.mark.parametrize("ranks", [1, 2])
def test_series_appended_step_by_step_reads_back_exactly(ranks):
    """io.append_series_step on 1 and 2 ranks: 4 committed steps, step k = k·x to round-off
    at every node (P2 interpolates it exactly), one .h5 left beside the .xdmf, no temporaries."""
    from conftest import ROOT, mpirun

    proc = mpirun([ROOT / "tests" / "scripts" / "series_mpi_case.py"], n=ranks, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(next(l for l in proc.stdout.splitlines() if l.startswith("RESULT "))[7:])
    assert result["steps"] == 4 and result["error"] < 1e-12, result
    assert result["files"] == ["path-00003.h5", "path.xdmf"], result


def test_slepc_options_reach_the_eigensolver(tmp_path, capfd):
    """`-- -eps_monitor` is accepted and the buckling EPS monitors; a misspelt -eps_ option
    is refused before any work (exit 2)."""
    text = "[shell]\nyoung = 1000.0\nfvk = 1000.0\n[mesh]\nsize = 0.4\n[analysis.buckling]\nmodes = 3\n"
    scene = _scene(tmp_path, text)
    assert main(["run", str(scene), "-o", str(tmp_path / "a"), "--set", "output.xdmf=false",
                 "--", "-eps_monitor"]) == 0
    assert "EPS nconv=" in capfd.readouterr().out
    assert main(["run", str(scene), "-o", str(tmp_path / "b"), "--", "-eps_tipe", "krylovschur"]) == 2
    assert "-eps_tipe" in capfd.readouterr().err
    assert not (tmp_path / "b").exists()


def test_one_source_of_truth_for_the_derived_numbers():
    """scene.derived() is ShellParameters' (dolfinx-free, imported without dolfinx), and both
    accept the same ν range."""
    import subprocess
    import sys

    from fem_shells.physics.parameters import POISSON_RANGE, ShellParameters
    from fem_shells.scene import SceneError, load_scene

    proc = subprocess.run([sys.executable, "-c", "import sys, fem_shells.scene; "
                           "assert 'dolfinx' not in sys.modules and 'petsc4py' not in sys.modules"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    scene = load_scene(None, ["shell.young=250.0", "shell.radius=2.0", "shell.bending=0.5", "shell.poisson=0.3"])
    par = ShellParameters(radius=2.0, young=250.0, bending=0.5, poisson=0.3)
    derived = scene.derived()
    assert derived["p_c_classical"] == par.critical_pressure == 4 * (0.5 * 250.0) ** 0.5 / 4.0
    assert derived["fvk"] == par.gamma and derived["thickness"] == par.thickness
    assert derived["l_c"] == par.critical_l
    assert par.critical_l * (par.critical_l + 1) == pytest.approx(par.gamma ** 0.5, rel=1e-12)
    for nu in (POISSON_RANGE[1], 0.7, POISSON_RANGE[0]):
        with pytest.raises(ValueError):
            ShellParameters(poisson=nu)
        with pytest.raises(SceneError):
            load_scene(None, [f"shell.poisson={nu}"])
    for nu in (0.49, -0.99):
        assert ShellParameters(poisson=nu).poisson == load_scene(None, [f"shell.poisson={nu}"])["shell"]["poisson"]


@pytest.mark.slow
def test_default_shell_modes_10_is_warned_about(tmp_path):
    """The issue's reproduction, for real: the default shell (γ = 1e4, mesh.size 0.2) with
    [analysis.buckling] modes = 10 gives poorly resolved l ≈ 9 modes, and says so."""
    out = tmp_path / "out"
    scene = _scene(tmp_path, "[analysis.buckling]\nmodes = 10\n[output]\nxdmf = false\n")
    assert main(["run", str(scene), "-o", str(out)]) == 0
    warnings = json.loads((out / "results.json").read_text())["warnings"]
    assert any("elements per critical wavelength" in w for w in warnings)
    assert any("l-fraction" in w or "2l+1" in w for w in warnings), warnings


def test_defect_pair_minimal_distance_is_two_cores(tmp_path):
    """The nearest two defects the scene allows are 2a apart (their cores, caps of geodesic
    radius a in which the rest metric's sources are spread, touch): at 2a(1 + 1e-9) the
    scene resolves, with the core 2e-6 larger it is refused naming defects.core (exit 2 from the CLI)."""
    import sys
    from pathlib import Path

    from fem_shells.physics.defects import min_geodesic_distance
    from fem_shells.scene import SceneError, load_scene

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from robustness import _pair_scene

    a = 0.1
    path = _scene(tmp_path, _pair_scene(a))
    scene = load_scene(path)
    assert min_geodesic_distance(scene.disclinations()) == pytest.approx(2 * a, rel=1e-8)
    closer = _pair_scene(a).replace(f"core = {a:g}", f"core = {a * (1 + 2e-6):.12g}")
    with pytest.raises(SceneError, match="defects.core"):
        load_scene(_scene(tmp_path, closer, "closer.toml"))
    assert main(["run", str(tmp_path / "closer.toml"), "-o", str(tmp_path / "out")]) == 2


def test_defect_pair_at_the_minimal_distance_runs(tmp_path):
    """Two of twelve +1 defects 2a apart (the cores touch) run to the end (exit 0): their cores
    cannot be measured alone (no annulus between them: measured_deficit null, with a warning,
    and the total null); every other core measures π/3 to 1 % on this coarse mesh.  Before the
    fix the deficit measurement raised a ValueError with a traceback.  log.txt has a line
    per ramp step and per cutback."""
    import math
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from robustness import _pair_scene

    path = _scene(tmp_path, _pair_scene(0.1))
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--set", "mesh.size=0.4",
                 "--set", "mesh.core_size=0.1", "--set", "defects.ramp_steps=4"]) == 0
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    measured = [s["measured_deficit"] for s in results["defects"]["sites"]]
    assert measured[:2] == [None, None] and results["defects"]["total_deficit"] is None
    assert all(m == pytest.approx(math.pi / 3, rel=0.01) for m in measured[2:]), measured
    assert any("defects [0, 1] are closer than" in w for w in results["warnings"])
    assert results["equilibrium"]["pressure"] == 0.0
    # the ramp logs every step as it lands (a long ramp is not silent in log.txt)
    ramp = results["defects"]["ramp"]
    logged = [line for line in (tmp_path / "out" / "log.txt").read_text().splitlines() if "rest metric: step" in line]
    assert len([line for line in logged if "failed" not in line]) == len(ramp["steps"])
    assert len([line for line in logged if "failed" in line]) == ramp["cutbacks"]
