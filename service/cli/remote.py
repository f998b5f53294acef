"""What the commands that talk to a service share (``overture submit``, ``overture jobs``):
``--server`` / ``--key`` (or ``OVERTURE_SERVER`` / ``OVERTURE_API_KEY``), the client made of
them, how the client's errors become one line and an exit status, and the progress bar.

Exit statuses: 2 for a mistake of the caller, the service's refusal (a 4xx problem: its
detail in one line) included; 1 for a job that failed or was canceled, and for what is
nobody's mistake (the service unreachable or answering 5xx after the retries, a download that
kept dropping). :mod:`overture_client` is imported by the handlers only.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    from overture_client import Client, Job

USAGE_ERROR = 2
FAILURE = 1
SERVER_ENV = "OVERTURE_SERVER"
API_KEY_ENV = "OVERTURE_API_KEY"


def add_server_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--server",
        metavar="URL",
        help=f"the service, e.g. http://127.0.0.1:8000 (default: ${SERVER_ENV})",
    )
    parser.add_argument(
        "--key", metavar="KEY", help=f"API key, sent as a Bearer token (default: ${API_KEY_ENV})"
    )


def connect(args: argparse.Namespace) -> Client:
    """The client of ``--server`` / ``--key`` (or their environment variables); a missing
    server is a usage error (:class:`UsageError`)."""
    from overture_client import Client

    server = args.server or os.environ.get(SERVER_ENV)
    if not server:
        raise UsageError(f"no service given: use --server URL or set {SERVER_ENV}")
    if not server.startswith(("http://", "https://")):
        raise UsageError(f"--server must be an http:// or https:// URL, got {server!r}")
    key = args.key or os.environ.get(API_KEY_ENV) or None
    return Client(server, api_key=key)


class UsageError(Exception):
    """A mistake in the command's arguments found by a handler (reported with the usage)."""


def run_reporting(parser: argparse.ArgumentParser, work: Callable[[], int]) -> int:
    """``work()``'s status, or the status and one line ``overture <command>: error: ...``
    of the exception it raised."""
    from overture_client import ApiError, JobError, OvertureError

    try:
        return work()
    except UsageError as exc:
        parser.print_usage(sys.stderr)
        return report(parser, str(exc), USAGE_ERROR)
    except ApiError as exc:
        status = USAGE_ERROR if exc.status < 500 else FAILURE
        return report(parser, exc.detail, status)
    except JobError as exc:
        return report(parser, str(exc), FAILURE)
    except OvertureError as exc:
        return report(parser, str(exc), FAILURE)
    except OSError as exc:  # an input that cannot be read, an output that cannot be written
        reason = exc.strerror or str(exc)
        text = f"{exc.filename}: {reason}" if exc.filename else reason
        return report(parser, text, USAGE_ERROR)


def report(parser: argparse.ArgumentParser, message: str, status: int) -> int:
    one_line = " ".join(str(message).split())
    print(f"{parser.prog}: error: {one_line}", file=sys.stderr)
    return status


class ProgressBar:
    """``[#########---------------]  12/72 frames  ETA 3 s``, redrawn in place on a terminal;
    elsewhere (a pipeline's log) one line per change of status."""

    def __init__(self, stream: TextIO, width: int = 30) -> None:
        self.stream, self.width = stream, width
        self.tty = stream.isatty()
        self.drawn = False
        self.last_status: str | None = None
        self.started = time.monotonic()

    def __call__(self, job: Job) -> None:
        progress = job.progress
        if not self.tty:
            if job.status != self.last_status:
                self.stream.write(f"job {job.id} {job.status}\n")
                self.stream.flush()
            self.last_status = job.status
            return
        done, total = progress.frames_done, max(progress.frames_total, 1)
        filled = self.width * min(done, total) // total
        eta = progress.eta_seconds
        eta_text = "" if eta is None else f"  ETA {_duration(eta)}"
        bar = "#" * filled + "-" * (self.width - filled)
        line = f"\r[{bar}] {done:>{len(str(total))}}/{total} frames  {job.status}{eta_text}"
        self.stream.write(line.ljust(self.width + 40))
        self.stream.flush()
        self.drawn = True

    def finish(self) -> None:
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes, rest = divmod(int(seconds), 60)
    return f"{minutes} min {rest:02d} s"


def describe(job: Any) -> str:
    """``<id> <status> <frames_done>/<frames_total> <created_at>``: one job, one line."""
    progress = job.progress
    created = job.info.created_at.strftime("%Y-%m-%dT%H:%M:%SZ")
    return f"{job.id}  {job.status:<9}  {progress.frames_done}/{progress.frames_total}  {created}"
