"""The WebVTT track of a job's sprite sheet: frame k covers k/fps .. (k+1)/fps and points at
its tile (what players use for scrubbing previews). Built from the job's stored output, by
the API (local files) or by the worker, which stores it beside the sprite (objects)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from engine.media import SpriteSheet


def _timestamp(seconds: float) -> str:
    millis = round(seconds * 1000)
    hours, millis = divmod(millis, 3_600_000)
    minutes, millis = divmod(millis, 60_000)
    secs, millis = divmod(millis, 1000)
    return f"{hours:02d}:{minutes:02d}:{secs:02d}.{millis:03d}"


def webvtt(
    job_id: str, frames: int, fps: float, sprite: dict[str, Any], sprite_url: str | None = None
) -> str:
    """Cues of frame k, from k/fps to (k+1)/fps, pointing at its tile of the sprite (the
    engine's :meth:`SpriteSheet.tile`, rebuilt from the stored sprite mapping) at
    ``sprite_url`` (default the plain path; a signed link with auth on)."""
    sprite_url = sprite_url or f"/v1/jobs/{job_id}/sprite.jpg"
    sheet = SpriteSheet(
        Path(sprite["path"]),
        sprite["columns"],
        sprite["rows"],
        sprite["tile_width"],
        sprite["tile_height"],
    )
    lines = ["WEBVTT", ""]
    for k in range(frames):
        x, y, w, h = sheet.tile(k)
        lines += [
            f"{_timestamp(k / fps)} --> {_timestamp((k + 1) / fps)}",
            f"{sprite_url}#xywh={x},{y},{w},{h}",
            "",
        ]
    return "\n".join(lines)


def track_of(job_id: str, output: dict[str, Any], sprite_url: str | None = None) -> str | None:
    """The job's WebVTT from its ``output`` mapping (the sprite at ``sprite_url``, default
    its plain path); None when it has no sprite sheet."""
    sprite = output.get("sprite")
    if not sprite:
        return None
    thumbnails = output.get("thumbnails")
    frames = int(thumbnails["count"]) if thumbnails else int(output["frames"])
    return webvtt(job_id, frames or int(output["frames"]), float(output["fps"]), sprite, sprite_url)


# The name of the stored track, relative to the job (beside the thumbnails).
VTT_NAME = "thumbnails.vtt"
