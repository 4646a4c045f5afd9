"""Output at the edges: atomic files, results.json written as it grows, XDMF (and VTX) shapes.

Every file is written to a temporary name in its folder and renamed into
place, so a crash never leaves a half-written file. Only rank 0 writes.
"""
from __future__ import annotations

import fnmatch
import json
import logging
import math
import os
import re
import shutil
import tempfile
from pathlib import Path

from mpi4py import MPI
from rich.logging import RichHandler

# dolfinx (and compat, which imports it) only in the functions that write fields: results.json,
# logging and the output-folder policy load without it (io sits below every FEM layer).


def on_rank0(comm: MPI.Comm, action, *args):
    """Run ``action(*args)`` on rank 0 and share its outcome: an ``OSError`` there is
    raised on every rank (the others would otherwise wait for rank 0 forever).
    Returns the action's result on rank 0, None elsewhere."""
    result, error = None, None
    if comm.rank == 0:
        try:
            result = action(*args)
        except OSError as err:
            error = f"{type(err).__name__}: {err}"
    error = comm.bcast(error, root=0) if comm.size > 1 else error
    if error is not None:
        raise OSError(f"writing output failed on rank 0: {error}")
    return result


def write_text_atomic(path: str | Path, text: str, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """Write ``text`` to ``path`` on rank 0 via temp file + rename (an OSError reaches every rank)."""
    on_rank0(comm, _write_text, Path(path), text)


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=path.parent, prefix=f".{path.name}.", delete=False) as tmp:
        tmp.write(text)
        tmp.flush()
        os.fsync(tmp.fileno())
    try:
        os.chmod(tmp.name, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp.name, path)
    finally:
        if os.path.exists(tmp.name):
            os.unlink(tmp.name)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _jsonable(value):
    """NaN/inf become null (JSON has neither); numpy scalars become Python numbers."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json_atomic(path: str | Path, data: dict, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    write_text_atomic(path, json.dumps(_jsonable(data), indent=2) + "\n", comm)


class Results:
    """``results.json`` that is rewritten (atomically) after every update."""

    def __init__(self, path: str | Path, comm: MPI.Comm = MPI.COMM_WORLD, **initial):
        self.path, self.comm, self.data = Path(path), comm, dict(initial)
        self.flush()

    def __getitem__(self, key: str):
        return self.data[key]

    def __setitem__(self, key: str, value) -> None:
        self.data[key] = value
        self.flush()

    def flush(self) -> None:
        write_json_atomic(self.path, self.data, self.comm)


def write_xdmf(path: str | Path, mesh, functions, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """Mesh and functions (same degree as the geometry) to XDMF, the .xdmf/.h5 pair replaced as a pair.

    The pair is written under its final names into a fresh hidden folder beside
    ``path`` (the .xdmf names its .h5 by file name, so the reference stays right);
    then the old .xdmf is removed, the new .h5 moved in, and the new .xdmf moved in
    last.  A reader finding ``path`` therefore always finds the .h5 written with it
    (a crash in between leaves no .xdmf, never a new .h5 under an old .xdmf).
    """
    import dolfinx.io

    path = Path(path)
    made = on_rank0(comm, lambda: tempfile.mkdtemp(prefix=f".tmp-{path.stem}-", dir=path.parent))
    tmpdir = Path(comm.bcast(made, root=0) if comm.size > 1 else made)
    with dolfinx.io.XDMFFile(comm, str(tmpdir / path.name), "w") as f:
        f.write_mesh(mesh)
        for fn in functions:
            f.write_function(fn, 0.0)
    comm.barrier()
    on_rank0(comm, _swap_in_pair, tmpdir, path)


def _swap_in_pair(tmpdir: Path, path: Path) -> None:
    h5 = path.with_suffix(".h5")
    if path.exists():
        path.unlink()
    os.replace(tmpdir / h5.name, h5)
    os.replace(tmpdir / path.name, path)
    tmpdir.rmdir()


def append_series_step(path: str | Path, mesh, function, index: int, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """Time step ``index`` (t = index) of ``function`` into the XDMF time series ``path``, crash-safe.

    An HDF5 file open for writing is corrupt after a kill -9 (its metadata is
    cached), so the series is never appended in place: the committed pair is
    copied into a fresh hidden folder, the step appended there to a .h5 of its own
    name (``<stem>-<index>.h5``, which the copied .xdmf is made to name), the .h5
    moved in beside the old one, and moving the .xdmf in is the commit; the old .h5
    is removed after.  So at every moment ``path`` names a complete .h5 holding
    exactly its steps (:func:`series_steps` of them).  Index 0 starts a new series.
    """
    import dolfinx.io

    path = Path(path)
    stem = f"{path.stem}-{index:05d}"
    made = on_rank0(comm, lambda: _copy_series(path, stem, index))
    tmpdir, old_h5 = comm.bcast(made, root=0) if comm.size > 1 else made
    tmp = Path(tmpdir) / f"{stem}.xdmf"
    with dolfinx.io.XDMFFile(comm, str(tmp), "a" if index > 0 else "w") as f:
        if index == 0:
            f.write_mesh(mesh)
        f.write_function(function, float(index))
    comm.barrier()
    on_rank0(comm, _commit_series, Path(tmpdir), path, stem, old_h5)


def _series_h5(path: Path) -> str | None:
    """The .h5 file name that the series ``path`` names (None: no series)."""
    if not path.exists():
        return None
    found = re.search(r"([^\s>]+\.h5):", path.read_text())
    return found.group(1) if found else None


def series_steps(path: str | Path) -> int:
    """Number of committed time steps of the XDMF series ``path`` (0 when there is none)."""
    path = Path(path)
    return path.read_text().count("<Time Value") if path.exists() else 0


def _copy_series(path: Path, stem: str, index: int):
    tmpdir = Path(tempfile.mkdtemp(prefix=f".tmp-{path.stem}-", dir=path.parent))
    old_h5 = _series_h5(path) if index > 0 else None
    if index > 0:
        if old_h5 is None:
            raise OSError(f"{path}: no committed time series to append step {index} to")
        shutil.copyfile(path.parent / old_h5, tmpdir / f"{stem}.h5")
        (tmpdir / f"{stem}.xdmf").write_text(path.read_text().replace(f"{old_h5}:", f"{stem}.h5:"))
    return str(tmpdir), old_h5


def _commit_series(tmpdir: Path, path: Path, stem: str, old_h5: str | None) -> None:
    os.replace(tmpdir / f"{stem}.h5", path.parent / f"{stem}.h5")
    _fsync_dir(path.parent)
    os.replace(tmpdir / f"{stem}.xdmf", path)          # the commit
    _fsync_dir(path.parent)
    tmpdir.rmdir()
    for h5 in path.parent.glob(f"{path.stem}-*.h5"):   # older steps' files (and one a kill left)
        if h5.name != f"{stem}.h5":
            h5.unlink()


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_checkpoint(folder: str | Path, name: str, step: int, arrays: dict, meta: dict,
                     comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """A restart point of a continuation: ``NAME-checkpoint-RANK-STEP.npz`` of this rank's
    ``arrays`` (numpy arrays), then ``NAME-checkpoint.json`` of ``meta`` with ``step`` and
    ``ranks`` added (the json, written last and atomically, is the commit point), then this
    rank's older .npz files removed.  :func:`read_checkpoint` reads it back."""
    import numpy as np

    folder = Path(folder)
    target = folder / f"{name}-checkpoint-{comm.rank}-{step}.npz"
    tmp = target.with_name(f".{target.name}.tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, target)
    comm.barrier()
    write_json_atomic(folder / f"{name}-checkpoint.json", {**meta, "step": step, "ranks": comm.size}, comm)
    comm.barrier()
    for extra in folder.glob(f"{name}-checkpoint-{comm.rank}-*.npz"):
        if extra != target and extra.exists():
            extra.unlink()


def read_checkpoint(folder: str | Path, name: str, comm: MPI.Comm = MPI.COMM_WORLD):
    """(arrays, meta) of the committed checkpoint ``name`` in ``folder`` (:func:`write_checkpoint`),
    or None when there is none; ValueError when it was written by another number of ranks."""
    import numpy as np

    folder = Path(folder)
    path = folder / f"{name}-checkpoint.json"
    if not path.exists():
        return None
    meta = json.loads(path.read_text())
    if meta["ranks"] != comm.size:
        raise ValueError(f"--resume: the checkpoint was written by {meta['ranks']} ranks; "
                         f"resume with mpirun -n {meta['ranks']}")
    return dict(np.load(folder / f"{name}-checkpoint-{comm.rank}-{meta['step']}.npz")), meta


def remove_checkpoint(folder: str | Path, name: str, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """Remove the checkpoint files of ``name`` (a run that starts afresh)."""
    if comm.rank == 0:
        for old in Path(folder).glob(f"{name}-checkpoint*"):
            old.unlink()
    comm.barrier()


def remove_temporaries(folder: str | Path, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """Remove the hidden temporary files and folders that a killed run left in ``folder``
    (the names of atomic writes not yet renamed: never a committed file)."""
    def remove():
        for pattern in (p for p in OUTPUT_PATTERNS if p.startswith(".")):
            for item in Path(folder).glob(pattern):
                shutil.rmtree(item) if item.is_dir() else item.unlink()
    on_rank0(comm, remove)


#: What a fem-shells run writes into its folder (patterns, top level); a stage that
#: writes other names adds them here so that a rerun into the folder removes them.
OUTPUT_PATTERNS = ["results.json", "scene.toml", "log.txt", "*.xdmf", "*.h5", "*.csv", "*.png", "*.bp",
                   "*-checkpoint.json", "*-checkpoint-*.npz", ".*.tmp.npz",
                   ".tmp-*", ".results.json.*", ".scene.toml.*", ".*-checkpoint.json.*"]


#: a sweep's own files in a point's folder (fem_shells.sweep): left alone, neither refused nor removed
SWEEP_POINT_FILES = ("console.txt", "point.json", "error.txt")


class OutputFolderError(ValueError):
    """The output folder holds files that are not a previous fem-shells output."""


def is_previous_output(folder: Path) -> bool:
    """A folder fem-shells wrote: scene.toml and a results.json holding "computed"."""
    try:
        data = json.loads((folder / "results.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "computed" in data and (folder / "scene.toml").is_file()


def prepare_output_folder(folder: str | Path, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """Make ``folder`` ready for a new run, so that no file of an earlier run is mixed in.

    Missing or empty: created.  A previous fem-shells output: its files
    (``OUTPUT_PATTERNS``) are removed first.  Anything else (a non-empty folder that
    fem-shells did not write, or one with other files besides) is refused with
    :class:`OutputFolderError` before anything is written.
    """
    folder = Path(folder)

    def prepare():
        if folder.exists() and not folder.is_dir():
            return f"-o {folder}: exists and is not a folder; give a folder for the results"
        entries = sorted(e for e in folder.iterdir() if e.name not in SWEEP_POINT_FILES) if folder.is_dir() else []
        if entries:
            ours = [e for e in entries if any(fnmatch.fnmatch(e.name, pat) for pat in OUTPUT_PATTERNS)]
            others = [e.name for e in entries if e not in ours]
            if not is_previous_output(folder) or others:
                shown = ", ".join(others[:5]) or ", ".join(e.name for e in entries[:5])
                return (f"-o {folder}: the folder is not empty and is not a previous fem-shells output "
                        f"({shown}{', ...' if len(others or entries) > 5 else ''}); give an empty or new folder")
            for entry in ours:
                shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
        folder.mkdir(parents=True, exist_ok=True)
        return None

    refusal = on_rank0(comm, prepare)
    refusal = comm.bcast(refusal, root=0) if comm.size > 1 else refusal
    if refusal:
        raise OutputFolderError(refusal)


def write_fields(path: str | Path, mesh, functions, comm: MPI.Comm = MPI.COMM_WORLD) -> list[Path]:
    """Fields for ParaView and for ``fem-shells spectrum --shape``: XDMF at ``path`` (always:
    meshio reads it back) and, where dolfinx has ADIOS2, VTX in ``path`` with suffix ``.bp``
    (a folder; keeps the P2 fields exact instead of XDMF's geometry-degree copy). Returns the
    paths written. Both atomically: written under temporary names and renamed."""
    from fem_shells import compat

    path = Path(path)
    write_xdmf(path, mesh, functions, comm)
    written = [path]
    if compat.HAS_VTX:
        bp = path.with_suffix(".bp")
        tmp = bp.with_name(f".tmp-{bp.name}")
        compat.write_vtx(tmp, functions, comm)
        comm.barrier()
        if comm.rank == 0:
            if bp.exists():
                shutil.rmtree(bp)
            os.replace(tmp, bp)
        comm.barrier()
        written.append(bp)
    return written


def write_shape(out: Path, model) -> list[Path]:
    """``out/shape.xdmf`` (+ ``shape.bp`` with ADIOS2): the reference mesh and the P2 field
    "displacement" of ``model`` (a ShellModel; warp by it in ParaView) -- a run's final
    state, or the last converged one of a failed run."""
    u = model.displacement()
    u.name = "displacement"
    return write_fields(Path(out) / "shape.xdmf", model.mesh, [u], model.comm)


def quiet_jit_logging() -> None:
    """No compiler command lines on a cold JIT cache unless FEM_SHELLS_JIT_LOG=1.

    ffcx puts a stderr handler on the root logger (``logging.basicConfig()`` at import) and
    cffi's build sets the root level to INFO (distutils' ``set_verbosity(1)``) for every
    compile, so each gcc command line reached the console; the root handlers' own level
    (which nothing resets) is raised to WARNING instead."""
    root = logging.getLogger()
    if not root.handlers:
        logging.basicConfig()             # the handler ffcx would add, made here (ffcx's call is then a no-op)
    if os.environ.get("FEM_SHELLS_JIT_LOG") != "1":
        for handler in root.handlers:
            handler.setLevel(logging.WARNING)


def setup_logging(log_file: str | Path | None, comm: MPI.Comm = MPI.COMM_WORLD) -> logging.Logger:
    """The ``fem_shells`` logger: console (rich) and ``log_file`` on rank 0, silent elsewhere."""
    logger = logging.getLogger("fem_shells")
    logger.handlers.clear()
    logger.propagate = False
    logging.getLogger().setLevel(logging.WARNING)  # quiet ffcx's JIT chatter on the root logger
    quiet_jit_logging()
    if comm.rank != 0:
        logger.addHandler(logging.NullHandler())
        return logger
    logger.setLevel(logging.INFO)
    logger.addHandler(RichHandler(show_path=False, show_time=False))
    if log_file is not None:
        handler = logging.FileHandler(log_file, mode="w")
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        logger.addHandler(handler)
    return logger
