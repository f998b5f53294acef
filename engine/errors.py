"""Errors raised by the engine.

Every error carries the offending value so that callers (the command line, the service)
can report it without guessing::

    EngineError (ValueError)
    ├── SpecError            a field of an OvertureSpec is out of range or of the wrong kind
    ├── ColorError           a colour string that is not #rrggbb, a CSS name or r,g,b
    ├── ImageError           an input image that cannot be used
    │   ├── ImageDecodeError     not an image, corrupt, truncated, empty, mislabelled
    │   └── ImageTooLargeError   more pixels than the decompression-bomb limit allows
    ├── OutputFormatError    an output path whose extension names no known format
    └── RenderCanceled       the caller's ``should_stop`` asked the render to stop
"""

from __future__ import annotations


class EngineError(ValueError):
    """Base class of every error the engine raises on purpose."""

    def __init__(self, message: str, *, field: str | None = None, value: object = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field
        self.value = value


class SpecError(EngineError):
    """A field of an :class:`engine.spec.OvertureSpec` is invalid."""


class ColorError(SpecError):
    """A colour string could not be parsed."""


class ImageError(EngineError):
    """An input image cannot be used."""


class ImageDecodeError(ImageError):
    """The bytes are not a decodable image (corrupt, truncated, empty or mislabelled)."""


class ImageTooLargeError(ImageError):
    """The image has more pixels than the configured limit."""

    def __init__(self, message: str, *, pixels: int, limit: int, field: str | None = None) -> None:
        super().__init__(message, field=field, value=pixels)
        self.pixels = pixels
        self.limit = limit


class OutputFormatError(EngineError):
    """The output path names no format the engine can write."""


class RenderCanceled(EngineError):
    """The render was stopped because ``should_stop()`` returned true."""
