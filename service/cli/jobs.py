"""``overture jobs list | get | cancel | delete | download``: the jobs of a service, through
:mod:`overture_client` (``--server`` / ``--key`` as for ``overture submit``).

``list`` prints one line per job (id, status, frames done / total, created), newest first;
``get`` the job's JSON (for ``jq``); ``cancel`` and ``delete`` what became of it;
``download ID -o OUT`` writes its video. Exit statuses as in :mod:`service.cli.remote`.
"""

from __future__ import annotations

import argparse
from typing import Any

from service.cli.remote import add_server_options, connect, describe, run_reporting

STATUSES = ("queued", "running", "succeeded", "failed", "canceled")


def _positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return int(text)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``jobs`` and its subcommands to ``subparsers``."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "jobs",
        allow_abbrev=False,
        help="list, read, cancel, delete or download the jobs of a service",
        description="The jobs of an Overture service.",
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    def action(name: str, help: str, handler: Any) -> argparse.ArgumentParser:
        sub: argparse.ArgumentParser = actions.add_parser(
            name, allow_abbrev=False, help=help, description=help[0].upper() + help[1:] + "."
        )
        add_server_options(sub)
        sub.set_defaults(handler=lambda args: run_reporting(sub, lambda: handler(args)))
        sub.set_defaults(parser=sub)
        return sub

    listing = action("list", "list jobs, newest first", list_jobs)
    listing.add_argument("--status", choices=STATUSES, help="only the jobs in this status")
    listing.add_argument(
        "--limit", type=_positive, default=20, metavar="N", help="at most N jobs (default 20)"
    )
    action("get", "print a job's JSON", get_job).add_argument("id", metavar="ID")
    action("cancel", "cancel a queued or running job", cancel_job).add_argument("id", metavar="ID")
    action("delete", "delete a job and its files", delete_job).add_argument("id", metavar="ID")
    download = action("download", "download a job's video", download_job)
    download.add_argument("id", metavar="ID")
    download.add_argument(
        "-o", "--output", required=True, metavar="OUT", help="file (or folder) to write"
    )
    parser.set_defaults(parser=parser)
    return parser


def list_jobs(args: argparse.Namespace) -> int:
    with connect(args) as client:
        for job in client.list(status=args.status, limit=args.limit):
            print(describe(job))
    return 0


def get_job(args: argparse.Namespace) -> int:
    with connect(args) as client:
        print(client.get(args.id).info.model_dump_json(indent=2))
    return 0


def cancel_job(args: argparse.Namespace) -> int:
    with connect(args) as client:
        print(describe(client.cancel(args.id)))
    return 0


def delete_job(args: argparse.Namespace) -> int:
    with connect(args) as client:
        client.delete(args.id)
    print(f"deleted {args.id}")
    return 0


def download_job(args: argparse.Namespace) -> int:
    with connect(args) as client:
        written = client.get(args.id).download(args.output)
    print(f"wrote {written}")
    return 0
