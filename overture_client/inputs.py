"""What a submit accepts as an image: a path, bytes, a binary file object or a PIL image.

Each becomes ``(filename, bytes, media type)`` for a multipart part. The bytes are read once,
so that a retried submit sends exactly the same request (the service's idempotency
fingerprint is the files' sha256). Pillow is optional: a ``PIL.Image.Image`` can only exist
if the caller imported Pillow, so it is recognised through ``sys.modules`` and this module
never imports it itself unless it must encode one.
"""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path
from typing import IO, Any, TypeAlias

#: Anything :func:`image_part` takes.
# (a ``PIL.Image.Image`` too, which is ``Any`` here: Pillow is optional)
ImageInput: TypeAlias = str | os.PathLike[str] | bytes | bytearray | memoryview | IO[bytes] | Any

# Leading bytes of the formats the service decodes, for the part's media type.
_SIGNATURES: tuple[tuple[bytes, str, str], ...] = (
    (b"\x89PNG\r\n\x1a\n", "image/png", ".png"),
    (b"\xff\xd8\xff", "image/jpeg", ".jpg"),
    (b"GIF87a", "image/gif", ".gif"),
    (b"GIF89a", "image/gif", ".gif"),
    (b"BM", "image/bmp", ".bmp"),
    (b"II*\x00", "image/tiff", ".tif"),
    (b"MM\x00*", "image/tiff", ".tif"),
)


def media_type_of(data: bytes) -> tuple[str, str]:
    """``(media type, suffix)`` from the leading bytes; unknown data is octet-stream (the
    service decides by content, not by this)."""
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "image/webp", ".webp"
    for signature, media_type, suffix in _SIGNATURES:
        if data.startswith(signature):
            return media_type, suffix
    return "application/octet-stream", ""


def _is_pil_image(value: object) -> bool:
    image_module = sys.modules.get("PIL.Image")
    return image_module is not None and isinstance(value, image_module.Image)


def _pil_png(image: Any) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()


def image_part(value: ImageInput, role: str) -> tuple[str, bytes, str]:
    """``(filename, data, media type)`` of one image input; ``role`` (``foreground``,
    ``background``) names the file when the input has no name of its own.

    Raises :class:`TypeError` for anything else (a str is a path, never image data).
    """
    name: str | None = None
    if isinstance(value, str | os.PathLike):
        path = Path(value)
        data, name = path.read_bytes(), path.name
    elif isinstance(value, bytes | bytearray | memoryview):
        data = bytes(value)
    elif _is_pil_image(value):
        data = _pil_png(value)
    elif hasattr(value, "read"):
        data = value.read()
        if not isinstance(data, bytes):
            raise TypeError(f"the {role} file object must be opened in binary mode")
        file_name = getattr(value, "name", None)
        if isinstance(file_name, str):
            name = Path(file_name).name
    else:
        raise TypeError(
            f"{role} must be a path, bytes, a binary file object or a PIL image, "
            f"not {type(value).__name__}"
        )
    media_type, suffix = media_type_of(data)
    return name or f"{role}{suffix}", data, media_type
