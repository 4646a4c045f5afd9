"""The ``fem-shells`` command: check a scene, run it, read shape spectra.

    fem-shells check SCENE [--set k=v ...]
    fem-shells run SCENE [-o DIR] [--set k=v ...] [-- PETSc options]
    fem-shells spectrum (--solid NAME | --shape FILE) [--estimator E] [--lmax L]
    fem-shells schema            (print docs/scenes.md)

Bad input exits with status 2 and a one-line message naming the field.
A solver failure exits with status 3 after writing what was computed.
"""
from __future__ import annotations

import argparse
import json
import sys

from fem_shells.scene import SceneError, load_scene, schema_markdown, to_toml

EXIT_BAD_INPUT = 2
EXIT_SOLVER_FAILED = 3


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fem-shells", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text in (("check", "validate a scene and print derived numbers"),
                       ("run", "run the analyses a scene asks for")):
        p = sub.add_parser(name, help=text)
        p.add_argument("scene", help="scene TOML file")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a key by its dotted name, e.g. shell.young=2.0")
        if name == "run":
            p.add_argument("-o", "--output", default=None, help="results folder (default results/<scene name>)")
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
    """The layout's disclinations: position, charge q and angle deficit s = qπ/3."""
    import math

    sites = scene.disclinations()
    if not sites:
        return
    total = sum(d.angle_deficit for d in sites)
    print(f"# defects: {len(sites)} sites ({scene['defects']['layout']}), total deficit {total:.6g} = "
          f"{total / math.pi:.6g} π")
    for i, d in enumerate(sites):
        x, y, z = d.position
        print(f"# site {i}: position ({x:+.6f}, {y:+.6f}, {z:+.6f}), charge {d.angle_deficit * 3 / math.pi:.6g}, "
              f"deficit {d.angle_deficit:.6g}")


def _spectrum(args) -> int:
    from fem_shells.scene import LMAX_LIMIT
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
        from fem_shells.run import SolverFailure, run_scene

        scene = load_scene(args.scene, args.set)
        try:
            run_scene(scene, args.output or _default_output(args.scene), petsc_options=petsc_options)
        except SolverFailure as err:
            print(f"fem-shells: solver failed: {err}", file=sys.stderr)
            return EXIT_SOLVER_FAILED
        return 0
    except (SceneError, FileNotFoundError) as err:
        print(f"fem-shells: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _default_output(scene_path: str) -> str:
    from pathlib import Path

    return str(Path("results") / Path(scene_path).stem)


if __name__ == "__main__":
    sys.exit(main())
