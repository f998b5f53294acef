"""Render an overture from image files to a video file: the edge that wires media to the core.

:func:`render_overture` decodes and fits the images (:mod:`engine.media`, :mod:`engine.fit`),
takes the frames one at a time from :func:`engine.frames.iter_frames` (the paper's steps 3-6)
and streams each into the encoder, so memory does not grow with the number of frames. It
writes a thumbnail per frame and a sprite sheet of them all, reports progress after each
frame, and stops between frames when asked. On any failure, cancellation included, the
partial output and thumbnails are removed.
"""

from __future__ import annotations

import importlib
import os
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, cast

import numpy as np
from PIL import Image

from engine import media
from engine.errors import ImageError, OutputFormatError, RenderCanceled
from engine.fit import output_size
from engine.imagefiles import PrefetchedImage
from engine.media import SPRITE_MAX_PIXELS, SpriteSheet, sprite_size
from engine.output_spec import OutputSpec, check_format
from engine.plan import frame_plan, repeated_ends, still_of
from engine.spec import OvertureSpec, check_frame_size

__all__ = [
    "SPRITE_MAX_PIXELS",
    "RenderResult",
    "OutputSpec",
    "SpriteSheet",
    "poster_frame",
    "render_overture",
    "sprite_size",
]


@dataclass(frozen=True)
class RenderResult:
    """What was written: everything a caller stores about the output.

    ``width`` and ``height`` are the video's as a decoder reads them back: the frame size,
    except that a format that pads (``mp4``) pads an odd side by one black row or column
    (:func:`media.encoded_size`). ``frame_width`` / ``frame_height`` are the rendered frames'
    size. ``thumbnail_width`` / ``thumbnail_height`` are each thumbnail's (and sprite tile's)
    size and ``thumbnail_format`` their encoding, when thumbnails were written. ``poster`` is
    the index of the frame that stands for the video: the first that shows the whole image
    (:func:`poster_frame`).
    """

    output: Path
    format: str
    frames: int
    width: int
    height: int
    fps: float
    thumbnails: list[Path] = field(default_factory=list)
    sprite: SpriteSheet | None = None
    frame_width: int = 0
    frame_height: int = 0
    thumbnail_width: int = 0
    thumbnail_height: int = 0
    thumbnail_format: str | None = None
    poster: int = 0
    poster_path: Path | None = None

    @property
    def duration(self) -> float:
        return self.frames / self.fps

    def to_mapping(self, relative_to: Path | None = None) -> dict[str, Any]:
        """The result as JSON-ready plain values; paths (``video``, ``sprite.path``) are
        relative to ``relative_to`` when given (the folder the outputs were written in, so
        that they stay right when that folder's contents move together)."""

        def name(path: Path) -> str:
            return Path(path).relative_to(relative_to).as_posix() if relative_to else str(path)

        sprite = self.sprite
        return {
            "format": self.format,
            "width": self.width,
            "height": self.height,
            "frame_width": self.frame_width,
            "frame_height": self.frame_height,
            "frames": self.frames,
            "fps": self.fps,
            "duration": self.duration,
            "poster": self.poster,
            "poster_path": None if self.poster_path is None else name(self.poster_path),
            "video": name(self.output),
            "thumbnails": None
            if self.thumbnail_format is None
            else {
                "count": len(self.thumbnails),
                "width": self.thumbnail_width,
                "height": self.thumbnail_height,
                "format": self.thumbnail_format,
            },
            "sprite": None
            if sprite is None
            else {
                "path": name(sprite.path),
                "columns": sprite.columns,
                "rows": sprite.rows,
                "tile_width": sprite.tile_width,
                "tile_height": sprite.tile_height,
            },
        }


def poster_frame(spec: OvertureSpec) -> int:
    """The frame that stands for the video: the first that shows the whole image (the first
    hold frame, or the skew frame at 0 degrees), else the skew frame nearest to it (explicit
    ``angles`` that never reach 0, with no hold)."""
    plan = frame_plan(spec)
    full = [step.index for step in plan if still_of(step) == "hold"]
    if full:
        return full[0]
    skews = [step for step in plan if step.angle is not None]
    return min(skews, key=lambda step: (step.angle, step.index)).index


