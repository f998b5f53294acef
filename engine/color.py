"""Background colours: ``#rrggbb`` (or ``#rgb``), CSS colour names, or ``r,g,b``."""

from __future__ import annotations

import re

from PIL import ImageColor

from engine.errors import ColorError

RGB = tuple[int, int, int]
#: The background colour that is none: the frames keep an alpha channel.
TRANSPARENT = "transparent"

_TRIPLET = re.compile(r"^\s*(\d{1,3})\s*,\s*(\d{1,3})\s*,\s*(\d{1,3})\s*$")
_HEX = re.compile(r"^#(?:[0-9a-fA-F]{3}|[0-9a-fA-F]{6})$")


def parse_background(text: str | RGB | list[int]) -> RGB | str:
    """A background colour: :func:`parse_color`'s triple, or :data:`TRANSPARENT` for
    ``transparent`` (any case, spaces around)."""
    if isinstance(text, str) and text.strip().lower() == TRANSPARENT:
        return TRANSPARENT
    try:
        return parse_color(text)
    except ColorError as exc:
        message = exc.message.replace("or r,g,b", "r,g,b or transparent")
        raise ColorError(message, value=exc.value) from None


def parse_color(text: str | RGB | list[int]) -> RGB:
    """Parse a colour into an ``(r, g, b)`` triple of 0..255 integers.

    Accepts ``#rrggbb`` / ``#rgb``, any CSS colour name (``red``, ``rebeccapurple``), or
    ``r,g,b`` with each part 0..255. A triple or list of three integers passes through after a
    range check. The paper's default fill is black, ``(0, 0, 0)``.
    """
    if isinstance(text, (tuple, list)):
        if len(text) == 3 and all(isinstance(c, int) and 0 <= c <= 255 for c in text):
            return (int(text[0]), int(text[1]), int(text[2]))
        raise ColorError(f"colour {text!r} is not three integers 0..255", value=text)
    if not isinstance(text, str):
        raise ColorError(f"colour {text!r} is not a string", value=text)
    match = _TRIPLET.match(text)
    if match:
        parts = tuple(int(p) for p in match.groups())
        if all(0 <= p <= 255 for p in parts):
            return parts  # type: ignore[return-value]
        raise ColorError(f"colour {text!r}: each of r,g,b must be 0..255", value=text)
    stripped = text.strip()
    is_name = stripped.isalpha() and stripped.lower() in ImageColor.colormap
    if _HEX.match(stripped) or is_name:
        r, g, b = ImageColor.getrgb(stripped.lower())[:3]
        return (r, g, b)
    raise ColorError(
        f"unknown colour {text!r}: use #rrggbb, a CSS colour name or r,g,b", value=text
    )


def format_color(rgb: RGB) -> str:
    """Return ``#rrggbb`` for an ``(r, g, b)`` triple."""
    return "#{:02x}{:02x}{:02x}".format(*rgb)
