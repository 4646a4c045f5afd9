"""kill -9 during a path trace, then ``--resume``: no lost points, no corrupt files, the same path.

The kill comes at chosen moments (tests/scripts/kill_at.py kills the process itself
there, as kill -9 would): half way through writing a checkpoint's array file, just
before an atomic rename (of a checkpoint, results.json or the XDMF series), and after
an XDMF step was written but not committed.  The resumed folder must hold exactly the
files of an uninterrupted run, each readable, with the same path (path.csv) and the same
displacement at every XDMF step.  CI kills three times; the seeded study of five random
moments (one a wall-clock kill from outside) is marked slow.
"""
import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from fem_shells.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENE = """
[shell]
fvk = 1000.0
[mesh]
size = 0.5
[analysis.path]
ds = 0.1
ds_max = 0.1
max_steps = 6
"""
POINTS = 7


def _rows(folder):
    with open(folder / "path.csv") as f:
        return list(csv.DictReader(f))


def _series(folder):
    """{t: displacement array} of path.xdmf, read through the .h5 it names (h5py)."""
    import h5py

    root = ET.parse(folder / "path.xdmf").getroot()
    out = {}
    for grid in root.iter("Grid"):
        time_ = grid.find("Time")
        if time_ is None:
            continue
        item = grid.find("Attribute/DataItem")
        h5name, dataset = item.text.strip().split(":")
        with h5py.File(folder / h5name, "r") as f:
            out[float(time_.get("Value"))] = np.array(f[dataset])
    return out


def _check_folder(folder, reference):
    """Every file readable, the same set of files as the uninterrupted run, the same path."""
    names = sorted(p.name for p in folder.iterdir())
    ref_names = sorted(p.name for p in reference.iterdir())
    assert names == ref_names, (names, ref_names)        # no temporaries, no stale .h5 or checkpoints
    json.loads((folder / "results.json").read_text())
    meta = json.loads((folder / "path-checkpoint.json").read_text())
    np.load(folder / f"path-checkpoint-0-{meta['step']}.npz")["w"]
    a, b = _rows(folder), _rows(reference)
    assert [r["step"] for r in a] == [str(i) for i in range(POINTS)] == [r["step"] for r in b]
    for key in ("pressure", "volume_ratio", "total_energy", "negative"):
        x = np.array([float(r[key]) for r in a])
        y = np.array([float(r[key]) for r in b])
        assert np.allclose(x, y, rtol=0, atol=1e-9 * max(np.abs(y).max(), 1e-300)), key
    sa, sb = _series(folder), _series(reference)
    assert sorted(sa) == sorted(sb) == [float(i) for i in range(POINTS)]
    for t in sb:
        assert np.abs(sa[t] - sb[t]).max() <= 1e-9 * max(np.abs(sb[t]).max(), 1e-300), t


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("crash")
    scene = tmp / "scene.toml"
    scene.write_text(SCENE)
    out = tmp / "reference"
    assert main(["run", str(scene), "-o", str(out)]) == 0
    return scene, out


def _kill_and_resume(scene, out, moment, n):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(ROOT / "tests/scripts/kill_at.py"), moment, str(n), "--", "run",
                           str(scene), "-o", str(out)], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == -signal.SIGKILL, (moment, n, proc.returncode, proc.stderr[-2000:])
    assert len(_rows(out)) < POINTS or moment == "replace", "killed after the end"
    assert main(["run", "--resume", str(out)]) == 0


@pytest.mark.parametrize("moment,n", [("savez", 3), ("replace", 13), ("xdmf", 4)])
def test_kill_then_resume(reference, tmp_path, moment, n):
    scene, ref = reference
    out = tmp_path / f"{moment}{n}"
    _kill_and_resume(scene, out, moment, n)
    _check_folder(out, ref)


@pytest.mark.slow
def test_kill_at_random_moments(reference, tmp_path):
    """Five seeded moments: a torn checkpoint write, two renames cut short, an uncommitted
    XDMF step, and a wall-clock kill -9 from outside."""
    scene, ref = reference
    rng = random.Random(12)
    moments = [("savez", rng.randint(1, POINTS - 1)), ("replace", rng.randint(5, 30)),
               ("replace", rng.randint(5, 30)), ("xdmf", rng.randint(1, POINTS - 1))]
    for moment, n in moments:
        out = tmp_path / f"{moment}{n}"
        _kill_and_resume(scene, out, moment, n)
        _check_folder(out, ref)
    out = tmp_path / "clock"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "fem_shells.cli", "run", str(scene), "-o", str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wanted = rng.randint(2, POINTS - 2)        # kill once that many points are on disk, plus a random delay
    while not ((out / "path.csv").exists() and len(_rows(out)) >= wanted):
        assert proc.poll() is None, "the run ended before it could be killed"
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 0.5))
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert main(["run", "--resume", str(out)]) == 0
    _check_folder(out, ref)
