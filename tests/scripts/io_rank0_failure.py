"""Under mpirun -n 2: an OSError while rank 0 writes reaches every rank (none waits forever)."""
import sys
import tempfile
from pathlib import Path

from mpi4py import MPI

from fem_shells import io

comm = MPI.COMM_WORLD
if comm.rank == 0:
    def refuse(path, text):
        raise PermissionError(13, "Permission denied", str(path))
    io._write_text = refuse
folder = Path(comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None))
try:
    io.write_text_atomic(folder / "results.json", "{}", comm)
    outcome = "no error"
except OSError as err:
    outcome = f"OSError: {err}"
outcomes = comm.gather(outcome)   # without the broadcast rank 1 would wait here alone, rank 0 gone
if comm.rank == 0:                  # one writer: mpirun may join lines printed by two ranks
    for rank, text in enumerate(outcomes):
        print(f"rank {rank}: {text}", flush=True)
sys.exit(0)
