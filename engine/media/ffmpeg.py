"""The ffmpeg writer: the command and its encoder arguments per format, the binary, and
:class:`FfmpegWriter`, which pipes raw frames (rgb24, or yuv420p from :mod:`engine.yuv`) into
one ffmpeg process per output."""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import functools
import importlib.resources
import os
import re
import signal
import subprocess
import tempfile
import threading
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import numpy as np

from engine.errors import OutputFormatError, RenderCanceled
from engine.kernels import rgb_to_yuv420
from engine.media.base import FrameWriter, Repeats, check_frame, partial_path
from engine.media.formats import OUTPUT_FORMATS, Encoding
from engine.yuv import yuv420_bytes, yuv420_size


def ffmpeg_output_args(
    fmt: str,
    width: int,
    height: int,
    repeats: Repeats | None = None,
    pixels: str = "rgb24",
    encoding: Encoding | None = None,
) -> list[str]:
    """The ffmpeg encoder and muxer arguments used for ``fmt`` (after ``-i``).

    ``mp4``: H.264 (libx264, preset veryfast, CRF 20), or HEVC (libx265, veryfast, CRF 24,
    tagged ``hvc1``) or AV1 (SVT-AV1, preset 8, CRF 32), yuv420p with the BT.709 matrix and
    tags, ``+faststart`` so browsers start playing before the download ends. ``webm``: VP9
    (libvpx, CRF 32, constant quality, ``-deadline good -cpu-used 4 -row-mt 1``), yuv420p, or
    yuva420p with ``-auto-alt-ref 0`` for alpha (libvpx keeps the alpha plane as a second
    stream, which browsers read). ``avi``: uncompressed ``rawvideo`` bgr24, like the paper's
    movies. ``gif``: a palette per frame (``palettegen=stats_mode=single`` /
    ``paletteuse=new=1``) so nothing is buffered and photographs do not band; with alpha the
    palette reserves a transparent entry and pixels under half opaque take it. ``mov``: ProRes
    4444 (``prores_ks``, yuv444p10le, or yuva444p10le with 16-bit alpha). ``apng``: rgb24 or
    rgba, lossless, looping. ``webp``: animated lossy WebP at quality 90, yuv420p or yuva420p.
    ``encoding``: the codec, crf, preset and alpha (:class:`Encoding`; None: the defaults).

    ``pixels``: what the input frames are, ``rgb24`` (the colour conversion and the even-size
    padding are ffmpeg's ``pad`` and ``scale`` filters), ``rgba`` (straight alpha: a
    transparent overture) or ``yuv420p`` (:mod:`engine.yuv`, for ``mp4`` and ``webm``: the
    frames arrive converted and padded, and no filter is needed).
    ``repeats``: the frames at the ends that are not sent are made by ffmpeg's ``tpad``
    (``clone``) at the end of the filter chain, after any colour conversion, so each run's
    frame is converted once; the encoder still receives every frame.
    """
    encoding = encoding or Encoding()
    args = _encoder_args(fmt, width, height, encoding)
    if pixels == "yuv420p":
        if encoding.alpha or not sends_yuv420(fmt, width, height):
            raise OutputFormatError(f"{fmt} is not encoded from yuv420p frames", value=fmt)
        at = args.index("-vf")
        args = args[:at] + args[at + 2 :]
    if repeats is None or not (repeats.first or repeats.last):
        return args
    tpad = f"tpad=start_mode=clone:start={repeats.first}:stop_mode=clone:stop={repeats.last}"
    if "-vf" not in args:
        return ["-vf", tpad, *args]
    at = args.index("-vf") + 1
    return [*args[:at], f"{args[at]},{tpad}", *args[at + 1 :]]


def sends_yuv420(fmt: str, width: int, height: int, *, alpha: bool = False) -> bool:
    """The writer sends ffmpeg BT.709 yuv420p frames (:mod:`engine.yuv`): for mp4 (odd sides
    padded, as it pads them anyway) and for opaque webm of even size (VP9 keeps an odd side
    odd, and gets rgb24 then; alpha gets rgba)."""
    if alpha:
        return False
    return fmt == "mp4" or (fmt == "webm" and yuv420_size(width, height) == (width, height))


# The colour tags of BT.709 limited range: of the encoded stream, and of yuv420p input frames.
_BT709_TAGS = ("-colorspace", "bt709", "-color_primaries", "bt709", "-color_trc", "bt709",
               "-color_range", "tv")  # fmt: skip