ProgressCallback = Callable[[int, int], None]  # (frames_done, frames_total)
SentCallback = Callable[[int], None]  # (frames handed to the encoder)
StopCallback = Callable[[], bool]
Source = str | os.PathLike[str] | bytes | PrefetchedImage


def render_overture(
    foreground: Source | Sequence[Source],
    output: str | os.PathLike[str],
    spec: OvertureSpec,
    output_spec: OutputSpec | None = None,
    *,
    background: Source | None = None,
    thumbnails: str | os.PathLike[str] | None = None,
    poster: str | os.PathLike[str] | None = None,
    on_progress: ProgressCallback | None = None,
    on_sent: SentCallback | None = None,
    should_stop: StopCallback | None = None,
    max_image_pixels: int | None = None,
) -> RenderResult:
    """Render the overture of ``foreground`` (over ``background`` or a colour) to ``output``.

    Parameters
    ----------
    foreground, background : path, bytes or :class:`engine.imagefiles.PrefetchedImage`
        Image files (see :func:`engine.media.load_image`). Without a background the uncovered
        region is ``spec.background_color``. A list (or tuple) of foregrounds is a sequence:
        the first enters over the background as one overture would, and each later image
        enters over the one before it (fitted by ``spec.fit`` and put over the background by
        its alpha), exactly as an overture over a second image, with the spec's composite;
        step k takes ``spec.step_spec(k)`` (:attr:`engine.spec.OvertureSpec.steps`). Each
        image is decoded when its step starts, so memory does not grow with their number.
    output : path
        ``.mp4``, ``.webm``, ``.avi``, ``.gif``, ``.zip``, or a folder (an existing one, or a
        path without suffix) for ``frame_00000.png``, ... (:func:`engine.media.output_format`).
    spec : OvertureSpec
        The overture. The frame size is :func:`engine.fit.output_size`; a foreground of
        another size is fitted by ``spec.fit``, a background by ``cover``.
    output_spec : OutputSpec, optional
        How it is written: the format (which must be the one ``output``'s suffix names; by
        default that one), the thumbnails and the sprite sheet.
    thumbnails : path, optional
        The folder to write a thumbnail per frame into, ``{k:05d}.jpg`` (or ``.webp``), and
        the sprite sheet ``sprite.jpg`` (as ``output_spec`` says); None writes none.
    poster : path, optional
        Where to write the poster, the frame :func:`poster_frame` names (the first that shows
        the whole image): JPEG, or PNG with its alpha for a transparent overture
        (:func:`engine.media.poster_format`); None writes none. Removed with the rest on a
        failure.
    on_progress : callable(frames_done, frames_total), optional
        Called as the output grows: with the encoder's own count where it keeps one, which
        lags behind the frames handed to it by its queue (and its lookahead), else the frames
        written; rising, in the caller's thread.
    on_sent : callable(frames_sent), optional
        Called after each frame is handed to the encoder, with the frames handed so far
        (a lead the encoder repeats itself counts as handed with the frame after it; a hold
        it repeats after the last frame is not handed: it is not in its queue); with
        ``on_progress`` it tells how much of the encoder's work is under way (the
        service's ETA, issue 14).
    should_stop : callable() -> bool, optional
        Polled before each frame, and while the encoder finishes after the last one; true
        raises :class:`RenderCanceled`.
    max_image_pixels : int, optional
        Decompression-bomb limit for each input (:class:`engine.errors.ImageTooLargeError`).

    Returns
    -------
    RenderResult

    Raises
    ------
    SpecError
        A frame side over :data:`engine.spec.MAX_SIDE`, or an fps the format cannot play
        (:func:`engine.output_spec.check_format`), before anything is written.
    OutputFormatError
        ``output``'s suffix names another format than ``output_spec.format``.
    """
    output = Path(output)
    fmt = media.output_format(output)  # refuse an unknown suffix before reading anything
    if output_spec is None:
        output_spec = OutputSpec(format=fmt)
    elif output_spec.format != fmt:
        raise OutputFormatError(
            f"the output {output.name} is not a {output_spec.format} file (its format is {fmt})",
            field="output",
            value=str(output),
        )
    sources: list[Source]
    if isinstance(foreground, (list, tuple)):
        sources = list(foreground)
    else:
        sources = [cast(Source, foreground)]
    if not sources:
        raise ImageError("a sequence needs at least one foreground", field="foreground")
    steps = spec.step_specs(len(sources))
    first, rest = sources[0], sources[1:]
    core = _import_core()
    fg_data = media.read_source(first)
    bg_data = None if background is None else media.read_source(background)
    # The headers give the frame size, so the encoder starts while the pixels are decoded.
    fg_info = media.peek_image(fg_data, max_image_pixels)
    bg_info = None if bg_data is None else media.peek_image(bg_data, max_image_pixels)
    bg_size = None if bg_info is None else (bg_info.width, bg_info.height)
    width, height = output_size((fg_info.width, fg_info.height), bg_size, spec)
    check_frame_size((width, height))
    check_format(spec, fmt)
    # The lead and hold frames at the ends go to ffmpeg once each; it repeats them.
    repeats = media.Repeats(
        repeated_ends(steps[0])[0], repeated_ends(steps[-1])[1], spec.sequence_frames(len(steps))
    )
    encoding = output_spec.encoding(alpha=spec.transparent)

    def open_writer(width: int, height: int) -> media.FrameWriter:
        return media.open_writer(
            output, width, height, spec.fps, repeats=repeats, format=fmt, encoding=encoding
        )

    writer = open_writer(width, height)
    sheet: media.ThumbnailWriter | None = None
    poster_path = None if poster is None else Path(poster)
    poster_index = poster_frame(steps[0])
    wrote_poster: Path | None = None
    done = 0
    try:
        # One input decoded at a time, each fitted to the frame before the next is decoded: the
        # peak holds one input's full-size pixels, not both (see docs/design.md, "Bounds").
        bg = None
        if bg_data is not None:
            # The background (when there is one) decides the frame size: it goes first.
            bg = media.decode_image(bg_data, max_image_pixels, decoded=_decoded(background))[0]
            bg_data = None
            bg_size = _size(bg)
            width, height, writer = _resized(
                writer, (width, height), fg_info, bg_size, spec, open_writer
            )
            bg = media.fit_image(bg, (width, height), "cover")
            if not spec.transparent:  # under transparency it keeps its own alpha
                bg = media.flatten(bg, spec.fill)
        fg = media.decode_image(fg_data, max_image_pixels, decoded=_decoded(first))[0]
        del fg_data  # its pixels are decoded: the bytes can go before the frames are made
        width, height, writer = _resized(
            writer, (width, height), _size(fg), bg_size, spec, open_writer
        )
        fg = media.fit_image(fg, (width, height), spec.fit)
        bgr = writer.channels == "bgr"
        frames_module = core.result()
        total = repeats.total
        channels = "bgr" if bgr else "rgb"
        if rest:
            frames = _sequence_frames(
                frames_module, fg, bg, steps, rest, (width, height), channels, max_image_pixels
            )
        else:
            frames = frames_module.iter_frames(fg, bg, steps[0], channels=channels)
        del fg, bg  # the renderer keeps what it needs
        if thumbnails is not None:
            sheet = media.ThumbnailWriter(
                Path(thumbnails),
                (width, height),
                total,
                width=output_spec.thumbnail_width,
                format=output_spec.thumbnail_format,
                sprite=output_spec.sprite,
                columns=output_spec.sprite_columns,
                bgr=bgr,
            )
        # How far the output is: the encoder's own count when it keeps one (ffmpeg lags behind
        # the frames sent, and repeats the lead and hold only at the end), else the frames
        # written; so the service's ETA comes from the real rate (issue 14). Every report is
        # made in this thread, rising.
        reported = 0

        def report(frames: int) -> None:
            nonlocal reported
            if on_progress is not None and frames > reported:
                reported = frames
                on_progress(frames, total)

        writer.on_encoded = lambda frames: report(min(frames, done))
        while True:
            # Asked before each frame is computed, so a cancel does not wait for a frame.
            if should_stop is not None and should_stop():
                raise RenderCanceled(f"render canceled after {done} of {total} frames", value=done)
            frame = next(frames, None)
            if frame is None:
                break
            writer.write(frame)
            if sheet is not None:
                sheet.add(done, frame)
            if poster_path is not None and done == poster_index:
                wrote_poster = media.write_poster(poster_path, frame, bgr=bgr)
            done += 1
            if on_sent is not None and not writer.repeats_after_last(done - 1):
                on_sent(done)
            encoded = writer.encoded
            report(done if encoded is None else min(encoded, done))
        path = writer.close(should_stop)
        writer.on_encoded = None
        report(done)
        sprite = sheet.finish() if sheet is not None else None
    except BaseException:
        writer.abort()
        if sheet is not None:
            sheet.abort()
        if wrote_poster is not None:
            wrote_poster.unlink(missing_ok=True)
        raise
    encoded_w, encoded_h = media.encoded_size(fmt, width, height)
    return RenderResult(
        output=path,
        format=fmt,
        frames=done,
        width=encoded_w,
        height=encoded_h,
        fps=float(spec.fps),
        thumbnails=sheet.paths if sheet is not None else [],
        sprite=sprite,
        frame_width=width,
        frame_height=height,
        thumbnail_width=sheet.tile_w if sheet is not None else 0,
        thumbnail_height=sheet.tile_h if sheet is not None else 0,
        thumbnail_format=output_spec.thumbnail_format if sheet is not None else None,
        poster=poster_index,
        poster_path=wrote_poster,
    )


