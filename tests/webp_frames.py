"""Reading an animated WebP's frames from its RIFF chunks (the container's specification),
independently of any WebP library: each ``ANMF`` chunk is one frame with its duration."""

from __future__ import annotations

import struct
from pathlib import Path


def webp_durations(path: Path) -> list[int]:
    """The duration in milliseconds of each frame of an animated WebP (``ANMF`` chunks), in
    order; empty for a still WebP (what the encoder writes when every frame is the same)."""
    data = Path(path).read_bytes()
    if data[:4] != b"RIFF" or data[8:12] != b"WEBP":
        raise ValueError(f"{path} is not a WebP file")
    durations: list[int] = []
    at = 12
    while at + 8 <= len(data):
        kind, size = data[at : at + 4], struct.unpack("<I", data[at + 4 : at + 8])[0]
        if kind == b"ANMF":
            body = data[at + 8 : at + 8 + 16]
            durations.append(int.from_bytes(body[12:15], "little"))
        at += 8 + size + (size & 1)
    return durations


def webp_frames_at(path: Path, fps: float) -> int | None:
    """How many frames at ``fps`` the animation lasts: the animated WebP encoder merges
    identical consecutive frames (a hold) into one frame of their total duration. None for a
    still (every frame was the same one, so libwebp wrote a single image)."""
    durations = webp_durations(path)
    return round(sum(durations) * fps / 1000) if durations else None
