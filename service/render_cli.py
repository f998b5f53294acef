"""``overture render``: one overture from image files to a video file, without the service.

The parser only collects arguments; :func:`render` does the work through the library API
(:func:`engine.pipeline.render_overture`). Defaults are :class:`engine.spec.OvertureSpec`'s:
an option left out is simply not passed on. Bad input (a missing or undecodable image, an
unknown colour, ``--frames 1``, an unknown output suffix, ...) is reported as one line,
``overture: error: ...``, with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, NoReturn, TextIO

from engine.errors import EngineError
from engine.imagefiles import PrefetchedImage
from engine.spec import AXES, COMPOSITES, DIRECTIONS, EASINGS, FITS, INTERPOLATIONS, OvertureSpec

USAGE_ERROR = 2
FAILURE = 1
# engine.pipeline.ThumbnailSpec's default (a test holds them equal); not read from there, which
# would import numpy while the parser is built, before the inputs' decoding can start
THUMBNAIL_WIDTH = 160

_SPEC_OPTIONS = (
    "axis", "direction", "frames", "hold", "lead", "fps", "interpolation", "composite",
    "background_color", "fit", "width", "height", "edge", "sign", "angles", "easing",
)  # fmt: skip


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``render`` subcommand to ``subparsers`` (its handler is :func:`run`)."""
    default = OvertureSpec()
    parser = subparsers.add_parser(
        "render",
        help="render one overture video from image files",
        description="Render a skew overture of FOREGROUND entering over a background colour "
        "or image (Nuruzzaman's algorithm). The output format follows -o's suffix: "
        ".mp4 .webm .avi .gif .zip, or a folder for PNG frames.",
    )
    parser.error = _one_line_error  # type: ignore[method-assign]
    parser.add_argument("foreground", metavar="FOREGROUND", help="the image that enters")
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="output file (.mp4 .webm .avi .gif .zip) or folder of PNG frames",
    )
    behind = parser.add_mutually_exclusive_group()
    behind.add_argument("--background", metavar="IMAGE", help="image behind the foreground")
    behind.add_argument(
        "--background-color", metavar="COLOR", help="#rrggbb, a CSS name or r,g,b (default: black)"
    )
    parser.add_argument("--axis", choices=AXES, help=f"skew axis (default: {default.axis})")
    parser.add_argument(
        "--direction",
        choices=DIRECTIONS,
        help=f"in: the image forms, out: it leaves (default: {default.direction})",
    )
    parser.add_argument(
        "--frames",
        type=int,
        metavar="N",
        help=f"skew frames, the paper's N1, at least 2 (default: {default.frames})",
    )
    parser.add_argument(
        "--hold",
        type=int,
        metavar="N",
        help=f"still frames of the full image, N2 (default: {default.hold})",
    )
    parser.add_argument(
        "--lead",
        type=int,
        metavar="N",
        help=f"frames of the background alone (default: {default.lead})",
    )
    parser.add_argument(
        "--fps", type=float, metavar="F", help=f"frames per second (default: {default.fps:g})"
    )
    parser.add_argument(
        "--interpolation",
        choices=INTERPOLATIONS,
        help=f"(default: {default.interpolation}, the paper's)",
    )
    parser.add_argument(
        "--composite",
        choices=COMPOSITES,
        help=f"how the foreground meets a background image (default: {default.composite})",
    )
    parser.add_argument(
        "--fit", choices=FITS, help=f"fitting a foreground of another size (default: {default.fit})"
    )
    parser.add_argument("--width", type=int, metavar="W", help="output width (with --height)")
    parser.add_argument("--height", type=int, metavar="H", help="output height (with --width)")
    parser.add_argument(
        "--edge",
        choices=("left", "right", "top", "bottom"),
        help="the edge that stays fixed (default: left / top, the paper's)",
    )
    parser.add_argument(
        "--sign",
        type=int,
        choices=(1, -1),
        help=f"shear direction (default: {default.sign}, the paper's)",
    )
    parser.add_argument(
        "--angles",
        type=_angles,
        metavar="A,B,...",
        help="explicit skew angles in degrees, e.g. 90,60,30,0",
    )
    parser.add_argument("--easing", choices=EASINGS, help=f"(default: {default.easing})")
    parser.add_argument(
        "--thumbnails",
        type=Path,
        metavar="DIR",
        help="also write a thumbnail per frame and sprite.jpg into DIR",
    )
    parser.add_argument(
        "--thumbnail-width",
        type=int,
        metavar="W",
        help=f"thumbnail width in pixels (default: {THUMBNAIL_WIDTH})",
    )
    parser.set_defaults(handler=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """The ``render`` handler: arguments in, exit status out."""
    # The inputs are decoded in threads while numpy and the engine are imported (all the
    # imports before this line are numpy-free): 50 ms of a 1080p PNG off every render.
    foreground = PrefetchedImage(args.foreground)
    background = None if args.background is None else PrefetchedImage(args.background)
    from engine.pipeline import ThumbnailSpec

    fields = {
        name: getattr(args, name) for name in _SPEC_OPTIONS if getattr(args, name) is not None
    }
    try:
        spec = OvertureSpec.from_mapping(fields)
        thumbnails = None
        if args.thumbnails is not None:
            width = THUMBNAIL_WIDTH if args.thumbnail_width is None else args.thumbnail_width
            thumbnails = ThumbnailSpec(folder=args.thumbnails, width=width)
        result = render(
            foreground,
            args.output,
            spec,
            background=background,
            thumbnails=thumbnails,
            progress=sys.stderr,
        )
    except EngineError as exc:
        return _report(exc.message, USAGE_ERROR)
    except KeyboardInterrupt:
        return _report("interrupted; the partial output was removed", 130)
    except (RuntimeError, OSError, MemoryError) as exc:
        return _report(str(exc), FAILURE)
    print(
        f"wrote {result.output}: {result.frames} frames, {result.width}x{result.height}, "
        f"{result.fps:g} fps, {result.duration:.2f} s"
    )
    return 0


def render(
    foreground: str | Path | PrefetchedImage,
    output: str | Path,
    spec: OvertureSpec,
    *,
    background: str | Path | PrefetchedImage | None = None,
    thumbnails: Any = None,
    progress: TextIO | None = None,
) -> Any:
    """Render with a progress bar on ``progress`` when it is a terminal (silent otherwise).

    Returns the :class:`engine.pipeline.RenderResult`.
    """
    from engine.pipeline import render_overture

    bar = _ProgressBar(progress) if progress is not None and progress.isatty() else None
    try:
        return render_overture(
            foreground, output, spec, background=background, thumbnails=thumbnails, on_progress=bar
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


def _angles(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"angles must be degrees separated by commas, e.g. 90,60,30,0; got {text!r}"
        ) from None


def _one_line_error(message: str) -> NoReturn:
    _report(f"{message} (see overture render --help)", USAGE_ERROR)
    sys.exit(USAGE_ERROR)


def _report(message: str, status: int) -> int:
    print(f"overture: error: {message}", file=sys.stderr)
    return status
