"""The deflation cycle of a defected shell (twelve +1 disclinations, icosahedral) under
volume control: the paper's protocol (and Surface Evolver's, docs/evolver.md).

Numbers fixed independently of the cycle code:
- each jump is at fixed volume: V/V0 after = before; it lowers the energy U (the
  potential at fixed V) and lands on a state with no negative eigenvalue of its tangent
  restricted to dV·δw = 0 (MUMPS inertia and Haynsworth, the count tests/test_path_shell.py
  checks against a dense count);
- the snap at the end of the deflation leg releases pressure (p after < p before) and
  the pop-back on reinflation raises it; the pop-back is at a larger volume than the snap
  (hysteresis), and between them the buckled branch carries less pressure than the
  unbuckled one at the same volume;
- return-point memory: after the pop-back the shell is back on the deflation branch.
  Each reinflation point past the pop-back is compared with the deflation branch
  interpolated (cubic in V through the four nearest points) at its volume; the
  tolerance: 10 × the difference between the cubic and the quadratic interpolant (the
  next term of the same expansion), floored at 1e-8 p_c, far below the pressure jump
  (~0.1 p_c) that separates the branches.
"""
import csv
import json

import numpy as np

from fem_shells.cli import main

SCENE = """
[shell]
fvk = 376.0
[defects]
layout = "icosahedral"
core = 0.25
ramp_steps = 3
[mesh]
size = 0.5
core_size = 0.25
[load]
control = "volume"
[output]
xdmf = false
[analysis.cycle]
p_step = {p_step}
v_min = 0.8          # below the snap (V/V0 = 0.836): the buckled branch, then back
"""


def _interpolate(xs, ys, x, degree):
    idx = np.argsort(np.abs(np.asarray(xs) - x))[:degree + 1]
    return np.polyval(np.polyfit(np.asarray(xs)[idx], np.asarray(ys)[idx], degree), x)


def test_defected_deflation_cycle(tmp_path):
    """A coarse icosahedral shell (γ = 376, the paper's, R = 1): snap, pop-back, memory."""
    pc = 4 * 1e4 / np.sqrt(376.0)           # 4√(κY)/R², κ = Y R²/γ, Y = 10⁴ (the default)
    (tmp_path / "scene.toml").write_text(SCENE.format(p_step=0.1 * pc))
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "scene.toml"), "-o", str(out)]) == 0
    with open(out / "cycle.csv") as f:
        rows = list(csv.DictReader(f))
    cyc = json.loads((out / "results.json").read_text())["cycle"]
    assert cyc["control"] == "volume"
    up = [j for j in cyc["jumps"] if j["leg"] == 0]
    down = [j for j in cyc["jumps"] if j["leg"] == 1]
    assert len(up) == 1 and len(down) == 1, cyc["jumps"]
    snap, pop = up[0], down[0]
    for j in (snap, pop):
        assert abs(j["volume_ratio_after"] - j["volume_ratio_before"]) < 1e-9
        assert j["potential_after"] < j["potential_before"] and j["negative_after"] == 0
    assert snap["pressure_after"] < snap["pressure"] - 0.1 * pc
    assert pop["pressure_after"] > pop["pressure"] + 0.05 * pc
    assert cyc["hysteresis_volume_ratio"] == pop["volume_ratio_before"] - snap["volume_ratio_before"] > 0.02
    assert cyc["hysteresis"] == snap["pressure"] - pop["pressure"] > 0.1 * pc

    p = np.array([float(r["pressure"]) for r in rows])
    v = np.array([float(r["volume_ratio"]) for r in rows])
    stable = np.array([r["stable"] == "True" for r in rows])
    leg = np.array([int(r["branch"]) for r in rows])
    # the deflation branch up to the snap: stable, V falling; the point past it is unstable
    i_snap = int(np.flatnonzero((leg == 0) & (np.abs(v - snap["volume_ratio_before"]) < 1e-9)
                                & (np.abs(p - snap["pressure_after"]) < 1e-9 * pc))[0])
    load = np.arange(i_snap - 1)
    assert not stable[i_snap - 1] and np.all(stable[load]) and np.all(np.diff(v[load]) < 0)
    # the buckled branch, between the snap and the pop-back: below the deflation branch's p
    buckled = [k for k in range(i_snap, len(rows)) if v[k] < pop["volume_ratio_before"] - 1e-9
               and v[k] > v[load].min() and stable[k] and p[k] < pop["pressure"] + 1e-9 * pc]
    assert len(buckled) >= 2
    for k in buckled:
        assert p[k] < _interpolate(v[load], p[load], v[k], 3) - 0.1 * pc
    # return-point memory after the pop-back
    back = [k for k in range(len(rows)) if leg[k] == 1 and v[k] > pop["volume_ratio_before"] + 1e-9
            and v[k] <= v[load].max() and stable[k]]
    back = [k for k in back if abs(p[k] - pop["pressure_after"]) > 1e-9 * pc]    # the landing itself aside
    assert len(back) >= 2
    for k in back:
        cubic = _interpolate(v[load], p[load], v[k], 3)
        tol = max(10 * abs(cubic - _interpolate(v[load], p[load], v[k], 2)), 1e-8 * pc)
        assert tol < 0.02 * pc and abs(p[k] - cubic) <= tol, (v[k], p[k] / pc, cubic / pc, tol / pc)
