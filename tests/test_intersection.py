"""Self-intersection of the deformed surface is detected, and a run stops at it keeping the last good state."""
import json

import numpy as np
import pytest

from fem_shells.shapes.intersection import p1_triangles, self_intersections

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast


def test_two_triangles():
    """A vertical triangle through a horizontal one crosses it; moved aside, or sharing a
    vertex (neighbours in a mesh), it is not reported."""
    flat = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    upright = [[0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.2, 0.3, 0.5]]
    points = np.array(flat + upright, dtype=float)
    tri = np.array([[0, 1, 2], [3, 4, 5]])
    assert self_intersections(points, tri).tolist() == [[0, 1]]
    aside = points.copy()
    aside[3:, 0] += 2.0
    assert len(self_intersections(aside, tri)) == 0
    assert len(self_intersections(points, np.array([[0, 1, 2], [0, 4, 5]]))) == 0


@pytest.fixture(scope="module")
def sphere():
    from fem_shells.mesh import SphereMeshSpec, sphere_arrays

    x, cells = sphere_arrays(SphereMeshSpec(1.0, 0.3, 2))
    return x, p1_triangles(cells, 2)


def test_sphere_folded_through_itself(sphere):
    """The cap z > 0.2 pushed down by 3 (z − 0.2): it ends below the southern cap where
    z > 0.6 (−2z + 0.6 < −z), so those cells cross; the rest sphere and a strongly
    squashed ellipsoid do not."""
    x, tri = sphere
    assert len(self_intersections(x, tri)) == 0
    squash = x * np.array([1.5, 1.0, 0.3])
    assert len(self_intersections(squash, tri)) == 0
    fold = x.copy()
    fold[:, 2] -= 3 * np.maximum(x[:, 2] - 0.2, 0)
    pairs = self_intersections(fold, tri)
    assert len(pairs) > 0
    r = np.hypot(x[tri[pairs.ravel()], 0], x[tri[pairs.ravel()], 1]).mean(axis=1)
    assert np.all(r < np.sqrt(1 - 0.55**2) + 0.3)   # near the circle z = 0.6 (|x,y| = 0.8), one cell of slack


def test_run_stops_at_an_intersecting_state_and_keeps_the_last_good_one(tmp_path, monkeypatch, capsys):
    """A run whose second load step intersects (forced) exits 3 naming it, and its shape
    file and pressure are those of the first step."""
    import fem_shells.shapes.intersection as inter
    from fem_shells.cli import main
    from fem_shells.shapes.spectroscopy import _read_shape

    calls = []
    real = inter.self_intersections

    def second_call_crosses(points, tri):
        calls.append(1)
        return np.array([[0, 1]]) if len(calls) == 2 else real(points, tri)

    monkeypatch.setattr(inter, "self_intersections", second_call_crosses)
    scene = tmp_path / "s.toml"
    scene.write_text('[shell]\nyoung = 1.0\nbending_model = "none"\n[mesh]\nsize = 0.4\n'
                     "[analysis.equilibrium]\npressure = -0.05\nsteps = 2\n")
    out = tmp_path / "out"
    assert main(["run", str(scene), "-o", str(out)]) == 3
    assert "intersects itself" in capsys.readouterr().err
    failure = json.loads((out / "results.json").read_text())["failure"]
    assert failure["stage"] == "equilibrium" and failure["step"] == 2
    assert failure["load"] == pytest.approx(-0.05)
    x, _, u = _read_shape(out / "shape.xdmf", -1)
    r = np.linalg.norm(x + u, axis=1)
    # the kept state is step 1 (p = -0.025), inflated less than at p = -0.05 but inflated
    assert 1.0 < r.mean() and "last state without intersection is kept (p = -0.025)" in failure["reason"]


SPHERE_CYCLE = """
[shell]
fvk = 1000.0
[mesh]
size = 0.6
[analysis.cycle]
p_step = 126.5
max_steps = 60
"""


@pytest.mark.slow
def test_sphere_cycle_jump_through_itself_stops_with_exit_3(tmp_path, capsys):
    """The stress-free sphere under pressure control has no stable buckled state: past its
    onset every descent of the jump runs the surface through itself (there is no contact).
    The cycle stops with exit status 3, a message naming the crossing, the failure in
    results.json, the traced points up to the jump, and the last traced state without
    intersection as shape.xdmf.  (Slow: the descents of the jump, up to 400 pseudo-transient
    steps per direction and sign, take minutes on a loaded machine.)"""
    import csv

    from fem_shells import io
    from fem_shells.cli import main

    scene = tmp_path / "scene.toml"
    scene.write_text(SPHERE_CYCLE)
    out = tmp_path / "out"
    assert main(["run", str(scene), "-o", str(out)]) == 3
    err = capsys.readouterr().err
    assert "through itself" in err and "Traceback" not in err
    results = json.loads((out / "results.json").read_text())
    failure = results["failure"]
    assert failure["stage"] == "cycle" and "SelfIntersectionError" in failure["reason"]
    pc = results["parameters"]["p_c_classical"]
    assert 0.5 * pc < failure["load"] < 1.2 * pc        # the onset (0.871 p_c on this mesh)
    with open(out / "cycle.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == failure["points"] >= 5
    assert all(float(r["volume_ratio"]) > 0.85 for r in rows)   # nothing inside out kept (0.895 at 0.87 p_c)
    assert (out / "shape.xdmf").exists() and io.series_steps(out / "shape.xdmf") == 1
