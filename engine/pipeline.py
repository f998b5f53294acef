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
import shutil
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np
from PIL import Image

from engine import media
from engine.errors import RenderCanceled, SpecError
from engine.fit import output_size
from engine.imagefiles import PrefetchedImage
from engine.plan import repeated_ends
from engine.spec import OvertureSpec, check_format, check_frame_size

# JPEG cannot be taller or wider than this; a longer sprite sheet is not written.
_JPEG_MAX_SIDE = 65_500
#: The largest sprite sheet written, in pixels (4 bytes each while it is built, as Pillow
#: stores RGB): 2**25, 128 MiB. Over it (or over JPEG's 65500 side) no sprite is written.
SPRITE_MAX_PIXELS = 1 << 25


@dataclass(frozen=True)
class ThumbnailSpec:
    """Where and how to write one thumbnail per frame (and a sprite sheet of them all).

    Thumbnails are ``{folder}/{k:05d}.jpg`` (``.webp`` for ``format="webp"``), ``width``
    pixels wide with the frame's aspect ratio, fitted in a box ``width x 4 width``
    (:func:`engine.media.thumbnail_size`); the sprite sheet is ``{folder}/sprite.jpg``, tiles
    row by row, ``sprite_columns`` per row, written when it has at most
    :data:`SPRITE_MAX_PIXELS` pixels and no side over 65500 (:func:`sprite_size`).
    """

    folder: Path
    width: int = 160
    format: str = "jpeg"  # "jpeg" or "webp"
    sprite: bool = True
    sprite_columns: int = 10

    def __post_init__(self) -> None:
        object.__setattr__(self, "folder", Path(self.folder))
        for name in ("width", "sprite_columns"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise SpecError(
                    f"thumbnail {name.replace('_', ' ')} must be a positive integer, got {value!r}",
                    field=f"thumbnail_{name}",
                    value=value,
                )
        if self.format not in media.THUMBNAIL_FORMATS:
            raise SpecError(
                f"thumbnail format must be jpeg or webp, got {self.format!r}",
                field="thumbnail_format",
                value=self.format,
            )


@dataclass(frozen=True)
class SpriteSheet:
    """A grid of all thumbnails in frame order, row by row: frame ``k`` is the tile at
    ``x = (k % columns) * tile_width``, ``y = (k // columns) * tile_height``."""

    path: Path
    columns: int
    rows: int
    tile_width: int
    tile_height: int

    def tile(self, k: int) -> tuple[int, int, int, int]:
        """``(x, y, w, h)`` of frame ``k``'s tile (a WebVTT ``#xywh=`` fragment)."""
        return (
            (k % self.columns) * self.tile_width,
            (k // self.columns) * self.tile_height,
            self.tile_width,
            self.tile_height,
        )


@dataclass(frozen=True)
class RenderResult:
    """What was written.

    ``width`` and ``height`` are the video's as a decoder reads them back: the frame size,
    except that ``mp4`` pads an odd side by one black row or column (:func:`media.encoded_size`).
    ``frame_width`` / ``frame_height`` are the rendered frames' size.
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

    @property
    def duration(self) -> float:
        return self.frames / self.fps


def sprite_size(
    frame_size: tuple[int, int], total: int, width: int, columns: int = 10
) -> tuple[int, int] | None:
    """The sprite sheet's ``(width, height)`` for ``total`` frames of ``frame_size`` with
    thumbnails ``width`` wide, or None when it is not written (over
    :data:`SPRITE_MAX_PIXELS` pixels or JPEG's 65500 side)."""
    tile_w, tile_h = media.thumbnail_size(frame_size, width)
    cols = max(1, min(columns, total))
    rows = max(1, -(-total // cols))
    size = (cols * tile_w, rows * tile_h)
    if max(size) > _JPEG_MAX_SIDE or size[0] * size[1] > SPRITE_MAX_PIXELS:
        return None
    return size


ProgressCallback = Callable[[int, int], None]  # (frames_done, frames_total)
StopCallback = Callable[[], bool]
Source = str | os.PathLike[str] | bytes | PrefetchedImage


def render_overture(
    foreground: Source,
    output: str | os.PathLike[str],
    spec: OvertureSpec,
    *,
    background: Source | None = None,
    thumbnails: ThumbnailSpec | None = None,
    on_progress: ProgressCallback | None = None,
    should_stop: StopCallback | None = None,
    max_image_pixels: int | None = None,
) -> RenderResult:
    """Render the overture of ``foreground`` (over ``background`` or a colour) to ``output``.

    Parameters
    ----------
    foreground, background : path, bytes or :class:`engine.imagefiles.PrefetchedImage`
        Image files (see :func:`engine.media.load_image`). Without a background the uncovered
        region is ``spec.background_color``.
    output : path
        ``.mp4``, ``.webm``, ``.avi``, ``.gif``, ``.zip``, or a folder (an existing one, or a
        path without suffix) for ``frame_00000.png``, ... (:func:`engine.media.output_format`).
    spec : OvertureSpec
        The overture. The frame size is :func:`engine.fit.output_size`; a foreground of
        another size is fitted by ``spec.fit``, a background by ``cover``.
    thumbnails : ThumbnailSpec, optional
        Write a thumbnail per frame and a sprite sheet.
    on_progress : callable(frames_done, frames_total), optional
        Called after each frame is handed to the encoder.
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
        (:func:`engine.spec.check_format`), before anything is written.
    """
    output = Path(output)
    fmt = media.output_format(output)  # refuse an unknown suffix before reading anything
    core = _import_core()
    fg_data = media.read_source(foreground)
    bg_data = None if background is None else media.read_source(background)
    # The headers give the frame size, so the encoder starts while the pixels are decoded.
    fg_info = media.peek_image(fg_data, max_image_pixels)
    bg_info = None if bg_data is None else media.peek_image(bg_data, max_image_pixels)
    bg_size = None if bg_info is None else (bg_info.width, bg_info.height)
    width, height = output_size((fg_info.width, fg_info.height), bg_size, spec)
    check_frame_size((width, height))
    check_format(spec, fmt)
    # The lead and hold frames at the ends go to ffmpeg once each; it repeats them.
    repeats = media.Repeats(*repeated_ends(spec), spec.total_frames)

    writer = media.open_writer(output, width, height, spec.fps, repeats=repeats)
    sheet: _Thumbnails | None = None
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
                writer, (width, height), fg_info, bg_size, spec, output
            )
            bg = media.flatten(media.fit_image(bg, (width, height), "cover"), spec.background_color)
        fg = media.decode_image(fg_data, max_image_pixels, decoded=_decoded(foreground))[0]
        del fg_data
        width, height, writer = _resized(writer, (width, height), _size(fg), bg_size, spec, output)
        fg = media.fit_image(fg, (width, height), spec.fit)
        bgr = writer.channels == "bgr"
        frames_module = core.result()
        total = repeats.total
        frames = frames_module.iter_frames(fg, bg, spec, channels="bgr" if bgr else "rgb")
        del fg, bg  # the renderer keeps what it needs
        if thumbnails is not None:
            sheet = _Thumbnails(thumbnails, (width, height), total, bgr=bgr)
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
            done += 1
            if on_progress is not None:
                on_progress(done, total)
        path = writer.close(should_stop)
        sprite = sheet.finish() if sheet is not None else None
    except BaseException:
        writer.abort()
        if sheet is not None:
            sheet.abort()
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
    )


def _resized(
    writer: media.FrameWriter,
    size: tuple[int, int],
    fg: media.ImageInfo | tuple[int, int],
    bg_size: tuple[int, int] | None,
    spec: OvertureSpec,
    output: Path,
) -> tuple[int, int, media.FrameWriter]:
    """The frame size from the decoded sizes, and the writer for it: a new one when an
    orientation only found once the pixels were read (a PNG's late eXIf chunk) changed it."""
    fg_size = (fg.width, fg.height) if isinstance(fg, media.ImageInfo) else fg
    decoded = output_size(fg_size, bg_size, spec)
    if decoded == size:
        return (*size, writer)
    check_frame_size(decoded)
    writer.abort()
    repeats = media.Repeats(*repeated_ends(spec), spec.total_frames)
    return (*decoded, media.open_writer(output, *decoded, spec.fps, repeats=repeats))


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


class _Thumbnails:
    """Writes each frame's thumbnail as it comes and pastes it into the sprite sheet."""

    def __init__(
        self, spec: ThumbnailSpec, frame_size: tuple[int, int], total: int, *, bgr: bool = False
    ) -> None:
        self.spec = spec
        self._bgr = bgr  # frames come in BGR order: thumbnails are swapped back to RGB
        self.folder = Path(spec.folder)
        self.suffix = media.THUMBNAIL_FORMATS[spec.format]
        self.tile_w, self.tile_h = media.thumbnail_size(frame_size, spec.width)
        self.columns = max(1, min(spec.sprite_columns, total))
        self.rows = max(1, -(-total // self.columns))
        self.paths: list[Path] = []
        self._made_folder = not self.folder.exists()
        self.folder.mkdir(parents=True, exist_ok=True)
        self._last: tuple[np.ndarray, np.ndarray, bytes] | None = None
        size = sprite_size(frame_size, total, spec.width, spec.sprite_columns)
        # Built as a Pillow image (black, like the numpy zeros it replaces): the JPEG encoder
        # reads it as it is, where an array would be copied into one first.
        self._sprite = Image.new("RGB", size) if spec.sprite and size is not None else None
        self._sprite_path = self.folder / "sprite.jpg"

    def add(self, k: int, frame: np.ndarray) -> None:
        if self._last is not None and self._last[0] is frame:
            # A hold or lead frame: iter_frames yields the same array again.
            small, data = self._last[1], self._last[2]
        else:
            small = media.shrink(frame, self.spec.width)
            if self._bgr:
                small = np.ascontiguousarray(small[..., ::-1])
            data = media.encode_still(small, self.spec.format)
            self._last = (frame, small, data)
        path = self.folder / f"{k:05d}.{self.suffix}"
        path.write_bytes(data)
        self.paths.append(path)
        if self._sprite is not None:
            y, x = (k // self.columns) * self.tile_h, (k % self.columns) * self.tile_w
            self._sprite.paste(Image.fromarray(small), (x, y))

    def finish(self) -> SpriteSheet | None:
        self._last = None
        if self._sprite is None:
            return None
        self._sprite_path.write_bytes(media.encode_image(self._sprite, "jpeg", quality=75))
        self._sprite = None
        return SpriteSheet(self._sprite_path, self.columns, self.rows, self.tile_w, self.tile_h)

    def abort(self) -> None:
        for path in self.paths:
            path.unlink(missing_ok=True)
        self._sprite_path.unlink(missing_ok=True)
        if self._made_folder:
            shutil.rmtree(self.folder, ignore_errors=True)
