"""``fem-shells run`` and the demos' loop trace one scene's cycle the same way.

Both go through :class:`fem_shells.analyses.loop.CycleTracer` on the shell the demos build
(:func:`fem_shells.demo.defected_model`: the run's rest-metric ramp with the scene's [solver]
tolerances).  The scene is test_cycle_defected.py's icosahedral shell, coarser (mesh 0.8, core
mesh 0.4: 200 cells, ~30 s a run here; it still snaps, at V/V0 = 0.838), deflated under volume
control to V/V0 = 0.83 with ``unload = false`` (the deflation leg only: a key the demos used to
ignore); each record and each jump must agree:
pressures and volume ratios to 1e-7 (relative; the run solves the p = 0 equilibrium once
more before its cycle, which moves the state by the Newton tolerance at most), the stability
and the branch exactly.
"""
import csv
import json

import numpy as np
import pytest
from mpi4py import MPI

from fem_shells.analyses.loop import trace_loop
from fem_shells.cli import main
from fem_shells.demo import defected_model
from fem_shells.scene import load_scene

PC = 4 * 1e4 / np.sqrt(376.0)        # 4√(κY)/R², κ = Y R²/γ, Y = 10⁴ (the default)

SCENE = f"""
[shell]
fvk = 376.0
[defects]
layout = "icosahedral"
core = 0.25
ramp_steps = 3
[mesh]
size = 0.8
core_size = 0.4
[load]
control = "volume"
[output]
xdmf = false
[analysis.cycle]
p_step = {0.2 * PC}
v_min = 0.83
unload = false
"""


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_run_and_demo_loop_trace_the_same_cycle(tmp_path):
    (tmp_path / "scene.toml").write_text(SCENE)
    assert main(["run", str(tmp_path / "scene.toml"), "-o", str(tmp_path / "run")]) == 0
    run = json.loads((tmp_path / "run" / "results.json").read_text())["cycle"]
    run_rows = _rows(tmp_path / "run" / "cycle.csv")

    scene = load_scene(tmp_path / "scene.toml")
    model, _ = defected_model(scene, MPI.COMM_WORLD)
    (tmp_path / "demo").mkdir()
    loop = trace_loop(model, scene, tmp_path / "demo")
    assert "failure" not in loop.summary

    assert len(run_rows) == len(loop.points) == len(run["points"]) > 3
    assert {r["branch"] for r in run_rows} == {"0"}                          # unload = false: one leg
    for row, pt in zip(run_rows, loop.points):
        for key in ("pressure", "volume_ratio", "total_energy"):
            assert pt[key] == pytest.approx(float(row[key]), rel=1e-7, abs=1e-9 * PC), (row["step"], key)
        assert (str(pt["stable"]), pt["branch"], pt["leg"]) == (row["stable"], int(row["branch"]), 0)
    assert len(run["jumps"]) == len(loop.jumps) == 1                          # the snap
    for a, b in zip(run["jumps"], loop.jumps):
        assert (a["type"], a["leg"]) == (b["type"], b["leg"])
        for key in ("pressure", "pressure_after", "volume_ratio_before", "volume_ratio_after", "potential_after"):
            assert b[key] == pytest.approx(a[key], rel=1e-7, abs=1e-9 * PC), key
    assert loop.summary["upper_jump_pressure_ratio"] == pytest.approx(run["upper_jump_pressure_ratio"], rel=1e-7)
    assert loop.summary["lower_jump_pressure"] is None and run["hysteresis"] is None
