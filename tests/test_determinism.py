"""Determinism: the same scene gives the same results bit for bit in serial, and within
1e-10 (relative) on two ranks (γ = 10³, h = 0.4: equilibrium at p_c/2, 5 buckling modes,
spectroscopy)."""
import json

import numpy as np
import pytest

from fem_shells.cli import main

SCENE = """
[shell]
young = 1000.0
fvk = 1000.0
[mesh]
size = 0.4
[analysis.equilibrium]
pressure_ratio = 0.5
steps = 2
[analysis.buckling]
modes = 5
[analysis.spectroscopy]
lmax = 6
"""


def _numbers(results):
    """Every number of results.json except timings and the eigensolver's diagnostics (its
    largest backward error, ~1e-16 relative, and the record of its solves and of its shift probe: iterations and
    converged pairs follow the Krylov sequence, which the parallel reductions perturb — the
    lean first solve stops at a different member of the cut multiplet on two ranks — while
    the levels it returns agree), flattened in a fixed order."""
    out = []

    def walk(v, key=""):
        if key.startswith("timings") or key.endswith("max_backward_error") or ".eigensolves" in key \
                or ".shift_probe" in key:
            return
        if isinstance(v, dict):
            for k in sorted(v):
                walk(v[k], f"{key}.{k}" if key else k)
        elif isinstance(v, list):
            for i, x in enumerate(v):
                walk(x, f"{key}[{i}]")
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append((key, float(v)))
    walk(results)
    return out


def _arrays(folder):
    from fem_shells.shapes.spectroscopy import _read_shape

    return _read_shape(folder / "shape.xdmf", -1)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    base = tmp_path_factory.mktemp("det")
    scene = base / "scene.toml"
    scene.write_text(SCENE)
    for name in ("a", "b"):
        assert main(["run", str(scene), "-o", str(base / name)]) == 0
    return base, scene


def test_serial_runs_are_bit_identical(serial):
    base, _ = serial
    a, b = (json.loads((base / d / "results.json").read_text()) for d in ("a", "b"))
    assert _numbers(a) == _numbers(b)
    for x, y in zip(_arrays(base / "a"), _arrays(base / "b")):
        assert np.array_equal(x, y)


@pytest.mark.mpi
def test_two_ranks_agree_to_1e_10(serial):
    from conftest import mpirun

    base, scene = serial
    proc = mpirun(["-m", "fem_shells.cli", "run", str(scene), "-o", str(base / "mpi")])
    assert proc.returncode == 0, proc.stderr[-3000:]
    a, p = (dict(_numbers(json.loads((base / d / "results.json").read_text()))) for d in ("a", "mpi"))
    assert set(a) == set(p)
    # relative to the number itself, except the spectrum: Q_l and W_l are already relative
    # to a_00 (the size of the shape), so their differences are measured against 1
    # (Q_1 ≈ 1.8e-7 here is the mesh's own asymmetry; measured: 1.7e-16 apart, rest ≤ 3e-11)
    def scale(key, value):
        return 1.0 if key.startswith("spectroscopy.") else abs(value)

    worst = max(((k, abs(p[k] - v) / scale(k, v)) for k, v in a.items() if v != 0), key=lambda kv: kv[1])
    assert worst[1] <= 1e-10, worst
