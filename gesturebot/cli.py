"""The ``gesturebot`` command line.

Subcommands:

``gesturebot demo``
    The recogniser on synthetic trajectories, following the paper's protocol (§V.A);
    prints every decision and the analogues of Table I, Table II and Fig. 4.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import __version__


def _demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    band = None if args.band < 0 else args.band
    result = run_demo(users=args.users, seed=args.seed, band=band, verbose=not args.quiet)
    return 0 if result.commands else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gesturebot",
        description="Testbed for mobile robots that learn dynamic hand gestures online.",
    )
    parser.add_argument("--version", action="version", version=f"gesturebot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    demo = sub.add_parser(
        "demo",
        help="the recogniser on synthetic gestures, following the paper's protocol",
        description=(
            "Each synthetic user teaches the paper's four gestures once and gives 16 "
            "commands; prints the decisions and Table I / Table II / Fig. 4 analogues."
        ),
    )
    demo.add_argument("--users", type=int, default=10, help="number of users (default 10)")
    demo.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    demo.add_argument(
        "--band", type=int, default=10, help="Sakoe-Chiba half-width R in frames; -1: none"
    )
    demo.add_argument("--quiet", action="store_true", help="print only the summary")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gesturebot`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if getattr(args, "users", 1) < 1:
        parser.error("--users must be at least 1")
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
