"""``overture openapi``: write the HTTP API's OpenAPI document, or check the committed one.

The document is :func:`service.api.openapi.render` of a fresh application, so it needs no
database or queue (the application opens those in its lifespan, which is not run).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

STALE = 1


def add_parser(commands: Any) -> argparse.ArgumentParser:
    """Add ``openapi`` to ``commands`` (its handler is :func:`run`)."""
    parser: argparse.ArgumentParser = commands.add_parser(
        "openapi",
        allow_abbrev=False,
        help="write openapi/openapi.json (or check it with --check)",
        description="Write the HTTP API's OpenAPI document to PATH, or with --check compare "
        "PATH with it and exit 1 when they differ.",
    )
    parser.add_argument(
        "path", metavar="PATH", nargs="?", type=Path, help="default: openapi/openapi.json"
    )
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 when PATH is stale"
    )
    parser.set_defaults(handler=run, parser=parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """The ``openapi`` handler: arguments in, exit status out."""
    from service.api.app import create_app
    from service.api.openapi import DEFAULT_PATH, render

    path: Path = args.path or DEFAULT_PATH
    document = render(create_app())
    if args.check:
        try:
            stale = path.read_text(encoding="utf-8") != document
            why = "it differs from what the application serves"
        except OSError as exc:
            stale, why = True, exc.strerror or str(exc)
        if not stale:
            print(f"{path} is up to date")
            return 0
        print(
            f"{args.parser.prog}: {path} is stale ({why}): run `overture openapi`", file=sys.stderr
        )
        return STALE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(document, encoding="utf-8")
    print(f"wrote {path}")
    return 0
