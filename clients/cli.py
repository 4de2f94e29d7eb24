"""The ``neuroplan`` command line.

Subcommands that need the planner import it lazily, so client commands stay light.
"""

from __future__ import annotations

import argparse
import logging
import sys


def _demo(args: argparse.Namespace) -> int:
    from neuroplan.service.demo import run_demo

    return run_demo(out_dir=args.out, cells=args.cells, arch=args.arch)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="neuroplan", description=__doc__)
    parser.add_argument("--log-level", default="INFO",
                        choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the seed scenario and write figures and a summary")
    demo.add_argument("--out", default="neuroplan-demo", help="output folder")
    demo.add_argument("--cells", type=int, default=64, help="cells per joint")
    demo.add_argument("--arch", default="cpu", help="Taichi arch (cpu, cuda, vulkan)")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
