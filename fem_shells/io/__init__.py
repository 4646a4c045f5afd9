"""Output at the edges: atomic files, results.json written as it grows, XDMF (and VTX) shapes.

Every file is written to a temporary name in its folder and renamed into
place, so a crash never leaves a half-written file. Only rank 0 writes.
"""
from __future__ import annotations

import json
import logging
import math
import os
import tempfile
from pathlib import Path

from mpi4py import MPI


def write_text_atomic(path: str | Path, text: str, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """Write ``text`` to ``path`` on rank 0 via temp file + rename."""
    if comm.rank != 0:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=path.parent, prefix=f".{path.name}.", delete=False) as tmp:
        tmp.write(text)
        tmp.flush()
        os.fsync(tmp.fileno())
    os.chmod(tmp.name, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
    os.replace(tmp.name, path)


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
    """Mesh and functions (same degree as the geometry) to XDMF, atomically.

    The .xdmf and its .h5 are written under temporary names and renamed.
    """
    import dolfinx.io

    path = Path(path)
    tmp = path.with_name(f".tmp-{path.name}")
    with dolfinx.io.XDMFFile(comm, str(tmp), "w") as f:
        f.write_mesh(mesh)
        for fn in functions:
            f.write_function(fn, 0.0)
    comm.barrier()
    if comm.rank == 0:
        text = tmp.read_text().replace(tmp.with_suffix(".h5").name, path.with_suffix(".h5").name)
        os.replace(tmp.with_suffix(".h5"), path.with_suffix(".h5"))
        write_text_atomic(path, text, MPI.COMM_SELF)
        tmp.unlink()
    comm.barrier()


def write_fields(path: str | Path, mesh, functions, comm: MPI.Comm = MPI.COMM_WORLD) -> list[Path]:
    """Fields for ParaView and for ``fem-shells spectrum --shape``: XDMF at ``path`` (always:
    meshio reads it back) and, where dolfinx has ADIOS2, VTX in ``path`` with suffix ``.bp``
    (a folder; keeps the P2 fields exact instead of XDMF's geometry-degree copy). Returns the
    paths written. Both atomically: written under temporary names and renamed."""
    import shutil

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


def setup_logging(log_file: str | Path | None, comm: MPI.Comm = MPI.COMM_WORLD) -> logging.Logger:
    """The ``fem_shells`` logger: console (rich) and ``log_file`` on rank 0, silent elsewhere."""
    logger = logging.getLogger("fem_shells")
    logger.handlers.clear()
    logger.propagate = False
    logging.getLogger().setLevel(logging.WARNING)  # quiet ffcx's JIT chatter on the root logger
    if comm.rank != 0:
        logger.addHandler(logging.NullHandler())
        return logger
    from rich.logging import RichHandler

    logger.setLevel(logging.INFO)
    logger.addHandler(RichHandler(show_path=False, show_time=False))
    if log_file is not None:
        handler = logging.FileHandler(log_file, mode="w")
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        logger.addHandler(handler)
    return logger