def _sequence_frames(
    core: ModuleType,
    fg: np.ndarray,
    bg: np.ndarray | None,
    steps: list[OvertureSpec],
    rest: Sequence[Source],
    size: tuple[int, int],
    channels: str,
    max_image_pixels: int | None,
) -> Iterator[np.ndarray]:
    """The frames of a sequence: step 1 over the background, then each later image entering
    over the one before it (that image, fitted, over the background by its alpha: the first
    frame that showed it whole under ``mask``). Each image is decoded as its step starts; at
    most two are alive (the one entering and the one it enters over)."""
    yield from core.iter_frames(fg, bg, steps[0], channels=channels)
    under = steps[0].replace(composite="mask")
    entered = [fg]  # the image the next one enters over; dropped before the next is decoded
    del fg
    for step, source in zip(steps[1:], rest, strict=True):
        below = core.FrameRenderer(entered.pop(), bg, under).hold()
        data = media.read_source(source)
        image = media.decode_image(data, max_image_pixels, decoded=_decoded(source))[0]
        del data
        entered.append(media.fit_image(image, size, step.fit))
        del image
        yield from core.iter_frames(entered[0], below, step, channels=channels)
        del below


def _resized(
    writer: media.FrameWriter,
    size: tuple[int, int],
    fg: media.ImageInfo | tuple[int, int],
    bg_size: tuple[int, int] | None,
    spec: OvertureSpec,
    open_writer: Callable[[int, int], media.FrameWriter],
) -> tuple[int, int, media.FrameWriter]:
    """The frame size from the decoded sizes, and the writer for it: a new one when an
    orientation only found once the pixels were read (a PNG's late eXIf chunk) changed it."""
    fg_size = (fg.width, fg.height) if isinstance(fg, media.ImageInfo) else fg
    decoded = output_size(fg_size, bg_size, spec)
    if decoded == size:
        return (*size, writer)
    check_frame_size(decoded)
    writer.abort()
    return (*decoded, open_writer(*decoded))


def _decoded(source: Source | None) -> Image.Image | None:
    return source.image() if isinstance(source, PrefetchedImage) else None


def _size(image: np.ndarray) -> tuple[int, int]:
    return (image.shape[1], image.shape[0])


def _import_core() -> Future[ModuleType]:
    """Import :mod:`engine.frames` and load its kernel in a thread, overlapping the image
    decoding, which releases the GIL. That matters when the kernel is numba's JIT (about 0.4 s
    to import numba and load its cache); the ahead-of-time build loads in a millisecond."""
    future: Future[ModuleType] = Future()
    if "engine.frames" in sys.modules:
        future.set_result(sys.modules["engine.frames"])
        return future

    def run() -> None:
        try:
            module = importlib.import_module("engine.frames")
            importlib.import_module("engine.kernels").kernel_build()
            future.set_result(module)
        except BaseException as exc:  # handed to the caller through the future
            future.set_exception(exc)

    threading.Thread(target=run, name="overture-import", daemon=True).start()
    return future
