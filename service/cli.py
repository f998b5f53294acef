"""The ``overture`` command line: parses arguments and hands them to plain functions.

Subcommands: ``render`` (engine only, see :mod:`service.render_cli`) and ``serve``, ``api``,
``worker``, ``migrate`` (the service, see :mod:`service.serve_cli`). Exit status 2 is a usage
error or bad input, 1 an unexpected failure.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    from service import render_cli, serve_cli

    parser = argparse.ArgumentParser(
        prog="overture", description="Skew overture transition videos from still images."
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    render_cli.add_parser(commands)
    serve_cli.add_parsers(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
