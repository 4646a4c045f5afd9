"""An ensemble of randomly dented shells, small (what benchmarks/ensemble_knockdown.py runs with
N ≥ 64): four seeds of scenes/random_imperfections.toml on a coarse mesh through
``fem-shells sweep`` on two MPI groups of one rank."""
import csv
from pathlib import Path

import pytest

from fem_shells.analyses.statistics import fit_knockdowns
from fem_shells.physics.theory import uniform_bifurcation_levels
from fem_shells.scene import load_scene

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "random_imperfections.toml"
COARSE = ["mesh.size=0.8", "imperfection.0.mesh_size=0.25"]


@pytest.mark.mpi
def test_four_dented_shells_on_two_groups_buckle_below_the_perfect_sphere(tmp_path):
    """``mpirun -n 2 fem-shells sweep`` deals four seeds to two groups: every shell's first
    critical point lies below the perfect sphere's exact first bifurcation p*
    (theory.uniform_bifurcation_levels: an imperfection of an unstable bifurcation lowers it,
    Koiter), the four seeds give four different shells, and the fits run on the sample (the
    draw's reproducibility bit for bit: tests/test_imperfections.py)."""
    from conftest import mpirun
    cli = ["-m", "fem_shells.cli", "sweep", str(SCENE), "--vary", "imperfection.0.seed=0,1,2,3"]
    for s in COARSE:
        cli += ["--set", s]
    proc = mpirun([*cli, "-o", str(tmp_path / "sweep")])
    assert proc.returncode == 0, proc.stderr[-3000:]
    with open(tmp_path / "sweep" / "sweep.csv", newline="") as f:
        rows = {int(r["imperfection.0.seed"]): r for r in csv.DictReader(f)}
    assert [rows[s]["status"] for s in range(4)] == ["ok"] * 4, [r["reason"] for r in rows.values()]
    assert {rows[s]["worker"] for s in range(4)} == {"rank 0", "rank 1"}
    par = load_scene(SCENE, COARSE).parameters()
    (p_star, _, _), = uniform_bifurcation_levels(par.young, par.poisson, par.bending, par.radius)
    knockdowns = [float(rows[s]["knockdown"]) for s in range(4)]
    assert all(0 < k < p_star / par.critical_pressure for k in knockdowns), knockdowns
    assert len({round(k, 8) for k in knockdowns}) == 4
    assert {f["family"] for f in fit_knockdowns(knockdowns)} == {"weibull", "lognormal", "normal"}
