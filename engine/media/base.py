"""What every frame writer is: :class:`FrameWriter`, the interface each format's writer
implements (as imageio's plugins implement one API), and the pieces they share."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from engine.fit import Size


class Repeats(NamedTuple):
    """Runs of one frame at the ends of a movie of ``total`` frames: frames ``1..first`` are
    frame 0 again, and the last ``last`` frames are the one before them again (an overture's
    lead and hold). ffmpeg is sent each run's frame once and repeats it itself."""

    first: int = 0
    last: int = 0
    total: int = 0

    def repeated(self, k: int) -> bool:
        """Frame ``k`` is a repeat, not sent."""
        return 1 <= k <= self.first or self.held(k)

    def held(self, k: int) -> bool:
        """Frame ``k`` is one of the last run's repeats (the hold)."""
        return self.last > 0 and k >= self.total - self.last


class FrameWriter:
    """Receives ``(H, W, 3)`` uint8 frames (``(H, W, 4)`` RGBA for a transparent overture) in
    order and writes them to one output.

    Use as a context manager, or call :meth:`close` after the last frame (which moves the
    output into place) or :meth:`abort` on failure (which removes everything written).
    """

    format: str
    path: Path
    #: The order of the channels :meth:`write` expects: ``"rgb"``, or ``"bgr"`` for a writer
    #: that stores BGR as it comes (render the frames in that order: no per-frame conversion).
    channels: str = "rgb"

    #: Called by :meth:`close`, in its caller's thread, with the number of frames the encoder
    #: has finished while it still works after the last frame (ffmpeg repeating a hold).
    on_encoded: Callable[[int], None] | None = None

    @property
    def encoded(self) -> int | None:
        """Frames the encoder has finished, for a writer whose encoder lags behind
        :meth:`write` (ffmpeg: its own buffers, and the lead and hold frames it repeats only
        after the last frame is sent); None: every frame written is done."""
        return None

    def repeats_after_last(self, k: int) -> bool:
        """Frame ``k`` is one the encoder makes itself once the last frame is sent (ffmpeg
        repeating a hold): not in its queue before then, so not handed to it."""
        return False

    def write(self, frame: np.ndarray) -> None:
        raise NotImplementedError

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        """Finish the output and move it into place. ``should_stop``: polled while an encoder
        still works after the last frame (ffmpeg repeating a long hold); true aborts and
        raises :class:`RenderCanceled`."""
        raise NotImplementedError

    def abort(self) -> None:
        raise NotImplementedError

    def interrupt(self) -> None:
        """Unblock a :meth:`write` stuck in another thread (before :meth:`abort`)."""

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def partial_path(path: Path) -> Path:
    """The temporary name beside ``path`` an output is written under until it is complete."""
    return path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.part")


def check_frame(frame: np.ndarray, size: Size, channels: int = 3) -> None:
    """Refuse a frame that is not ``(H, W, channels)`` uint8 of ``size`` = ``(W, H)`` (3:
    RGB, 4: RGBA with straight alpha)."""
    if frame.dtype != np.uint8 or frame.shape != (size[1], size[0], channels):
        raise ValueError(
            f"frame must be ({size[1]}, {size[0]}, {channels}) uint8, got {frame.shape} "
            f"{frame.dtype}"
        )
