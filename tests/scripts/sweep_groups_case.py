"""Under mpirun -n 2: the sweep's groups engine when the other group ends before rank 0's
point does (its record and its "done" message both wait for rank 0's next drain).

A fake run_point stands in for the scene: rank 0 runs points a and c, 1 s each, rank 1
point b at once; by rank 0's drain after c both of rank 1's messages are there. Rank 0
must write the three records and return. Prints "written a b c" on rank 0."""
import time

from mpi4py import MPI

from fem_shells import sweep

comm = MPI.COMM_WORLD


def fake_run_point(point, out, petsc_options, group, worker=""):
    time.sleep(1.0 if comm.rank == 0 else 0.0)
    return {"id": point, "status": "done", "elapsed_s": 0.0}


class Writer:
    def __init__(self):
        self.ids = []

    def append(self, record):
        self.ids.append(record["id"])


class Say:
    def point(self, record, k, n):
        pass


sweep.run_point = fake_run_point
writer = Writer()
sweep._run_groups(["a", "b", "c"], None, (), 1, writer, Say(), comm)
comm.barrier()
if comm.rank == 0:
    print("written", *sorted(writer.ids))
