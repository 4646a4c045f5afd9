"""Sweeps: one whole scene run per point of a Cartesian product of overrides.

    fem-shells sweep SCENE --vary 'shell.fvk=logspace(2,4,5)' --vary defects.core=0.05,0.1 \
        [-o DIR] [-j N] [--ranks-per-point K] [--set k=v ...] [-- PETSc options]

Grammar of ``--vary KEY=VALUES`` (KEY a dotted scene key, as for ``--set``)::

    VALUES := ITEM ("," ITEM)*
    ITEM   := a TOML value (1e3, 0.05, "koiter", true) or a bare word (koiter)
            | linspace(a, b, n)    n values from a to b, both ends included
            | logspace(a, b, n)    n values 10^a ... 10^b, both ends included

Every point is :func:`fem_shells.run.run_scene` with the overrides, in
``DIR/points/<id>/``; the id is made of the point's resolved values, so it does
not depend on the order of the ``--vary`` options or on how a number was spelt.
When a point ends, ``DIR/points/<id>/point.json`` (status, reason, class) is
written atomically and one line is appended to ``DIR/sweep.csv`` by a single
writer; a rerun skips the points that have a ``point.json`` and a complete
run beside it. A failing point is recorded and the sweep goes on.

Engines (docs/sweeps.md): under ``mpirun -n N`` COMM_WORLD splits into N/K groups
of K ranks, group g runs points g, g + N/K, ... (static round-robin); locally
``-j N`` runs points in a pool of N spawned (fresh) interpreters.
"""
from __future__ import annotations

import csv
import datetime
import hashlib
import io as _io
import itertools
import json
import logging
import multiprocessing
import os
import re
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import meshio
import numpy as np
from mpi4py import MPI
from rich.console import Console

from fem_shells import io
from fem_shells.failure import SolverFailure
from fem_shells.io.plots import phase_diagram
from fem_shells.options import check_petsc_options, petsc_options_dict
from fem_shells.run import run_scene
from fem_shells.scene import Scene, SceneError, load_scene, to_toml
from fem_shells.shapes import classify
from fem_shells.shapes.spectroscopy import shape_spectrum_from_file

_RANGE = re.compile(r"^(linspace|logspace)\((.*)\)$")
STATUSES = ("ok", "failed", "refused", "error")
"""ok: the run finished; failed: a solver gave up (exit status 3 of ``run``); refused: the
scene asks for what this version cannot run; error: anything else (traceback in point.json)."""

CSV_OUTCOMES = ("class", "solid", "asphericity", "dominant_l", "pattern", "W", "fvk", "aspect_ratio",
                "lattice_ratio", "pressure", "p_over_pc", "volume_ratio", "buckling_l", "buckling_p_over_pc",
                "knockdown", "knockdown_type", "knockdown_l", "knockdown_volume_ratio",
                "probe_force_max", "probe_barrier", "probe_stop",
                "elapsed_s", "finished", "worker", "reason")


# --------------------------------------------------------------------------
# The grammar and the product
# --------------------------------------------------------------------------

def _split_items(text: str) -> list[str]:
    """Split at commas outside parentheses and brackets."""
    items, depth, start = [], 0, 0
    for i, c in enumerate(text):
        depth += c in "([{"
        depth -= c in ")]}"
        if c == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [s.strip() for s in items]


def _range_values(key: str, item: str) -> list[str]:
    kind, args = _RANGE.match(item).groups()
    parts = [s.strip() for s in args.split(",")]
    usage = f"--vary {key}: {item!r}: expected {kind}(a, b, n) with numbers a, b and an integer n >= 1"
    if len(parts) != 3:
        raise SceneError(usage)
    try:
        a, b = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise SceneError(usage) from None
    if n < 1 or not (np.isfinite(a) and np.isfinite(b)):
        raise SceneError(usage)
    values = np.linspace(a, b, n) if kind == "linspace" else np.logspace(a, b, n)
    return [repr(float(v)) for v in values]


