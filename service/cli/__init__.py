"""The ``overture`` command line: parses arguments and hands them to plain functions.

Subcommands: ``render`` (engine only, see :mod:`service.cli.render`), ``serve``, ``api``,
``worker``, ``migrate`` (the service, see :mod:`service.cli.serve`), ``openapi`` (the HTTP
API's document, see :mod:`service.cli.openapi`) and ``keys`` (API keys, see
:mod:`service.cli.keys`). Exit status 2 is a usage error or bad input,
1 an unexpected failure (or, for ``openapi --check``, a stale document).

``python -m service.cli`` (:mod:`service.cli.__main__`) is how the service starts its child
processes; each subcommand's module imports what it runs only in its handler, so that building
the parser costs no numpy, FastAPI or SQLAlchemy.

Every mistake in a subcommand's arguments is reported by that subcommand's parser: its usage,
then one line ``overture <command>: error: ...``. No parser takes abbreviations (``--frame``
for ``--frames``): an option of a later version must not change what an old script meant.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    from service.cli import keys, openapi, render, serve

    parser = argparse.ArgumentParser(
        prog="overture",
        description="Skew overture transition videos from still images.",
        allow_abbrev=False,
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    render.add_parser(commands)
    serve.add_parsers(commands)
    openapi.add_parser(commands)
    keys.add_parser(commands)
    return parser


def main(argv: Sequence[str] | None = None, *, exit_when_rendered: bool = False) -> int:
    """Run one command; its exit status. ``exit_when_rendered``: a ``render`` ends the process
    as soon as its files are written and its output flushed (``os._exit``), skipping the
    interpreter's teardown of numpy and the rest, 20-30 ms of every command-line render. The
    installed command sets it; a caller in the same process (a test) does not."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        # argparse hands a subcommand's unknown arguments up to the top-level parser, which
        # would print its own usage; the subcommand's usage is the one that helps.
        args.parser.error(f"unrecognized arguments: {' '.join(extra)}")
    status = int(args.handler(args) or 0)
    if exit_when_rendered and args.command == "render":
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


def entry() -> int:
    """The ``overture`` console script."""
    return main(exit_when_rendered=True)