def _encoder_args(fmt: str, width: int, height: int, encoding: Encoding) -> list[str]:
    kind = OUTPUT_FORMATS.get(fmt)
    if kind is None or kind.writer == "png":
        raise OutputFormatError(f"ffmpeg does not write {fmt!r}", value=fmt)
    codec = kind.codec(encoding.codec)  # the format table's -c:v
    crf = str(encoding.crf if encoding.crf is not None else codec.crf[2]) if codec.crf else ""
    preset = encoding.preset or codec.preset or ""
    alpha = encoding.alpha

    def bt709(pix_fmt: str) -> str:
        return f"scale=out_color_matrix=bt709:out_range=tv,format={pix_fmt}"

    tags = list(_BT709_TAGS)
    if fmt == "mp4":
        pad = "pad=ceil(iw/2)*2:ceil(ih/2)*2," if width % 2 or height % 2 else ""
        quiet = ["-x265-params", "log-level=error"] if codec.name == "hevc" else []
        tag = ["-tag:v", codec.tag] if codec.tag else []
        return [
            "-vf",
            pad + bt709("yuv420p"),
            "-c:v",
            codec.encoder,
            "-preset",
            preset,
            "-crf",
            crf,
            *quiet,
            *tag,
            "-pix_fmt",
            "yuv420p",
            *tags,
            "-movflags",
            "+faststart",
            "-f",
            "mp4",
        ]
    if fmt == "webm":
        pix_fmt = "yuva420p" if alpha else "yuv420p"
        return [
            "-vf",
            bt709(pix_fmt),
            "-c:v",
            codec.encoder,
            "-crf",
            crf,
            "-b:v",
            "0",
            "-deadline",
            "good",
            "-cpu-used",
            "4",
            "-row-mt",
            "1",
            *(["-auto-alt-ref", "0"] if alpha else []),
            "-pix_fmt",
            pix_fmt,
            *tags,
            "-f",
            "webm",
        ]
    if fmt == "avi":
        return ["-c:v", codec.encoder, "-pix_fmt", "bgr24", "-f", "avi"]
    if fmt == "gif":
        if alpha:
            graph = (
                "split[a][b];[a]palettegen=stats_mode=single:reserve_transparent=1[p];"
                "[b][p]paletteuse=new=1:alpha_threshold=128"
            )
        else:
            graph = "split[a][b];[a]palettegen=stats_mode=single[p];[b][p]paletteuse=new=1"
        return ["-vf", graph, "-loop", "0", "-f", "gif"]
    if fmt == "mov":
        pix_fmt = "yuva444p10le" if alpha else "yuv444p10le"
        return [
            "-vf",
            bt709(pix_fmt),
            "-c:v",
            codec.encoder,
            "-profile:v",
            "4444",
            "-vendor",
            "apl0",
            *(["-alpha_bits", "16"] if alpha else []),
            "-pix_fmt",
            pix_fmt,
            *tags,
            "-f",
            "mov",
        ]
    if fmt == "apng":
        return ["-c:v", codec.encoder, "-pix_fmt", "rgba" if alpha else "rgb24", "-plays", "0",
                "-f", "apng"]  # fmt: skip
    if fmt == "webp":
        return ["-c:v", codec.encoder, "-lossless", "0", "-quality", "90", "-pix_fmt",
                "yuva420p" if alpha else "yuv420p", "-loop", "0", "-f", "webp"]  # fmt: skip
    raise OutputFormatError(f"ffmpeg does not write {fmt!r}", value=fmt)


def ffmpeg_command(
    fmt: str,
    width: int,
    height: int,
    fps: float,
    output: str,
    source: str = "-",
    repeats: Repeats | None = None,
    pixels: str = "rgb24",
    encoding: Encoding | None = None,
) -> list[str]:
    """The whole ffmpeg command reading raw frames from ``source`` (stdin by default):
    ``rgb24`` or ``rgba`` of ``width x height``, or ``yuv420p`` planes of the even size, tagged
    BT.709 limited range (see :func:`ffmpeg_output_args`)."""
    rate = Fraction(fps).limit_denominator(1001)
    if pixels == "yuv420p":
        width, height = yuv420_size(width, height)
        tags = list(_BT709_TAGS)
    elif pixels in ("rgb24", "rgba"):
        tags = []
    else:
        raise OutputFormatError(
            f"ffmpeg is sent rgb24, rgba or yuv420p, not {pixels!r}", value=pixels
        )
    return [
        ffmpeg_exe(),
        "-hide_banner",
        "-loglevel",
        "error",
        "-y",
        "-f",
        "rawvideo",
        "-pix_fmt",
        pixels,
        *tags,
        "-s",
        f"{width}x{height}",
        "-r",
        f"{rate.numerator}/{rate.denominator}",
        "-i",
        source,
        *ffmpeg_output_args(fmt, width, height, repeats, pixels, encoding),
        output,
    ]