def parse_vary(text: str) -> tuple[str, list[str]]:
    """``"shell.fvk=10,logspace(2,3,2)"`` → ``("shell.fvk", ["10", "100.0", "1000.0"])`` (TOML texts)."""
    if "=" not in text:
        raise SceneError(f"--vary {text!r}: expected KEY=VALUES, e.g. shell.fvk=10,100 or shell.fvk=logspace(1,3,3)")
    key, values = (s.strip() for s in text.split("=", 1))
    if "." not in key or key.startswith(".") or key.endswith("."):
        raise SceneError(f"--vary {key!r}: name the section too, e.g. shell.{key.strip('.')}")
    out = []
    for item in _split_items(values):
        if not item:
            raise SceneError(f"--vary {key}: empty value in {values!r}; give values separated by commas")
        if _RANGE.match(item):
            out += _range_values(key, item)
        elif item.split("(")[0] in ("linspace", "logspace") or item.endswith(")"):
            raise SceneError(f"--vary {key}: {item!r}: expected linspace(a, b, n) or logspace(a, b, n)")
        else:
            out.append(item)
    return key, list(dict.fromkeys(out))


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its id, the resolved values of the varied keys, its scene."""

    id: str
    values: dict
    scene: Scene


def point_id(values: dict) -> str:
    """A folder name from the resolved values, keys sorted: ``defects.core=0.05,shell.fvk=100.0``.

    Numbers are written with ``repr`` of the resolved float (100 and 100.0 give the same id); a
    name longer than 100 characters or with characters outside ``[A-Za-z0-9._=+,-]`` is cut and
    followed by a hash of the values, so that ids stay unique."""
    text = ",".join(f"{k}={v!r}" if not isinstance(v, str) else f"{k}={v}" for k, v in sorted(values.items()))
    safe = re.sub(r"[^A-Za-z0-9._=+,-]", "_", text)
    if safe != text or len(safe) > 100:
        digest = hashlib.sha1(json.dumps(sorted(values.items())).encode()).hexdigest()[:10]
        safe = f"{safe[:80]}-{digest}"
    return safe


def expand(scene_path, sets=(), varies=()) -> list[Point]:
    """Every point of the product of ``varies`` (``--vary`` texts) over the scene with ``sets``.

    All points are resolved (and refused, naming the field) before anything is run."""
    if not varies:
        raise SceneError("--vary: give at least one KEY=VALUES")
    axes = [parse_vary(v) for v in varies]
    keys = [k for k, _ in axes]
    for key in keys:
        if keys.count(key) > 1:
            raise SceneError(f"--vary {key}: given twice; put all its values in one --vary")
        if any(s.split("=", 1)[0].strip() == key for s in sets):
            raise SceneError(f"--vary {key}: also given by --set; drop one of them")
    points, seen = [], {}
    for combo in itertools.product(*(values for _, values in axes)):
        given = [f"{k}={v}" for k, v in zip(keys, combo)]
        try:
            scene = load_scene(scene_path, [*sets, *given])
        except SceneError as err:
            if not scene_path or Path(scene_path).is_file():
                raise SceneError(f"--vary point {', '.join(given)}: {err}") from None
            raise
        values = {k: scene.value(k) for k in keys}
        pid = point_id(values)
        if pid in seen:
            raise SceneError(f"--vary: {', '.join(given)} and {seen[pid]} are the same point after resolution")
        seen[pid] = ", ".join(given)
        points.append(Point(pid, values, scene))
    return points


# --------------------------------------------------------------------------
# One point
# --------------------------------------------------------------------------

def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


@contextmanager
def _console_to(path: Path | None):
    """The run's console output into ``path`` (or nowhere): rich's log and progress, and the
    root logger's stream handlers (ffcx's import binds one to stderr; the JIT's compiler lines)."""
    with open(path if path is not None else os.devnull, "w") as f, redirect_stdout(f), redirect_stderr(f):
        def streams():      # not FileHandler: a file stays a file
            return [h for h in logging.getLogger().handlers if type(h) is logging.StreamHandler]
        before = {h: h.stream for h in streams()}
        for h in before:
            h.stream = f    # not setStream, which flushes the old stream: it may be an earlier point's
        try:                # closed console (a handler made during that point, bound to it)
            yield
        finally:
            for h in streams():     # a handler made during this point is bound to f: to stderr
                if h.stream is f:
                    h.stream = before.get(h, sys.__stderr__)


