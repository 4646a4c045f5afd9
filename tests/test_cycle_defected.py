"""The loading–unloading cycle of a defected shell (twelve +1 disclinations, icosahedral).

Numbers fixed independently of the cycle code:
- the jump at the end of the loading branch goes to a state of the same pressure
  with a lower potential Π = U + pV (the energy U and the volume V are those of the
  two states, as the run writes them per point) and no negative eigenvalue of its
  tangent (MUMPS LDLᵀ inertia minus the σ block, the count tests/test_path_shell.py
  checks against a dense SLEPc count), and it encloses less volume;
- the loading branch is stable up to the jump, the unloading branch above the
  lower jump is another (buckled) branch: at the same pressure it encloses less volume;
- return-point memory: after the lower jump the shell is back on the loading
  branch.  Each unloading point below the lower jump is compared with the loading
  branch interpolated (cubic in p through the four nearest loading points) at its
  pressure.  The tolerance: on a smooth branch sampled at Δp the cubic interpolant's
  error is O(Δp⁴ V⁗); it is bounded by 10 × the difference between the cubic and the
  quadratic interpolant (the next term of the same expansion), floored at the Newton
  tolerance's volume error (1e-8), and is far below the volume jump (~10⁻¹) that
  separates the two branches.
"""
import csv
import json

import numpy as np
import pytest

from fem_shells.cli import main

SCENE = """
[shell]
fvk = 376.0
[defects]
layout = "icosahedral"
core = {core}
ramp_steps = 3
[mesh]
size = {size}
core_size = {core_size}
[output]
xdmf = false
[analysis.cycle]
p_max = {p_max}
p_step = {p_step}
"""


def _run(tmp_path, **kw):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE.format(**kw))
    out = tmp_path / "out"
    assert main(["run", str(scene), "-o", str(out)]) == 0
    with open(out / "cycle.csv") as f:
        rows = list(csv.DictReader(f))
    return json.loads((out / "results.json").read_text()), rows


def _interpolate(ps, vs, p, degree):
    idx = np.argsort(np.abs(np.asarray(ps) - p))[:degree + 1]
    return np.polyval(np.polyfit(np.asarray(ps)[idx], np.asarray(vs)[idx], degree), p)


def _check_cycle(results, rows):
    pc = results["parameters"]["p_c_classical"]
    cyc = results["cycle"]
    up = [j for j in cyc["jumps"] if j["leg"] == 0]
    down = [j for j in cyc["jumps"] if j["leg"] == 1]
    assert up and down, cyc["jumps"]
    first_up, first_down = up[0], down[0]
    assert cyc["upper_jump_pressure"] == first_up["pressure"] and cyc["lower_jump_pressure"] == first_down["pressure"]
    assert 0 < cyc["lower_jump_pressure"] < cyc["upper_jump_pressure"] < 1.5 * pc
    assert cyc["hysteresis"] > 0.1 * pc
    for j in up + down:
        assert j["potential_after"] < j["potential_before"] and j["negative_after"] == 0
    # the snap loses volume, the pop-back regains it
    assert first_up["volume_ratio_after"] < first_up["volume_ratio_before"] - 0.01
    assert first_down["volume_ratio_after"] > first_down["volume_ratio_before"] + 0.01

    p = np.array([float(r["pressure"]) for r in rows])
    v = np.array([float(r["volume_ratio"]) for r in rows])
    e = np.array([float(r["potential"]) for r in rows])
    stable = np.array([r["stable"] == "True" for r in rows])
    leg = np.array([int(r["branch"]) for r in rows])
    # the point the cycle restarts from after the upper jump (the landing state) is stable and
    # has the jump's Π and V: the count and the energies are recomputed there by the path code
    after = [i for i in range(len(rows)) if leg[i] == 0 and abs(p[i] - first_up["pressure"]) < 1e-9 * pc]
    assert after, "no cycle point at the upper jump pressure"
    i = after[-1]
    assert stable[i] and abs(v[i] - first_up["volume_ratio_after"]) < 1e-9
    assert abs(e[i] - first_up["potential_after"]) <= 1e-9 * abs(e[i])
    # loading branch up to the jump: stable, p increasing; the point past the critical one,
    # where the count left 0, is unstable
    before = np.arange(i)
    assert not stable[before[-1]]
    load = before[:-1]
    assert np.all(stable[load]) and np.all(np.diff(p[load]) > 0) and np.all(leg[load] == 0)
    # unloading above the lower jump: the buckled branch, below the loading branch's volume
    high = [k for k in range(len(rows)) if leg[k] == 1 and p[k] > first_down["pressure"] + 1e-9 * pc
            and p[k] < p[load].max()]
    for k in high:
        assert v[k] < _interpolate(p[load], v[load], p[k], 3) - 0.01
    # return-point memory below the lower jump
    back = [k for k in range(len(rows)) if leg[k] == 1 and p[k] < first_down["pressure"] - 1e-9 * pc
            and p[load].min() <= p[k]]
    assert len(back) >= 2
    for k in back:
        cubic = _interpolate(p[load], v[load], p[k], 3)
        tol = max(10 * abs(cubic - _interpolate(p[load], v[load], p[k], 2)), 1e-8)
        assert tol < 1e-3 and abs(v[k] - cubic) <= tol, (p[k] / pc, v[k], cubic, tol)
        assert stable[k]
    return first_up, first_down


@pytest.mark.slow   # fails today (105 s idle): at the seven-fold crossing (0.80 p_c) the jump along one
                    # critical mode relaxes, for both signs, onto a saddle with 6 negative directions
def test_defected_cycle_small(tmp_path):
    """A coarse icosahedral shell (γ = 376, the paper's, R = 1): snap, pop-back, memory."""
    pc = 4 * 1e4 / np.sqrt(376.0)           # 4√(κY)/R², κ = Y R²/γ, Y = 10⁴ (the default)
    results, rows = _run(tmp_path, core=0.25, size=0.5, core_size=0.25, p_max=1.0 * pc, p_step=0.1 * pc)
    _check_cycle(results, rows)
