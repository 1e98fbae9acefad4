"""Command line: ``o3d-building``."""

from __future__ import annotations

import argparse
import sys

from .errors import BuildingError


def _cmd_sample(args) -> int:
    from . import samples

    if args.name is None:
        for name in samples.names():
            print(name, samples.info(name))
        return 0
    cloud = samples.load(args.name)
    truth = samples.truth(args.name)
    print(f"sample {args.name!r}: {len(cloud.points)} points from {samples.path(args.name).name}")
    print(truth.summary())
    return 0


def _cmd_demo(args) -> int:
    args.name = args.sample
    return _cmd_sample(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="o3d-building",
        description="Watertight LoD-2 building models from (incomplete) point clouds.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sample = sub.add_parser("sample", help="list the bundled samples, or summarise one")
    sample.add_argument("name", nargs="?", help="sample name (omit to list them)")
    sample.set_defaults(func=_cmd_sample)
    demo = sub.add_parser("demo", help="run the main job on a bundled sample building")
    demo.add_argument("sample", nargs="?", default="gable", help="sample name (default: gable)")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BuildingError as exc:
        print(f"o3d-building: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