def run_point(point: Point, out: Path, petsc_options=(), comm: MPI.Comm = MPI.COMM_SELF,
              worker: str = "") -> dict | None:
    """Run one point with ``run_scene`` on ``comm``; write and return its record (rank 0 of ``comm``).

    Never raises for a failing run: the record's ``status`` and ``reason`` say what happened."""
    folder = Path(out) / "points" / point.id
    if comm.rank == 0:
        folder.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    started, t0 = _now(), time.perf_counter()
    status, reason = "ok", ""
    try:
        with _console_to(folder / "console.txt" if comm.rank == 0 else None):
            run_scene(point.scene, folder, petsc_options, comm)
    except SolverFailure as err:
        status, reason = "failed", str(err)
    except SceneError as err:
        status, reason = "refused", str(err)
    except Exception as err:  # noqa: BLE001 - a point's crash must not stop the sweep
        status, reason = "error", f"{type(err).__name__}: {err}"
        if comm.rank == 0:
            (folder / "error.txt").write_text(traceback.format_exc())
    if comm.rank != 0:
        return None
    results = _read_json(folder / "results.json") or {}
    record = {"id": point.id, "values": point.values, "status": status, "reason": reason,
              "started": started, "finished": _now(), "elapsed_s": time.perf_counter() - t0,
              "worker": worker, **_outcomes(point.scene, results)}
    if status == "ok":
        record.update(_classification(folder))
    io.write_json_atomic(folder / "point.json", record, MPI.COMM_SELF)
    return record


def _outcomes(scene: Scene, results: dict) -> dict:
    """The numbers a phase diagram reads: γ, h/R, R/a, the equilibrium, the lowest buckling level,
    the knockdown (p_max/p_c, its type, l and V/V0), the probe's F_max, barrier and end."""
    derived = scene.derived()
    pc = derived["p_c_classical"]
    out = {k: derived[k] for k in ("fvk", "aspect_ratio", "lattice_ratio")}
    eq = results.get("equilibrium")
    if eq:
        out.update(pressure=eq["pressure"], p_over_pc=eq["pressure"] / pc, volume_ratio=eq["volume_ratio"])
    modes = (results.get("buckling") or {}).get("modes")
    if modes:
        out.update(buckling_l=modes[0]["l"], buckling_p_over_pc=modes[0]["pressure"] / pc)
    kd = results.get("knockdown")
    if kd and kd.get("found"):
        out.update(knockdown=kd["ratio"], knockdown_type=kd["type"], knockdown_l=kd["l"],
                   knockdown_volume_ratio=kd["volume_ratio"])
    probe = results.get("probe")
    if probe:
        out.update(probe_force_max=probe["force_max"], probe_barrier=probe.get("barrier", ""), probe_stop=probe["stop"])
    return out


def _classification(folder: Path) -> dict:
    """Class of the final shape (``shape.xdmf``) by :func:`fem_shells.shapes.classify.classify`."""
    if not (folder / "shape.xdmf").exists():
        return {"class": "", "reason": "no shape.xdmf (output.xdmf = false): not classified"}
    try:
        spectrum = shape_spectrum_from_file(folder, lmax=classify.LMAX, estimator="surface")
    except (OSError, ValueError, KeyError, IndexError, meshio.ReadError) as err:
        return {"class": "", "reason": f"shape.xdmf unreadable ({type(err).__name__}: {err}): not classified"}
    return classify.classify(spectrum["Q"], spectrum["W"])


def _pool_task(point: Point, out: str, petsc_options) -> dict:
    """A ``-j`` worker: a fresh interpreter, one rank (COMM_SELF)."""
    return run_point(point, Path(out), petsc_options, MPI.COMM_SELF, worker=f"pid {os.getpid()}")


# --------------------------------------------------------------------------
# What is done, and the one writer
# --------------------------------------------------------------------------

def is_done(point: Point, out: Path, retry_failed: bool = False) -> bool:
    """A point is done when its ``point.json`` and ``results.json`` are there and its
    ``scene.toml`` is this point's scene (a changed base scene reruns it); a failed point
    counts as done unless ``retry_failed`` (a refused one computed nothing: no results.json)."""
    folder = Path(out) / "points" / point.id
    record = _read_json(folder / "point.json")
    if not record or _read_json(folder / "results.json") is None:
        return False
    try:
        if (folder / "scene.toml").read_text() != to_toml(point.scene):
            return False
    except OSError:
        return False
    return record.get("status") == "ok" or (record.get("status") in STATUSES and not retry_failed)


