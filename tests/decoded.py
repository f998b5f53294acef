"""What a decoder reads back from a video file: ffmpeg's own description of the stream (its
``-i`` report: codec, tag, pixel format, size, VP9's alpha flag) and the frames decoded to
RGBA. ffprobe is not bundled, so the report is parsed; the decoder is the bundled ffmpeg's
(libvpx for VP9, whose alpha plane ffmpeg's native decoder drops)."""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import imageio_ffmpeg
import numpy as np

FFMPEG = imageio_ffmpeg.get_ffmpeg_exe()


@dataclass(frozen=True)
class Stream:
    codec: str
    tag: str | None
    pix_fmt: str
    width: int
    height: int
    alpha_mode: bool


def _top_level_parts(text: str) -> list[str]:
    """``text`` split at the commas outside parentheses."""
    parts, depth, start = [], 0, 0
    for i, char in enumerate(text):
        if char == "(":
            depth += 1
        elif char == ")":
            depth -= 1
        elif char == "," and depth == 0:
            parts.append(text[start:i].strip())
            start = i + 1
    parts.append(text[start:].strip())
    return parts


def probe(path: Path) -> Stream:
    """The first video stream of ``path`` as ffmpeg describes it."""
    report = subprocess.run(
        [FFMPEG, "-hide_banner", "-i", str(path)], capture_output=True, text=True, check=False
    ).stderr
    line = next(line for line in report.splitlines() if "Video:" in line)
    parts = _top_level_parts(line.split("Video:", 1)[1])
    codec = parts[0].split()[0]
    tag = re.search(r"\((\w{4}) / 0x", parts[0])
    pix_fmt = parts[1].split("(")[0].strip()
    size = next(re.match(r"(\d+)x(\d+)", p) for p in parts[2:] if re.match(r"\d+x\d+", p))
    assert size is not None
    return Stream(
        codec=codec,
        tag=tag.group(1) if tag else None,
        pix_fmt=pix_fmt,
        width=int(size.group(1)),
        height=int(size.group(2)),
        alpha_mode=re.search(r"alpha_mode\s*:\s*1", report) is not None,
    )


def decode_rgba(path: Path) -> np.ndarray:
    """Every frame of ``path`` as ``(frames, H, W, 4)`` uint8 RGBA, one per stored frame
    (no frame rate conversion); VP9 through libvpx so that its alpha plane is read."""
    stream = probe(path)
    decoder = ["-c:v", "libvpx-vp9"] if stream.codec == "vp9" else []
    raw = subprocess.run(
        [FFMPEG, "-hide_banner", "-loglevel", "error", *decoder, "-i", str(path),
         "-fps_mode", "passthrough", "-f", "rawvideo", "-pix_fmt", "rgba", "-"],
        capture_output=True, check=True,
    ).stdout  # fmt: skip
    frame = stream.width * stream.height * 4
    assert len(raw) % frame == 0
    return np.frombuffer(raw, np.uint8).reshape(-1, stream.height, stream.width, 4)
