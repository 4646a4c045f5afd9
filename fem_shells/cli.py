"""The ``fem-shells`` command: check a scene, run it, read shape spectra.

    fem-shells check SCENE [--set k=v ...]
    fem-shells run SCENE [-o DIR] [--set k=v ...] [-- PETSc options]
    fem-shells run --resume DIR        (continue a killed path from its checkpoint)
    fem-shells sweep SCENE --vary k=v1,v2 [--vary ...] [-o DIR] [-j N] [-- PETSc options]
    fem-shells spectrum (--solid NAME | --shape FILE) [--estimator E] [--lmax L]
    fem-shells schema            (print docs/scenes.md)

Bad input exits with status 2 and a one-line message naming the field.
A solver failure exits with status 3 after writing what was computed.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# Imported where a command needs them, not here: run, sweep and failure (mpi4py, and through
# run dolfinx: seconds), meshio, and the shapes package, so that `fem-shells check` and
# `fem-shells schema` load only the dolfinx-free scene module (tests/test_architecture.py).
from fem_shells.scene import LMAX_LIMIT, SceneError, load_scene, schema_markdown, to_toml

EXIT_BAD_INPUT = 2
EXIT_SOLVER_FAILED = 3


class _Parser(argparse.ArgumentParser):
    """argparse with its error on one line (arguments may hold newlines)."""

    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {_one_line(message)}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="fem-shells", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text in (("check", "validate a scene and print derived numbers"),
                       ("run", "run the analyses a scene asks for")):
        p = sub.add_parser(name, help=text)
        p.add_argument("scene", nargs="?" if name == "run" else None, help="scene TOML file")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a key by its dotted name, e.g. shell.young=2.0")
        if name == "run":
            p.add_argument("-o", "--output", default=None, help="results folder (default results/<scene name>)")
            p.add_argument("--resume", metavar="DIR", default=None,
                           help="continue the killed run in DIR (its scene.toml) from its last path checkpoint")
    sw = sub.add_parser("sweep", help="run a scene at every point of a product of values (docs/sweeps.md)")
    sw.add_argument("scene", help="scene TOML file")
    sw.add_argument("--vary", action="append", default=[], metavar="KEY=VALUES", required=True,
                    help="values of a key: 10,100 or linspace(a,b,n) or logspace(a,b,n) (10^a..10^b)")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as for run")
    sw.add_argument("-o", "--output", default=None, help="sweep folder (default results/<scene name>-sweep)")
    sw.add_argument("-j", "--jobs", type=int, default=1, help="local worker processes (not under mpirun)")
    sw.add_argument("--ranks-per-point", type=int, default=1, metavar="K",
                    help="under mpirun: MPI ranks that run each point together")
    sw.add_argument("--retry-failed", action="store_true", help="rerun points recorded as failed")
    sw.add_argument("--plot", default=None, metavar="X,Y[,LABEL]",
                    help="axes (varied keys or fvk, aspect_ratio, lattice_ratio, ...) of phase_diagram.png")
    sp = sub.add_parser("spectrum", help="Q_l and W_l of an ideal solid or of a computed shape")
    what = sp.add_mutually_exclusive_group(required=True)
    what.add_argument("--solid", choices=("icosahedron", "dodecahedron", "cube", "octahedron", "tetrahedron"))
    what.add_argument("--shape", help="XDMF file or results folder")
    sp.add_argument("--estimator", choices=("surface", "vertex"), default="surface")
    sp.add_argument("--lmax", type=int, default=12)
    sp.add_argument("--index", type=int, default=-1, help="state index in a time series (default: last)")
    sub.add_parser("schema", help="print the scene reference (docs/scenes.md)")
    return parser


def _split_petsc(argv: list[str]) -> tuple[list[str], list[str]]:
    """Arguments after a bare ``--`` are PETSc options, passed through untouched."""
    if "--" in argv:
        i = argv.index("--")
        return argv[:i], argv[i + 1:]
    return argv, []


def _check(args) -> int:
    scene = load_scene(args.scene, args.set)
    print(to_toml(scene))
    print("# derived")
    for key, value in scene.derived().items():
        print(f"# {key} = {value:.6g}")
    _print_sites(scene)
    return 0


def _print_sites(scene) -> None:
    """The layout's disclinations: unit position, charge q, angle deficit s (radians)."""
    sites = scene.disclinations()
    if not sites:
        return
    total = sum(d.angle_deficit for d in sites)
    print(f"# defects: {len(sites)} sites, total deficit = {total:.9g} (4π = {4 * 3.141592653589793:.9g})")
    for i, d in enumerate(sites):
        x, y, z = (round(c, 6) + 0.0 for c in d.position)      # + 0.0: no "-0.000000"
        print(f"# site {i}: position = [{x:+.6f}, {y:+.6f}, {z:+.6f}], charge = {d.charge:.6g}, "
              f"deficit = {d.angle_deficit:.6g}")


