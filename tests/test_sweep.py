"""`fem-shells sweep`: the --vary grammar and its refusals, the product and its stable ids,
skip-done reruns, failing points recorded, and -j / mpirun giving the serial results.

The sweeps run a coarse membrane sphere inflated by p < 0: each point is the uniform
stretch λ of theory.uniform_equilibrium_stretch, V/V0 = λ³, and the final shape is a sphere."""
import csv
import json
import os

import numpy as np
import pytest

from fem_shells.cli import main
from fem_shells.physics import theory
from fem_shells.scene import SceneError
from fem_shells.sweep import expand, parse_vary

from conftest import MEMBRANE, ROOT, mpirun

PRESSURES = ["--vary", "analysis.equilibrium.pressure=-0.05,-0.1"]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("scene") / "membrane.toml"
    path.write_text(MEMBRANE)
    return path


def _rows(out):
    with open(out / "sweep.csv", newline="") as f:
        return {row["id"]: row for row in csv.DictReader(f)}


@pytest.fixture(scope="module")
def serial(scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "sweep"
    assert main(["sweep", str(scene), *PRESSURES, "-o", str(out)]) == 0
    return out


def test_vary_grammar():
    assert parse_vary("shell.fvk=10,100") == ("shell.fvk", ["10", "100"])
    key, values = parse_vary("shell.fvk = logspace(1, 3, 3)")
    assert key == "shell.fvk" and np.allclose([float(v) for v in values], [10, 100, 1000], rtol=1e-15)
    assert [float(v) for v in parse_vary("mesh.size=linspace(0.1,0.3,3)")[1]] == pytest.approx([0.1, 0.2, 0.3])
    assert parse_vary("shell.fvk=1,linspace(2,3,2),1")[1] == ["1", "2.0", "3.0"]  # duplicates dropped
    assert parse_vary("shell.bending_model=none,koiter")[1] == ["none", "koiter"]


@pytest.mark.parametrize("vary, field", [
    ("shell.fvk", "--vary 'shell.fvk'"),
    ("fvk=1,2", "shell.fvk"),
    ("shell.fvk=", "shell.fvk: empty"),
    ("shell.fvk=1,,2", "shell.fvk: empty"),
    ("shell.fvk=linspace(1,2)", "shell.fvk: 'linspace(1,2)'"),
    ("shell.fvk=logspace(1,2,0)", "shell.fvk: 'logspace(1,2,0)'"),
    ("shell.fvk=logspace(1,2,2.5)", "shell.fvk"),
    ("shell.fvk=linspace(a,2,3)", "shell.fvk"),
    ("shell.fvk=lin(1,2,3)", "shell.fvk: 'lin(1,2,3)'"),
    ("shell.fvkk=1", "shell.fvkk: unknown key"),
    ("shell.poisson=0.3,0.7", "shell.poisson=0.7: shell.poisson: must be < 0.5"),
])
def test_bad_vary_exits_2_naming_the_field(tmp_path, capsys, scene, vary, field):
    out = tmp_path / "out"
    assert main(["sweep", str(scene), "--vary", vary, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert field in err and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("args, field", [
    (["--vary", "shell.young=1", "--vary", "shell.young=2"], "given twice"),
    (["--vary", "shell.young=1", "--set", "shell.young=2"], "also given by --set"),
    (["--vary", "shell.young=1", "-j", "0"], "-j 0"),
    (["--vary", "shell.young=1", "--ranks-per-point", "2"], "--ranks-per-point 2"),
    (["--vary", "shell.young=1", "--plot", "a,b,c,d"], "--plot"),
    (["--vary", "shell.young=1", "--", "-ksp_typo", "preonly"], "ksp_typo"),
])
def test_bad_sweep_options_exit_2(tmp_path, capsys, scene, args, field):
    out = tmp_path / "out"
    assert main(["sweep", str(scene), *args, "-o", str(out)]) == 2
    assert field in capsys.readouterr().err
    assert not out.exists()


def test_a_sweep_takes_the_correctors_snes_options(tmp_path, capsys, scene):
    """-snes_* options go to the continuation's corrector, as in a run: the sweep's check of the
    options refuses the misspelt KSP one and names it alone."""
    out = tmp_path / "out"
    assert main(["sweep", str(scene), "--vary", "shell.young=1", "-o", str(out), "--",
                 "-snes_max_it", "5", "-ksp_typo", "preonly"]) == 2
    err = capsys.readouterr().err
    assert "ksp_typo" in err and "snes_max_it" not in err
    assert not out.exists()


def test_product_and_stable_ids():
    points = expand(None, [], ["shell.fvk=10,100", "defects.core=0.05,0.1,0.2"])
    assert [(p.values["shell.fvk"], p.values["defects.core"]) for p in points] == \
        [(f, c) for f in (10.0, 100.0) for c in (0.05, 0.1, 0.2)]
    assert len({p.id for p in points}) == 6
    for p in points:
        assert p.scene["shell"]["fvk"] == p.values["shell.fvk"]
        assert p.scene["defects"]["core"] == p.values["defects.core"]
        assert p.scene.derived()["lattice_ratio"] == pytest.approx(1 / p.values["defects.core"])
    # the id is the point's resolved values: option order and spelling of numbers do not matter
    again = expand(None, [], ["defects.core=0.2,0.1,5e-2", "shell.fvk=1e2,10.0"])
    assert {p.id for p in again} == {p.id for p in points}
    assert points[0].id == "defects.core=0.05,shell.fvk=10.0"
    with pytest.raises(SceneError, match="same point"):
        expand(None, [], ["shell.fvk=10,10.0"])


def _check_membrane(out, rows):
    assert set(rows) == {"analysis.equilibrium.pressure=-0.05", "analysis.equilibrium.pressure=-0.1"}
    for row in rows.values():
        p = float(row["analysis.equilibrium.pressure"])
        lam = theory.uniform_equilibrium_stretch(p, 1.0, 1 / 3, 0.0)
        assert float(row["volume_ratio"]) == pytest.approx(lam**3, rel=1e-4)  # h = 0.35 R mesh
        assert row["status"] == "ok" and row["class"] == "spherical"
        record = json.loads((out / "points" / row["id"] / "point.json").read_text())
        assert record["class"] == "spherical" and record["asphericity"] < 1e-5


def test_serial_sweep_and_rerun_does_no_work(serial, scene, monkeypatch):
    _check_membrane(serial, _rows(serial))
    assert (serial / "phase_diagram.png").stat().st_size > 0
    table = (serial / "sweep.csv").read_bytes()
    stamps = {p: p.stat().st_mtime_ns for p in serial.glob("points/*/*")}

    import fem_shells.sweep as sweep

    def forbidden(*args, **kwargs):
        raise AssertionError("a done point was run again")

    monkeypatch.setattr(sweep, "run_point", forbidden)
    assert main(["sweep", str(scene), *PRESSURES, "-o", str(serial)]) == 0
    assert (serial / "sweep.csv").read_bytes() == table
    assert {p: p.stat().st_mtime_ns for p in serial.glob("points/*/*")} == stamps
    # a line lost between a point's record and the table (the sweep died) is listed again, not rerun
    lines = table.decode().splitlines(keepends=True)
    (serial / "sweep.csv").write_text("".join(lines[:-1]))
    assert main(["sweep", str(scene), *PRESSURES, "-o", str(serial)]) == 0
    assert _rows(serial) == {row["id"]: row for row in csv.DictReader(table.decode().splitlines())}


def test_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path, scene):
    out = tmp_path / "sweep"
    assert main(["sweep", str(scene), "--vary", "solver.max_iterations=1,30", "-o", str(out)]) == 3
    rows = _rows(out)
    failed, ok = rows["solver.max_iterations=1"], rows["solver.max_iterations=30"]
    assert failed["status"] == "failed" and "step" in failed["reason"] and not failed["class"]
    lam = theory.uniform_equilibrium_stretch(-0.05, 1.0, 1 / 3, 0.0)
    assert ok["status"] == "ok" and float(ok["volume_ratio"]) == pytest.approx(lam**3, rel=1e-4)
    record = json.loads((out / "points" / "solver.max_iterations=1" / "point.json").read_text())
    assert record["status"] == "failed" and "Newton failed" in record["reason"]
    assert json.loads((out / "points" / "solver.max_iterations=1" / "results.json").read_text())["failure"]
    # a rerun skips the failed point too; --retry-failed runs it (only it) again
    vary = ["--vary", "solver.max_iterations=1,30", "-o", str(out)]
    table = (out / "sweep.csv").read_text()
    ok_record = (out / "points" / "solver.max_iterations=30" / "point.json").stat().st_mtime_ns
    assert main(["sweep", str(scene), *vary]) == 3 and (out / "sweep.csv").read_text() == table
    assert main(["sweep", str(scene), *vary, "--retry-failed"]) == 3
    added = (out / "sweep.csv").read_text()[len(table):].splitlines()
    assert len(added) == 1 and added[0].startswith('solver.max_iterations=1,failed')
    assert (out / "points" / "solver.max_iterations=30" / "point.json").stat().st_mtime_ns == ok_record


def _same_results(a, b):
    ra, rb = _rows(a), _rows(b)
    assert set(ra) == set(rb)
    for key in ra:
        assert float(rb[key]["volume_ratio"]) == pytest.approx(float(ra[key]["volume_ratio"]), rel=1e-10)
        assert rb[key]["class"] == ra[key]["class"]


def test_local_workers_give_the_serial_results(serial, scene, tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", str(scene), *PRESSURES, "-o", str(out), "-j", "2"]) == 0
    _same_results(serial, out)
    workers = {row["worker"] for row in _rows(out).values()}
    assert all(w.startswith("pid ") for w in workers) and f"pid {os.getpid()}" not in workers


@pytest.mark.mpi
def test_mpirun_groups_give_the_serial_results(serial, scene, tmp_path, run_mpi):
    out = tmp_path / "sweep"
    proc = run_mpi(["-m", "fem_shells.cli", "sweep", str(scene), *PRESSURES, "-o", str(out)])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    _same_results(serial, out)
    assert {row["worker"] for row in _rows(out).values()} == {"rank 0", "rank 1"}
    assert "2 groups of 1 MPI rank" in proc.stdout


def test_rerun_over_other_keys_into_the_same_folder_is_refused(serial, scene, capsys):
    table = (serial / "sweep.csv").read_bytes()
    assert main(["sweep", str(scene), "--vary", "shell.young=1,2", "-o", str(serial)]) == 2
    assert "sweep over other keys" in capsys.readouterr().err
    assert (serial / "sweep.csv").read_bytes() == table


@pytest.mark.slow  # ~45 s: the same engine as groups of one, with each point on two ranks
@pytest.mark.mpi
def test_one_group_of_two_ranks_gives_the_serial_results(serial, scene, tmp_path, run_mpi):
    out = tmp_path / "sweep"
    proc = run_mpi(["-m", "fem_shells.cli", "sweep", str(scene), *PRESSURES, "-o", str(out),
                    "--ranks-per-point", "2"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    _same_results(serial, out)
    assert {row["worker"] for row in _rows(out).values()} == {"ranks 0-1"}


@pytest.mark.mpi
def test_mpirun_groups_end_when_the_other_group_finished_first():
    """The other group's "done" message, taken by rank 0 between its own points, still counts
    at the end (before, rank 0 then waited for it forever: a sweep sat idle after its last
    point). The script's fake points take 1 s each on rank 0 (two of them) and none on rank 1."""
    proc = mpirun([ROOT / "tests" / "scripts" / "sweep_groups_case.py"], timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "written a b c" in proc.stdout