class CsvWriter:
    """``sweep.csv``: a header, then one line per finished point, each appended with one
    ``write`` to a file opened O_APPEND and fsync'ed (a line is there whole or not at all).
    A rerun appends lines for the points it runs; the last line of an id is its latest state."""

    def __init__(self, path: Path, keys: list[str]):
        self.path, self.columns = Path(path), ["id", "status", *keys, *CSV_OUTCOMES]
        header = self._line(dict(zip(self.columns, self.columns)))
        if self.path.exists() and self.path.stat().st_size:
            first = self.path.read_text().splitlines()[0] + "\n"
            if first != header:
                raise SceneError(f"-o {self.path.parent}: its sweep.csv has the columns {first.strip()!r}, "
                                 "from a sweep over other keys; give another -o")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._append(header)

    def ids(self) -> set:
        with open(self.path, newline="") as f:
            return {row["id"] for row in csv.DictReader(f)}

    def _line(self, row: dict) -> str:
        buf = _io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([_cell(row.get(c, "")) for c in self.columns])
        return buf.getvalue()

    def _append(self, text: str) -> None:
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            os.write(fd, text.encode())
            os.fsync(fd)
        finally:
            os.close(fd)

    def append(self, record: dict) -> None:
        self._append(self._line({**record, **record.get("values", {})}))


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value).replace("\n", " ")


# --------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------

def run_sweep(points: list[Point], out, petsc_options=(), jobs: int = 1, ranks_per_point: int = 1,
              retry_failed: bool = False, plot_axes=None, comm: MPI.Comm = MPI.COMM_WORLD) -> list | None:
    """Run every point not yet done; return all points' records on rank 0 (None elsewhere).

    ``jobs`` > 1: a pool of spawned interpreters (one rank each; refused under mpirun).
    Under MPI: groups of ``ranks_per_point`` ranks, points dealt round-robin to the groups.
    ``plot_axes``: (x, y[, label]) of ``DIR/phase_diagram.png`` (default: the first two
    varied keys), False for no plot."""
    out = Path(out)
    if jobs < 1:
        raise SceneError(f"-j {jobs}: give a number of local workers >= 1")
    if jobs > 1 and comm.size > 1:
        raise SceneError(f"-j {jobs}: under mpirun ({comm.size} ranks) the ranks are the workers; drop -j")
    if ranks_per_point < 1 or comm.size % ranks_per_point:
        raise SceneError(f"--ranks-per-point {ranks_per_point}: must be >= 1 and divide the {comm.size} ranks")
    if out.exists() and not out.is_dir():
        raise SceneError(f"-o {out}: exists and is not a folder; give a folder for the sweep")
    check_petsc_options(petsc_options_dict(petsc_options))
    keys = list(points[0].values)
    say = _Reporter(comm)

    todo, writer = None, None
    if comm.rank == 0:
        try:
            writer = CsvWriter(out / "sweep.csv", keys)
        except SceneError as err:
            todo = err
        else:
            io.write_json_atomic(out / "sweep.json", {"keys": keys, "points": [p.id for p in points]},
                                 MPI.COMM_SELF)
            done = [p for p in points if is_done(p, out, retry_failed)]
            listed = writer.ids()
            for p in done:  # a record whose line was lost (the sweep died between the two) is listed again
                if p.id not in listed:
                    writer.append(_read_json(out / "points" / p.id / "point.json"))
            done_ids = {p.id for p in done}
            todo = [p.id for p in points if p.id not in done_ids]
            say(f"sweep: {len(points)} points, {len(done)} done before, {len(todo)} to run "
                f"({_engine(comm, jobs, ranks_per_point)}) → {out}")
    todo = comm.bcast(todo, root=0)
    if isinstance(todo, SceneError):  # refused on rank 0: every rank exits 2
        raise todo
    by_id = {p.id: p for p in points}
    todo = [by_id[i] for i in todo]

    if jobs > 1:
        _run_pool(todo, out, petsc_options, jobs, writer, say)
    else:
        _run_groups(todo, out, petsc_options, ranks_per_point, writer, say, comm)
    comm.barrier()
    if comm.rank != 0:
        return None
    records = [_read_json(out / "points" / p.id / "point.json") or {"id": p.id, "status": "missing"}
               for p in points]
    counts = {s: sum(r["status"] == s for r in records) for s in STATUSES}
    classes = {c: sum(r.get("class") == c for r in records) for c in ("spherical", "polyhedral", "buckled")}
    say("sweep: " + ", ".join(f"{n} {s}" for s, n in counts.items() if n)
        + " | " + ", ".join(f"{n} {c}" for c, n in classes.items() if n))
    if plot_axes is not False:
        x, y, label = (list(plot_axes or keys[:2]) + [None, None])[:3]
        png = phase_diagram(records, x, y, out / "phase_diagram.png", label=label,
                            title=f"{len(points)} points")
        say(f"sweep: phase diagram {png}, table {out / 'sweep.csv'}")
    return records


