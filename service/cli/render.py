"""``overture render``: one overture from image files to a video file, without the service.

The parser only collects arguments; :func:`render` does the work through the library API
(:func:`engine.pipeline.render_overture`). Defaults are :class:`engine.spec.OvertureSpec`'s:
an option left out is simply not passed on. Every mistake (a misspelt or abbreviated option,
a missing or undecodable image, an unknown colour, ``--frames 1``, an unknown output suffix, an
output path under a file or in a folder that cannot be made, ...) is reported as argparse
reports its own: the render command's usage, then one line ``overture render: error: ...``,
with exit status 2. A failure that is not the caller's mistake (a full disk, ffmpeg crashing)
is one line ``overture render: error: ...`` with exit status 1.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from engine.errors import EngineError
from engine.imagefiles import PrefetchedImage
from engine.media.formats import FORMATS, output_format
from engine.output_spec import OutputSpec
from engine.spec import OvertureSpec
from service.cli.options import add_overture_options, output_fields, spec_fields

if TYPE_CHECKING:
    from engine.pipeline import RenderResult

_SUFFIXES = " ".join(FORMATS)
USAGE_ERROR = 2
FAILURE = 1

# What an OSError while writing the output means when it is the caller's mistake (a path
# under a file, a folder not allowed, a read-only place): a usage error, not a failure.
_PATH_MISTAKES = frozenset(
    {errno.EEXIST, errno.ENOTDIR, errno.EISDIR, errno.EACCES, errno.EPERM, errno.EROFS,
     errno.ENAMETOOLONG, errno.ENOENT, errno.ELOOP}
)  # fmt: skip


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``render`` subcommand to ``subparsers`` (its handler is :func:`run`)."""
    parser = subparsers.add_parser(
        "render",
        allow_abbrev=False,
        help="render one overture video from image files",
        description="Render a skew overture of FOREGROUND entering over a background colour "
        "or image (Nuruzzaman's algorithm); several FOREGROUNDs make a sequence, each entering "
        f"over the one before. The output format follows -o's suffix: {_SUFFIXES}, or a folder "
        "for PNG frames.",
    )
    parser.add_argument(
        "foreground",
        metavar="FOREGROUND",
        nargs="+",
        help="the image that enters (several: a sequence, in order)",
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help=f"output file ({_SUFFIXES}) or folder of PNG frames",
    )
    add_overture_options(parser)
    parser.add_argument(
        "--thumbnails",
        type=Path,
        metavar="DIR",
        help="also write a thumbnail per frame and sprite.jpg into DIR",
    )
    parser.add_argument(
        "--poster",
        type=Path,
        metavar="FILE",
        help="also write the poster, the first frame of the whole image (JPEG; PNG with its "
        "alpha when transparent)",
    )
    parser.set_defaults(handler=run, parser=parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """The ``render`` handler: arguments in, exit status out."""
    parser: argparse.ArgumentParser = args.parser
    # Before any work: a path the output can never be written to is a mistake to report now,
    # not after the inputs were decoded (nor as "[Errno 17] File exists").
    for place, folder in ((args.output, False), (args.thumbnails, True), (args.poster, False)):
        problem = None if place is None else output_path_problem(place, folder=folder)
        if problem is not None:
            return usage_error(parser, problem)
    # The inputs are decoded in threads while numpy and the engine are imported (all the
    # imports before this line are numpy-free): 50 ms of a 1080p PNG off every render.
    # Only the first image is decoded ahead: a sequence's others are decoded as their steps
    # start, so that memory does not grow with their number.
    first, *rest = args.foreground
    foreground: PrefetchedImage | list[str | PrefetchedImage] = (
        [PrefetchedImage(first), *rest] if rest else PrefetchedImage(first)
    )
    background = None if args.background is None else PrefetchedImage(args.background)
    fields = spec_fields(args)
    try:
        spec = OvertureSpec.from_mapping(fields)
        # --thumbnail-width counts only with --thumbnails (as it always has).
        options = output_fields(args)
        if args.thumbnails is None:
            options.pop("thumbnail_width", None)
        output = OutputSpec.from_mapping({"format": output_format(args.output), **options})
        result = render(
            foreground,
            args.output,
            spec,
            output,
            background=background,
            thumbnails=args.thumbnails,
            poster=args.poster,
            progress=sys.stderr,
        )
    except EngineError as exc:
        return usage_error(parser, exc.message)
    except KeyboardInterrupt:
        return _report(parser, "interrupted; the partial output was removed", 130)
    except OSError as exc:
        if exc.errno in _PATH_MISTAKES:
            return usage_error(parser, _os_error_text(exc))
        return _report(parser, _os_error_text(exc), FAILURE)
    except (RuntimeError, MemoryError) as exc:
        return _report(parser, str(exc), FAILURE)
    print(
        f"wrote {result.output}: {result.frames} frames, {result.width}x{result.height}, "
        f"{result.fps:g} fps, {result.duration:.2f} s"
    )
    return 0


def render(
    foreground: str | Path | PrefetchedImage | Sequence[str | Path | PrefetchedImage],
    output: str | Path,
    spec: OvertureSpec,
    output_spec: OutputSpec | None = None,
    *,
    background: str | Path | PrefetchedImage | None = None,
    thumbnails: str | Path | None = None,
    poster: str | Path | None = None,
    progress: TextIO | None = None,
) -> RenderResult:
    """Render with a progress bar on ``progress`` when it is a terminal (silent otherwise);
    ``thumbnails``: the folder for a thumbnail per frame and the sprite sheet.

    Returns the :class:`engine.pipeline.RenderResult`.
    """
    from engine.pipeline import render_overture

    bar = _ProgressBar(progress) if progress is not None and progress.isatty() else None
    try:
        return render_overture(
            foreground,
            output,
            spec,
            output_spec,
            background=background,
            thumbnails=thumbnails,
            poster=poster,
            on_progress=bar,
        )
    finally:
        if bar is not None:
            bar.finish()


class _ProgressBar:
    """``[#########-----------]  12/72 frames  31.0 fps``, redrawn in place."""

    def __init__(self, stream: TextIO, width: int = 30) -> None:
        self.stream, self.width = stream, width
        self.started = time.monotonic()
        self.drawn = False

    def __call__(self, done: int, total: int) -> None:
        filled = self.width * done // max(total, 1)
        rate = done / max(time.monotonic() - self.started, 1e-9)
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r[{bar}] {done:>{len(str(total))}}/{total} frames {rate:6.1f} fps")
        self.stream.flush()
        self.drawn = True

    def finish(self) -> None:
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()


def output_path_problem(path: str | os.PathLike[str], *, folder: bool = False) -> str | None:
    """Why ``path`` (a file, or a folder when ``folder`` or it has no suffix) can never be
    written, or None.

    Looks only, creates nothing: a later mistake (a missing image) must leave no folder
    behind. A part of the path that is a file, or the nearest existing folder not writable.
    """
    target = Path(path)
    try:
        # engine.media.output_format: a path without a suffix is a folder of PNG frames.
        if (folder or not target.suffix) and target.exists() and not target.is_dir():
            return f"cannot write frames into {target}: it is a file, not a folder"
        for parent in target.parents:
            if not parent.exists():
                continue
            if not parent.is_dir():
                return f"cannot write {target}: {parent} is a file, not a folder"
            if not os.access(parent, os.W_OK | os.X_OK):
                return f"cannot write {target}: no permission to create files in {parent}"
            return None
    except OSError as exc:  # a name too long, a loop of links
        return _os_error_text(exc)
    return None


def usage_error(parser: argparse.ArgumentParser, message: str) -> int:
    """Report a mistake the way argparse reports its own: usage, then one error line."""
    parser.print_usage(sys.stderr)
    return _report(parser, message, USAGE_ERROR)


def _os_error_text(exc: OSError) -> str:
    # "[Errno 17] File exists: 'x'" names neither the operation nor the path in plain words.
    reason = exc.strerror or str(exc)
    return f"cannot write {exc.filename}: {reason}" if exc.filename else reason


def _report(parser: argparse.ArgumentParser, message: str, status: int) -> int:
    one_line = " ".join(str(message).split())
    print(f"{parser.prog}: error: {one_line}", file=sys.stderr)
    return status
