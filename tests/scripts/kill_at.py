"""Run ``fem-shells ARGS...`` and SIGKILL the process itself at a chosen moment (crash tests).

    python tests/scripts/kill_at.py MOMENT N -- fem-shells-args...

MOMENT is where the N-th occurrence (counted from 1) kills the process, as kill -9 would
there: ``replace`` (just before the N-th os.replace, i.e. with a finished temp file whose
rename has not happened: the middle of an atomic write, of a checkpoint or of results.json),
``savez`` (half way through writing the N-th checkpoint array file), ``xdmf`` (just after the
N-th XDMF time step was written, before the checkpoint of that point). Only test code patches
these; the program under test is unchanged.
"""
import os
import signal
import sys


def _kill():
    os.kill(os.getpid(), signal.SIGKILL)


def main():
    moment, n = sys.argv[1], int(sys.argv[2])
    args = sys.argv[sys.argv.index("--") + 1:]
    count = [0]

    def hit():
        count[0] += 1
        return count[0] == n

    if moment == "replace":
        real = os.replace

        def replace(src, dst, *a, **kw):
            if hit():
                _kill()
            return real(src, dst, *a, **kw)
        os.replace = replace
    elif moment == "savez":
        import numpy as np
        real = np.savez

        def savez(file, **arrays):
            if hit():
                with open(file, "wb") as f:    # a torn write: half of the real file's bytes
                    real(f, **arrays)
                    f.flush()
                    f.truncate(max(f.tell() // 2, 1))
                _kill()
            return real(file, **arrays)
        np.savez = savez
    elif moment == "xdmf":
        import dolfinx.io
        real = dolfinx.io.XDMFFile.write_function

        def write_function(self, *a, **kw):
            out = real(self, *a, **kw)
            if hit():
                _kill()
            return out
        dolfinx.io.XDMFFile.write_function = write_function
    else:
        raise SystemExit(f"unknown moment {moment!r}")
    from fem_shells.cli import main as cli
    sys.exit(cli(args))


if __name__ == "__main__":
    main()