def _engine(comm, jobs, k) -> str:
    if jobs > 1:
        return f"{jobs} local workers"
    if comm.size > 1:
        n = comm.size // k
        return f"{n} group{'s' * (n > 1)} of {k} MPI rank{'s' * (k > 1)}"
    return "serial"


class _Reporter:
    """One line per event on rank 0's stdout (the sweep's progress)."""

    def __init__(self, comm):
        self.console = Console(file=sys.stdout, highlight=False, soft_wrap=True) if comm.rank == 0 else None

    def __call__(self, text: str) -> None:
        if self.console is not None:
            self.console.print(text, markup=False)

    def point(self, record: dict, k: int, n: int) -> None:
        what = record.get("class") or record.get("reason", "").split(";")[0][:160]
        self(f"[{k}/{n}] {record['id']}: {record['status']}, {what} ({record['elapsed_s']:.1f} s)")


def _run_pool(todo, out, petsc_options, jobs, writer, say) -> None:
    """``-j N``: a ProcessPoolExecutor of spawned interpreters; this process is the writer."""
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(_pool_task, p, str(out), list(petsc_options)): p for p in todo}
        for k, future in enumerate(as_completed(futures), 1):
            p = futures[future]
            try:
                record = future.result()
            except BrokenProcessPool as err:  # a worker died (signal, out of memory): record it, go on
                record = {"id": p.id, "values": p.values, "status": "error", "elapsed_s": 0.0,
                          "reason": f"worker process died: {err}", "finished": _now()}
                io.write_json_atomic(out / "points" / p.id / "point.json", record, MPI.COMM_SELF)
            writer.append(record)
            say.point(record, k, len(todo))


_RECORD, _GROUP_DONE = 1, 2


def _run_groups(todo, out, petsc_options, k, writer, say, comm) -> None:
    """Groups of ``k`` ranks, points dealt round-robin; group leaders send their records to
    rank 0 (the writer), which appends them between its own points and at the end."""
    ngroups = comm.size // k
    group = comm.Split(comm.rank // k, comm.rank)
    messages = comm.Dup()  # the sweep's own messages cannot meet PETSc's or dolfinx's
    leader = group.rank == 0
    written = [0]
    groups_done = [0]   # "done" messages received so far, by any drain (one per other group)
    pending = []

    def write(record):
        written[0] += 1
        writer.append(record)
        say.point(record, written[0], len(todo))

    def drain(block_until_groups_done=False):
        """Write the records that have arrived; blocking: until every other group is done."""
        while not (block_until_groups_done and groups_done[0] == ngroups - 1):
            status = MPI.Status()
            if not block_until_groups_done and not messages.iprobe(MPI.ANY_SOURCE, MPI.ANY_TAG, status):
                return
            record = messages.recv(source=MPI.ANY_SOURCE, tag=MPI.ANY_TAG, status=status)
            if status.Get_tag() == _RECORD:
                write(record)
            else:
                groups_done[0] += 1

    try:
        for p in todo[comm.rank // k::ngroups]:
            record = run_point(p, out, petsc_options, group, worker=f"rank {comm.rank}" if k == 1 else f"ranks {comm.rank}-{comm.rank + k - 1}")
            if leader and comm.rank == 0:
                write(record)
                drain()
            elif leader:
                pending.append(messages.isend(record, dest=0, tag=_RECORD))
        if comm.rank == 0:
            if ngroups > 1:
                drain(block_until_groups_done=True)
        elif leader:
            pending.append(messages.isend(None, dest=0, tag=_GROUP_DONE))
        MPI.Request.waitall(pending)
    finally:
        messages.Free()
        group.Free()
