"""Image files through Pillow alone: the formats accepted, and a decode begun in a thread.

Nothing here imports numpy, so that :class:`PrefetchedImage` can start before the rest of the
engine loads: the command line starts one per input as soon as it has its arguments, then
imports numpy and the engine (about 0.1 s) while Pillow decodes, which releases the GIL (a
1080p PNG takes about 50 ms). A prefetch is only a head start. Whatever goes wrong in it (an
unreadable file, not an image, a truncated one, ...) is left to :mod:`engine.media`, which
reads and decodes the file again and reports it exactly as without a prefetch.
"""

from __future__ import annotations

import io
import os
import threading
from pathlib import Path

from PIL import Image

# Formats Pillow may open. Restricting the list keeps Pillow's other plugins (EPS, which runs
# Ghostscript; PSD; ICO; ...) away from untrusted uploads.
INPUT_FORMATS: tuple[str, ...] = ("JPEG", "PNG", "WEBP", "BMP", "TIFF", "GIF")


class PrefetchedImage:
    """The file at ``path`` read and decoded in a thread from construction on.

    Pass it wherever the engine takes an image path (:func:`engine.pipeline.render_overture`).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = path
        self._data: bytes | None = None
        self._image: Image.Image | None = None
        self._thread = threading.Thread(target=self._run, name="overture-prefetch", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self._data = Path(self.path).read_bytes()
            image = Image.open(io.BytesIO(self._data), formats=list(INPUT_FORMATS))
            image.load()
            self._image = image
        except Exception:  # found and reported again by engine.media, from the file
            self._image = None

    def data(self) -> bytes | None:
        """The file's bytes, or None if it could not be read."""
        self._thread.join()
        return self._data

    def image(self) -> Image.Image | None:
        """The decoded image (not yet oriented or converted), or None if decoding failed."""
        self._thread.join()
        return self._image
