"""``overture submit``: one overture rendered by a service, through :mod:`overture_client`.

The same overture options as ``overture render`` (one definition: :mod:`service.cli.options`),
sent as the job's spec; the output format follows ``-o``'s suffix as in ``render``. Uploads
the images, follows the job's event stream with a progress bar (its ETA is the service's),
downloads the video to ``-o`` (and with ``--thumbnails DIR`` / ``--poster FILE`` those, as
``render`` writes them) and exits 0. The service refusing the request: its problem's
detail in one line, exit 2; the job failing: its error, exit 1 (see :mod:`service.cli.remote`).
``--no-wait`` prints the job id and exits.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from engine.errors import EngineError
from engine.media.formats import FILE_FORMATS, output_format
from service.cli.options import add_overture_options, output_fields, spec_fields
from service.cli.remote import ProgressBar, UsageError, add_server_options, connect, run_reporting
from service.cli.render import output_path_problem

if TYPE_CHECKING:
    from overture_client import Job

INTERRUPTED = 130


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``submit`` subcommand to ``subparsers`` (its handler is :func:`run`)."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "submit",
        allow_abbrev=False,
        help="render an overture on a service and download it",
        description="Submit FOREGROUND (several: a sequence, in order) to an Overture service "
        "with the same options as overture render, follow the job, and download the video to "
        "OUT, whose suffix gives the format: " + " ".join("." + f for f in FILE_FORMATS) + ".",
    )
    parser.add_argument(
        "foreground", metavar="FOREGROUND", nargs="+", help="the image(s) that enter, in order"
    )
    parser.add_argument("-o", "--output", metavar="OUT", help="the video file to write")
    add_overture_options(parser)
    parser.add_argument(
        "--thumbnails",
        type=Path,
        metavar="DIR",
        help="also download a thumbnail per frame and sprite.jpg into DIR (as overture render)",
    )
    parser.add_argument(
        "--poster",
        type=Path,
        metavar="FILE",
        help="also download the poster, the first frame of the whole image (JPEG; PNG when "
        "transparent)",
    )
    add_server_options(parser)
    parser.add_argument(
        "--no-wait", action="store_true", help="print the job id once it is queued, and exit"
    )
    parser.add_argument(
        "--idempotency-key",
        metavar="KEY",
        help="the submit's Idempotency-Key (default: a new one, kept across the retries)",
    )
    parser.add_argument(
        "--timeout", type=float, metavar="S", help="give up waiting after S seconds (exit 1)"
    )
    parser.set_defaults(handler=run, parser=parser)
    return parser


def job_spec(args: argparse.Namespace) -> dict[str, Any]:
    """The job's spec from the command line: the overture's and the output's options given
    (codec, crf, preset, thumbnail width), the format of ``-o``'s suffix."""
    fields: dict[str, Any] = spec_fields(args)
    if args.output is not None:
        try:
            fmt = output_format(args.output)
        except EngineError as exc:
            raise UsageError(exc.message) from None
        if fmt not in FILE_FORMATS:
            suffixes = ", ".join("." + f for f in FILE_FORMATS)
            raise UsageError(f"a service writes one file: give -o a suffix ({suffixes})")
        fields["format"] = fmt
    fields.update(output_fields(args))
    return fields


def run(args: argparse.Namespace) -> int:
    """The ``submit`` handler: arguments in, exit status out."""
    return run_reporting(args.parser, lambda: submit(args))


def submit(args: argparse.Namespace) -> int:
    if args.output is None and not args.no_wait:
        raise UsageError("the following argument is required: -o/--output (or --no-wait)")
    for place, folder in ((args.output, False), (args.thumbnails, True), (args.poster, False)):
        problem = None if place is None else output_path_problem(place, folder=folder)
        if problem is not None:
            raise UsageError(problem)
    spec = job_spec(args)
    for image in [*args.foreground, args.background]:
        if image is not None and not Path(image).is_file():
            raise UsageError(f"no image file {image}")
    with connect(args) as client:
        job = client.submit(
            args.foreground if len(args.foreground) > 1 else args.foreground[0],
            background=args.background,
            spec=spec,
            idempotency_key=args.idempotency_key,
        )
        if args.no_wait:
            print(job.id)
            return 0
        bar = ProgressBar(sys.stderr)
        bar(job)
        try:
            try:
                job.wait(timeout=args.timeout, on_progress=bar)
            finally:
                bar.finish()
            written = job.download(args.output)
            if args.thumbnails is not None:
                write_thumbnails(job, args.thumbnails)
            if args.poster is not None:
                args.poster.write_bytes(job.poster())
        except KeyboardInterrupt:
            print(
                f"{args.parser.prog}: interrupted; job {job.id} goes on "
                f"(overture jobs cancel {job.id} stops it)",
                file=sys.stderr,
            )
            return INTERRUPTED
    output = job.output
    assert output is not None
    print(
        f"wrote {written}: {output.frames} frames, {output.width}x{output.height}, "
        f"{output.fps:g} fps, {output.duration:.2f} s (job {job.id})"
    )
    return 0


def write_thumbnails(job: Job, folder: Path) -> None:
    """The job's thumbnails as ``{k:05d}.<suffix>`` and its sprite as ``sprite.jpg`` in
    ``folder``, the names ``overture render --thumbnails`` gives them."""
    from overture_client import NotFoundError
    from overture_client.inputs import media_type_of

    folder.mkdir(parents=True, exist_ok=True)
    for k, data in enumerate(job.thumbnails()):
        (folder / f"{k:05d}{media_type_of(data)[1]}").write_bytes(data)
    # A sheet that would pass the service's sprite limits is not made (404): none to write.
    with contextlib.suppress(NotFoundError):
        (folder / "sprite.jpg").write_bytes(job.sprite())
