"""`fem-shells run` of defected scenes: the rest-metric stage, results["defects"], failures, MPI.

A tetrahedral shell (4 × q = 3, cores a = 0.3, γ = 10³, flat rest curvature)
on a coarse P2 mesh: what is asserted is fixed by geometry (deficits qπ/3,
total 4π, the ramp reaching t = 1, cones pointing outward for the outward
seed) or by the serial run (MPI).
"""
import json
import math
import subprocess
import sys

import pytest

from fem_shells.cli import main

TETRAHEDRAL = """
[shell]
young = 1.0
fvk = 1000.0
rest_curvature = "flat"
[defects]
layout = "tetrahedral"
core = 0.3
ramp_steps = 4
[mesh]
size = 0.35
[output]
xdmf = false
[analysis.equilibrium]
pressure = 0.0
steps = 1
"""


def _run(tmp_path, text, name="out", extra=()):
    scene = tmp_path / f"{name}.toml"
    scene.write_text(text)
    code = main(["run", str(scene), "-o", str(tmp_path / name), *extra])
    return code, tmp_path / name


@pytest.mark.parametrize("bending", ["koiter", "helfrich"])
def test_defected_run_reports_sites_ramp_and_branch(tmp_path, bending):
    """Both bending energies: the ramp reaches t = 1 and the four cones point outward (with
    Helfrich's multiplier s in P1 instead of P2 this ramp stalled at t = 0.014)."""
    code, out = _run(tmp_path, TETRAHEDRAL, extra=("--set", f"shell.bending_model={bending}"))
    assert code == 0
    results = json.loads((out / "results.json").read_text())
    assert results["computed"][-2:] == ["rest_metric", "equilibrium"]
    d = results["defects"]
    assert len(d["sites"]) == 4
    for site in d["sites"]:
        assert set(site) == {"position", "charge", "deficit", "measured_deficit"}
        assert site["charge"] == pytest.approx(3.0) and site["deficit"] == pytest.approx(math.pi)
        assert site["measured_deficit"] == pytest.approx(math.pi, rel=0.01)
    assert d["total_deficit"] == pytest.approx(4 * math.pi, rel=0.01)
    assert d["ramp"]["steps"][-1]["parameter"] == pytest.approx(1.0)
    assert all(s["newton_iterations"] > 0 for s in d["ramp"]["steps"])
    # four π cones on a flat-curvature shell at γ = 10³: strongly faceted, the vertices out
    assert d["branch"]["side"] == "outward" and d["branch"]["radial_excess"] > 0.1
    assert results["equilibrium"]["energy"]["total"] > 0


def test_ramp_failure_exits_3_and_names_the_stage(tmp_path, capsys):
    code, out = _run(tmp_path, TETRAHEDRAL + "[solver]\nmax_iterations = 1\n")
    assert code == 3
    assert "parameter step" in capsys.readouterr().err
    results = json.loads((out / "results.json").read_text())
    assert results["failure"]["stage"] == "rest_metric"
    assert results["failure"]["last_converged"] == {"parameter": 0.0}
    assert len(results["defects"]["sites"]) == 4 and "equilibrium" not in results


def test_check_prints_the_sites(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text(TETRAHEDRAL)
    assert main(["check", str(scene)]) == 0
    text = capsys.readouterr().out
    assert "# defects: 4 sites, total deficit = 12.5663706 (4π = 12.5663706)" in text
    assert text.count("# site ") == 4 and "charge = 3, deficit = 3.14159" in text


def test_rest_metric_and_shell_energy_on_two_ranks_match_serial():
    """ω (both methods), its measured deficits and a shell energy with it: 2 ranks = serial to 1e-10."""
    from conftest import ROOT, mpirun

    script = ROOT / "tests" / "scripts" / "defects_mpi_case.py"
    serial = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    parallel = mpirun([script], n=2)
    assert serial.returncode == 0 and parallel.returncode == 0, (serial.stderr[-2000:], parallel.stderr[-2000:])
    a, b = (json.loads(next(l for l in p.stdout.splitlines() if l.startswith("RESULT "))[7:])
            for p in (serial, parallel))
    for method in ("fem", "closed_form"):
        assert b[method]["measured_deficits"] == pytest.approx(a[method]["measured_deficits"], rel=1e-10)
        for key in ("dirichlet", "mean_square"):
            assert b[method][key] == pytest.approx(a[method][key], rel=1e-10), (method, key, b["dof0_shared"])
    for key in ("stretching", "total"):
        assert b["shell"]["energy"][key] == pytest.approx(a["shell"]["energy"][key], rel=1e-10)
    assert b["shell"]["volume"] == pytest.approx(a["shell"]["volume"], rel=1e-12)
    assert b["shell"]["indicator"] == pytest.approx(a["shell"]["indicator"], rel=1e-12)


# the whole run (ramp and equilibrium) on 2 ranks: minutes on a shared machine, out of CI
@pytest.mark.slow
@pytest.mark.mpi
def test_defected_run_on_two_ranks_matches_serial(tmp_path):
    from conftest import mpirun

    scene = tmp_path / "s.toml"
    scene.write_text(TETRAHEDRAL)
    assert main(["run", str(scene), "-o", str(tmp_path / "serial")]) == 0
    proc = mpirun(["-m", "fem_shells.cli", "run", str(scene), "-o", str(tmp_path / "parallel")])
    assert proc.returncode == 0, proc.stderr[-3000:]
    serial, parallel = (json.loads((tmp_path / d / "results.json").read_text()) for d in ("serial", "parallel"))
    for a, b in zip(serial["defects"]["sites"], parallel["defects"]["sites"]):
        assert b["measured_deficit"] == pytest.approx(a["measured_deficit"], rel=1e-10)
    assert [s["parameter"] for s in parallel["defects"]["ramp"]["steps"]] == \
        [s["parameter"] for s in serial["defects"]["ramp"]["steps"]]
    for key in ("stretching", "bending", "total"):
        assert parallel["equilibrium"]["energy"][key] == pytest.approx(serial["equilibrium"]["energy"][key], rel=1e-8)
    assert parallel["equilibrium"]["volume"] == pytest.approx(serial["equilibrium"]["volume"], rel=1e-10)
    assert parallel["defects"]["branch"]["radial_excess"] == pytest.approx(
        serial["defects"]["branch"]["radial_excess"], rel=1e-8)
