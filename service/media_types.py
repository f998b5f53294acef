"""What a stored file is to HTTP: its Content-Type and Content-Disposition, one table for the
API (which serves or redirects to the files) and the worker (which stores them with these
headers, so that a presigned download answers with them too)."""

from __future__ import annotations

import mimetypes
from pathlib import PurePosixPath
from urllib.parse import quote

from engine.media import FILE_FORMATS, OUTPUT_FORMATS

# Each one-file format's media type, from the format table.
MEDIA_TYPES: dict[str, str] = {
    name: media_type
    for name in FILE_FORMATS
    if (media_type := OUTPUT_FORMATS[name].media_type) is not None
}
# By suffix, for the other outputs (thumbnails, sprite, poster, WebVTT), set here rather than
# read from the machine's mime.types, which differs between hosts.
_BY_SUFFIX: dict[str, str] = {
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".png": "image/png",
    ".webp": "image/webp",
    ".gif": "image/gif",
    ".vtt": "text/vtt; charset=utf-8",
}
OCTET_STREAM = "application/octet-stream"


def video_filename(job_id: str, format: str, foreground_name: str | None = None) -> str:
    """The download's name: ``<foreground's stem>-overture.<ext>`` (``chelsea-overture.mp4``)
    when the upload had a name, else ``overture-<job id>.<ext>``."""
    suffix = OUTPUT_FORMATS[format].suffix
    stem = PurePosixPath(foreground_name).stem if foreground_name else ""
    stem = "".join(ch for ch in stem if ch not in '"\\').strip(" .")[:80]
    return f"{stem}-overture{suffix}" if stem else f"overture-{job_id}{suffix}"


def media_type_of(name: str, format: str | None = None) -> str:
    """The Content-Type of a stored output: the format's (the video, ``format`` given), else
    by the name's suffix."""
    if format is not None and format in MEDIA_TYPES:
        return MEDIA_TYPES[format]
    suffix = PurePosixPath(name).suffix.lower()
    return _BY_SUFFIX.get(suffix) or mimetypes.guess_type(name)[0] or OCTET_STREAM


def content_disposition(kind: str, filename: str | None = None) -> str:
    """``attachment`` / ``inline`` with a file name, as Starlette's FileResponse writes it
    (so that a download is named alike from the files folder and from a bucket):
    ``filename="..."`` when it is plain ASCII, else RFC 5987 ``filename*`` (the uploaded
    foreground's name can be in any script: ``café-overture.mp4``)."""
    if not filename:
        return kind
    quoted = quote(filename)
    if quoted != filename:
        return f"{kind}; filename*=utf-8''{quoted}"
    return f'{kind}; filename="{filename}"'
