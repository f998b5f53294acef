"""The PNG frame writer (a folder, or a zip archive of them), the threaded wrapper that
overlaps encoding with rendering, and :func:`open_writer`, which picks the writer the format
table (:data:`engine.media.formats.OUTPUT_FORMATS`) names."""

from __future__ import annotations

import io
import os
import queue
import shutil
import threading
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from engine.errors import OutputFormatError
from engine.media.avi import AviWriter
from engine.media.base import FrameWriter, Repeats, partial_path
from engine.media.ffmpeg import FfmpegWriter
from engine.media.formats import Encoding, format_info, output_format


def open_writer(
    path: str | os.PathLike[str],
    width: int,
    height: int,
    fps: float,
    *,
    queue_frames: int = 2,
    repeats: Repeats | None = None,
    format: str | None = None,
    encoding: Encoding | None = None,
) -> FrameWriter:
    """Open the writer for ``path`` in ``format`` (by default :func:`output_format`'s).

    ``encoding``: codec, crf, preset (for ffmpeg's formats) and ``alpha``, RGBA frames kept
    transparent (:class:`Encoding`; refused by a format without alpha). None: the defaults.

    Files are written under a temporary name beside ``path`` and renamed on :meth:`close`; a
    PNG folder receives ``frame_00000.png``, ``frame_00001.png``, ... directly. Frames are
    handed to the encoder by a thread through a queue of ``queue_frames`` frames.

    ``repeats``: the movie's runs of one frame at its ends (every frame is still written to
    the writer, each repeat as the same array object as its run's frame). ffmpeg is sent each
    run's frame once (:func:`ffmpeg_output_args`); a repeat that is another array is an error.
    A frame given again as the same object is encoded once for PNG frames, whatever the run.

    An ``.avi`` is written by :class:`AviWriter`, without ffmpeg, and takes BGR frames
    (``writer.channels == "bgr"``).
    """
    path = Path(path)
    fmt = output_format(path) if format is None else format
    kind = format_info(fmt)
    if encoding is not None and encoding.alpha and not kind.alpha:
        raise OutputFormatError(f"{fmt} does not keep alpha", field="format", value=fmt)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer: FrameWriter
    if kind.writer == "png":
        writer = PngWriter(path, fmt, partial_path(path) if kind.is_file else None)
    elif kind.writer == "avi":
        writer = AviWriter(path, width, height, fps)
    else:
        writer = FfmpegWriter(path, fmt, width, height, fps, repeats, encoding)
    return ThreadedWriter(writer, queue_frames) if queue_frames > 0 else writer


class PngWriter(FrameWriter):
    """PNG frames, sorted by name, into a folder or (``partial`` given) a zip archive."""

    def __init__(self, path: Path, fmt: str, partial: Path | None) -> None:
        self.path, self.format, self._partial = path, fmt, partial
        self._count = 0
        self._last: tuple[np.ndarray, bytes] | None = None  # a frame given again is not re-encoded
        self._written: list[Path] = []
        self._made_folder = False
        self._zip: zipfile.ZipFile | None = None
        if partial is not None:
            # PNG is already deflated: storing avoids compressing twice.
            self._zip = zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_STORED)
        else:
            self._made_folder = not path.exists()
            path.mkdir(parents=True, exist_ok=True)

    def write(self, frame: np.ndarray) -> None:
        name = f"frame_{self._count:05d}.png"
        self._count += 1
        if self._last is not None and self._last[0] is frame:
            data = self._last[1]
        else:
            buffer = io.BytesIO()
            # Level 1: most of the size for a fraction of the default level's time.
            Image.fromarray(frame).save(buffer, format="PNG", compress_level=1)
            data = buffer.getvalue()
            self._last = (frame, data)
        if self._zip is not None:
            self._zip.writestr(name, data)
        else:
            target = self.path / name
            target.write_bytes(data)
            self._written.append(target)

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        self._last = None
        if self._zip is not None and self._partial is not None:
            self._zip.close()
            os.replace(self._partial, self.path)
        return self.path

    def abort(self) -> None:
        if self._zip is not None and self._partial is not None:
            self._zip.close()
            self._partial.unlink(missing_ok=True)
            return
        for written in self._written:
            written.unlink(missing_ok=True)
        if self._made_folder:
            shutil.rmtree(self.path, ignore_errors=True)


class ThreadedWriter(FrameWriter):
    """Hands frames to ``inner`` from a thread through a bounded queue."""

    _DONE = None

    def __init__(self, inner: FrameWriter, depth: int) -> None:
        self.inner, self.format, self.path = inner, inner.format, inner.path
        self.channels = inner.channels
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._stopping = False
        self._written = 0  # frames the inner writer has finished
        self._thread = threading.Thread(target=self._run, name="overture-writer", daemon=True)
        self._thread.start()

    @property
    def encoded(self) -> int | None:
        """The inner writer's own count (ffmpeg's), else the frames it has finished: not
        the frames queued, so that a PNG's progress is the frames written (issue 14)."""
        inner = self.inner.encoded
        return self._written if inner is None else inner

    def repeats_after_last(self, k: int) -> bool:
        return self.inner.repeats_after_last(k)

    @property
    def on_encoded(self) -> Callable[[int], None] | None:
        return self.inner.on_encoded

    @on_encoded.setter
    def on_encoded(self, callback: Callable[[int], None] | None) -> None:
        self.inner.on_encoded = callback

    def _run(self) -> None:
        while (frame := self._queue.get()) is not None:
            if self._error is None and not self._stopping:
                try:
                    self.inner.write(frame)
                except BaseException as exc:  # re-raised in the caller's thread
                    self._error = exc
                else:
                    self._written += 1

    def write(self, frame: np.ndarray) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(frame)

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        self._queue.put(self._DONE)
        self._thread.join()
        if self._error is not None:
            self.inner.abort()
            raise self._error
        return self.inner.close(should_stop)

    def abort(self) -> None:
        self._stopping = True
        self._drain()
        self.inner.interrupt()
        self._queue.put(self._DONE)
        self._thread.join()
        self.inner.abort()

    def _drain(self) -> None:
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                return