def _spectrum(args) -> int:
    from fem_shells.shapes import platonic, spectroscopy

    if not 1 <= args.lmax <= LMAX_LIMIT:
        raise SceneError(f"--lmax: must be between 1 and {LMAX_LIMIT}, got {args.lmax}")
    if args.solid:
        result = platonic.solid_spectrum(args.solid, estimator=args.estimator, lmax=args.lmax)
    else:
        import meshio

        try:
            result = spectroscopy.shape_spectrum_from_file(args.shape, index=args.index,
                                                           estimator=args.estimator, lmax=args.lmax)
        except (OSError, ValueError, IndexError, KeyError, meshio.ReadError) as err:
            raise SceneError(f"--shape {args.shape}: cannot read a shape ({type(err).__name__}: {err}); "
                             "give an XDMF/VTU file of triangles or a results folder") from None
    print(json.dumps(result))
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    argv, petsc_options = _split_petsc(argv)
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # argparse already printed the usage error
        return EXIT_BAD_INPUT if exc.code else 0
    try:
        if args.command == "check":
            return _check(args)
        if args.command == "schema":
            print(schema_markdown())
            return 0
        if args.command == "spectrum":
            return _spectrum(args)
        if args.command == "sweep":
            return _sweep(args, petsc_options)
        from fem_shells.failure import SolverFailure
        from fem_shells.run import run_scene

        if args.resume:
            if args.scene:
                raise SceneError("--resume DIR: give no scene (the run's DIR/scene.toml is used)")
            scene, output = load_scene(Path(args.resume) / "scene.toml", args.set), args.resume
        elif not args.scene:
            raise SceneError("run: give a scene file, or --resume DIR")
        else:
            scene, output = load_scene(args.scene, args.set), args.output or _default_output(args.scene)
        try:
            run_scene(scene, output, petsc_options=petsc_options, resume=bool(args.resume))
        except SolverFailure as err:
            print(f"fem-shells: solver failed: {_one_line(err)}", file=sys.stderr)
            return EXIT_SOLVER_FAILED
        return 0
    except (SceneError, FileNotFoundError) as err:
        print(f"fem-shells: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as err:  # noqa: BLE001 (a failure outside any stage: one line, no traceback)
        if os.environ.get("FEM_SHELLS_TRACEBACK"):
            raise
        print(f"fem-shells: failed: {type(err).__name__}: {_one_line(err)} (FEM_SHELLS_TRACEBACK=1 shows the traceback)",
              file=sys.stderr)
        return EXIT_SOLVER_FAILED


def _one_line(err) -> str:
    """A message on one line: characters that are not printable (newlines, and the other
    line boundaries of str.splitlines such as \x1e) are escaped, as names from the input
    may hold them."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(err))


def _sweep(args, petsc_options) -> int:
    from mpi4py import MPI

    from fem_shells.sweep import expand, run_sweep

    points = expand(args.scene, args.set, args.vary)
    axes = args.plot.split(",") if args.plot else None
    if axes is not None and not 1 <= len(axes) <= 3:
        raise SceneError(f"--plot {args.plot!r}: expected X,Y or X,Y,LABEL")
    out = args.output or _default_output(args.scene) + "-sweep"
    records = run_sweep(points, out, petsc_options, jobs=args.jobs, ranks_per_point=args.ranks_per_point,
                        retry_failed=args.retry_failed, plot_axes=axes)
    failed = MPI.COMM_WORLD.bcast(records is not None and any(r["status"] != "ok" for r in records), root=0)
    return EXIT_SOLVER_FAILED if failed else 0


def _default_output(scene_path: str) -> str:
    return str(Path("results") / Path(scene_path).stem)


if __name__ == "__main__":
    sys.exit(main())