@functools.cache
def ffmpeg_exe() -> str:
    """The ffmpeg binary imageio-ffmpeg ships (or the one ``IMAGEIO_FFMPEG_EXE`` names).

    imageio-ffmpeg's own lookup runs ``ffmpeg -version`` to check the binary, 20 ms of every
    command-line render; its wheel's binary (:func:`bundled_ffmpeg`) is taken as it is when it
    is there.
    """
    import imageio_ffmpeg

    if not os.environ.get("IMAGEIO_FFMPEG_EXE"):
        bundled = bundled_ffmpeg()
        if bundled is not None:
            return str(bundled)
    return str(imageio_ffmpeg.get_ffmpeg_exe())


def bundled_ffmpeg() -> Path | None:
    """The executable ``ffmpeg-*`` file in imageio-ffmpeg's ``binaries`` package folder (what
    its wheel ships), found through :mod:`importlib.resources` rather than imageio-ffmpeg's
    private helpers; None when there is none (an sdist install, another platform's wheel)."""
    try:
        folder = importlib.resources.files("imageio_ffmpeg.binaries")
    except ModuleNotFoundError:
        return None
    with importlib.resources.as_file(folder) as path:
        found = sorted(p for p in Path(path).glob("ffmpeg-*") if p.is_file())
    return next((p for p in found if os.access(p, os.X_OK)), None)


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


_LIBC = _libc()  # loaded at import: the child must not dlopen between fork and exec
_PR_SET_PDEATHSIG = 1


def _die_with_this_thread() -> Callable[[], None] | None:
    """A ``preexec_fn`` asking Linux to SIGKILL the child when the thread that started it
    ends (its process killed included): an encoder left behind by a killed worker would be
    re-parented to init and go on eating memory. None where ``prctl`` does not exist.

    Linux ties the signal to the creating *thread*: the writer is opened by the render's own
    thread, which outlives it (a render ends by closing or aborting its writer)."""
    if _LIBC is None or not hasattr(_LIBC, "prctl"):
        return None
    parent = os.getpid()
    prctl = _LIBC.prctl

    def setup() -> None:
        prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != parent:  # the parent died before the request was in place
            os._exit(1)

    return setup


_STOP_POLL_SECONDS = 0.05
_NO_SPACE = re.compile(r"No space left on device", re.I)
_OUT_OF_MEMORY = re.compile(r"malloc of size \d+ failed|Cannot allocate memory|out of memory", re.I)


class FfmpegWriter(FrameWriter):
    def __init__(
        self,
        path: Path,
        fmt: str,
        width: int,
        height: int,
        fps: float,
        repeats: Repeats | None,
        encoding: Encoding | None = None,
    ) -> None:
        self.path, self.format, self._size = path, fmt, (width, height)
        encoding = encoding or Encoding()
        # An encoder whose own count stays 0 to the end (Codec.counts_frames: libwebp_anim)
        # has its progress from the frames that entered it: ffmpeg writes a line of two bytes
        # to a stats file for each (-stats_enc_pre). It is sent the hold's frames too (not
        # tpad's clones, which libwebp_anim encodes far slower).
        self._counts_frames = OUTPUT_FORMATS[fmt].codec(encoding.codec).counts_frames
        self._entered: Path | None = None
        if repeats is not None and not self._counts_frames:
            repeats = repeats._replace(last=0)
        self._channels = 4 if encoding.alpha else 3
        self._partial = partial_path(path)
        self._repeats = repeats
        self._count = 0
        self._sent: np.ndarray | None = None  # the last frame sent, which ffmpeg may repeat
        # mp4 / webm frames go converted to yuv420p (half the bytes, no conversion in ffmpeg)
        yuv = sends_yuv420(fmt, width, height, alpha=encoding.alpha)
        self._yuv = np.empty(yuv420_bytes(width, height), np.uint8) if yuv else None
        pixels = "rgba" if encoding.alpha else "rgb24" if self._yuv is None else "yuv420p"
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 (lives as long as ffmpeg)
        command = ffmpeg_command(
            fmt,
            width,
            height,
            fps,
            str(self._partial),
            repeats=repeats,
            pixels=pixels,
            encoding=encoding,
        )
        # ffmpeg reports the frames it has encoded ("frame=N" lines on stdout, 10 times a
        # second): how far the output really is, which the frames sent are not.
        command[1:1] = ["-nostats", "-progress", "pipe:1", "-stats_period", "0.1"]
        if not self._counts_frames:
            handle, name = tempfile.mkstemp(prefix="overture-encoder-", suffix=".stats")
            os.close(handle)
            self._entered = Path(name)
            at = command.index(str(self._partial))
            command[at:at] = ["-stats_enc_pre", name, "-stats_enc_pre_fmt", "."]
        self._process = subprocess.Popen(
            command,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            preexec_fn=_die_with_this_thread(),
        )
        self._encoded = 0
        self._reporter = threading.Thread(
            target=self._read_progress, name="ffmpeg-progress", daemon=True
        )
        self._reporter.start()
        if hasattr(fcntl, "F_SETPIPE_SZ") and self._process.stdin is not None:
            # A 1 MiB pipe instead of 64 KiB: sixteen times fewer wake-ups per 1080p frame.
            with contextlib.suppress(OSError):
                fcntl.fcntl(self._process.stdin.fileno(), fcntl.F_SETPIPE_SZ, 1 << 20)

    @property
    def encoded(self) -> int | None:
        if self._entered is None:
            return self._encoded
        try:
            return self._entered.stat().st_size // 2  # ".\n" a frame
        except OSError:
            return 0

    def _read_progress(self) -> None:
        """ffmpeg's ``-progress`` lines, read by a thread: ``frame=N`` is its count."""
        assert self._process.stdout is not None
        for line in self._process.stdout:
            if line.startswith(b"frame="):
                with contextlib.suppress(ValueError):
                    self._encoded = int(line[6:])

    def repeats_after_last(self, k: int) -> bool:
        return self._repeats is not None and self._repeats.held(k)

    def write(self, frame: np.ndarray) -> None:
        k = self._count
        self._count += 1
        if self._repeats is not None and self._repeats.repeated(k):
            if frame is not self._sent:
                raise ValueError(f"frame {k} is not the frame that ffmpeg repeats there")
            return
        check_frame(frame, self._size, self._channels)
        assert self._process.stdin is not None
        data = np.ascontiguousarray(frame) if self._yuv is None else rgb_to_yuv420(frame, self._yuv)
        try:
            self._process.stdin.write(data.data.cast("B"))
        except (BrokenPipeError, ValueError):
            raise self._failure() from None
        self._sent = frame if self._repeats is not None else None

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        assert self._process.stdin is not None
        self._sent = None
        if self._repeats is not None and self._count != self._repeats.total:
            total = self._repeats.total
            self.abort()
            raise ValueError(f"{self._count} frames written of the {total} the repeats assume")
        with contextlib.suppress(BrokenPipeError):
            self._process.stdin.close()
        if self._wait(should_stop) != 0:
            error = self._failure()
            self.abort()
            raise error
        self._stderr.close()
        self._forget_stats()
        os.replace(self._partial, self.path)
        return self.path

    def _forget_stats(self) -> None:
        if self._entered is not None:
            self._entered.unlink(missing_ok=True)

    def _wait(self, should_stop: Callable[[], bool] | None) -> int:
        """ffmpeg's exit status; while it runs, ``should_stop`` is asked every
        :data:`_STOP_POLL_SECONDS` (its tail can be a thousand repeated frames to encode)."""
        told = 0
        while True:
            try:
                return self._process.wait(timeout=_STOP_POLL_SECONDS)
            except subprocess.TimeoutExpired:
                encoded = self.encoded or 0
                if self.on_encoded is not None and encoded > told:
                    told = encoded
                    self.on_encoded(told)
                if should_stop is not None and should_stop():
                    self.abort()
                    raise RenderCanceled(
                        f"render canceled while ffmpeg encoded the last of {self._count} frames",
                        value=self._count,
                    ) from None

    def interrupt(self) -> None:
        self._process.kill()

    def abort(self) -> None:
        self._process.kill()
        self._process.wait()
        if self._process.stdin is not None:
            with contextlib.suppress(BrokenPipeError):
                self._process.stdin.close()
        self._stderr.close()
        self._forget_stats()
        self._partial.unlink(missing_ok=True)

    def _failure(self) -> RuntimeError | MemoryError | OSError:
        """ffmpeg's error: its last line, or the allocation that failed when it ran out of
        memory (its first line then; the last only says that nothing was written), or an
        ``OSError`` ENOSPC when it found the disk full."""
        self._process.wait()
        self._stderr.seek(0)
        lines = self._stderr.read().decode(errors="replace").strip().splitlines()
        short = [line for line in lines if _OUT_OF_MEMORY.search(line)]
        if short:
            return MemoryError(f"ffmpeg ran out of memory writing {self.format}: {short[0]}")
        full = [line for line in lines if _NO_SPACE.search(line)]
        if full:
            return OSError(errno.ENOSPC, f"ffmpeg could not write {self.format}: {full[0]}")
        detail = lines[-1] if lines else f"exit status {self._process.returncode}"
        return RuntimeError(f"ffmpeg could not write {self.format}: {detail}")
