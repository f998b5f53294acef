"""The overture's options, one definition for every command that takes them.

``overture render`` renders them here; ``overture submit`` sends them to a service. Building
them imports no numpy: the engine's names come from :mod:`engine.spec`, which is numpy-free.
"""

from __future__ import annotations

import argparse
from typing import Any

from engine.media.formats import CODECS, OUTPUT_FORMATS
from engine.output_spec import OutputSpec
from engine.spec import AXES, COMPOSITES, DIRECTIONS, EASINGS, FITS, INTERPOLATIONS, OvertureSpec

#: The options that are fields of :class:`engine.spec.OvertureSpec`, by their dest names.
SPEC_OPTIONS = (
    "axis", "direction", "frames", "hold", "lead", "fps", "interpolation", "composite",
    "background_color", "fit", "width", "height", "edge", "sign", "angles", "easing",
)  # fmt: skip
#: The options that are fields of :class:`engine.output_spec.OutputSpec` (the format itself
#: follows the output's suffix, or a command's own option).
OUTPUT_OPTIONS = ("codec", "crf", "preset", "thumbnail_width")


def add_overture_options(parser: argparse.ArgumentParser) -> None:
    """Add the background, the overture's spec options and ``--thumbnail-width`` to
    ``parser``; an option left out is not passed on (the engine's default applies)."""
    default = OvertureSpec()
    alpha = ", ".join(f.suffix or "a folder" for f in OUTPUT_FORMATS.values() if f.alpha)
    behind = parser.add_mutually_exclusive_group()
    behind.add_argument("--background", metavar="IMAGE", help="image behind the foreground")
    behind.add_argument(
        "--background-color",
        metavar="COLOR",
        help="#rrggbb, a CSS name or r,g,b (default: black), or transparent (RGBA frames; "
        f"formats with alpha: {alpha})",
    )
    parser.add_argument("--axis", choices=AXES, help=f"skew axis (default: {default.axis})")
    parser.add_argument(
        "--direction",
        choices=DIRECTIONS,
        help=f"in: the image forms, out: it leaves (default: {default.direction})",
    )
    parser.add_argument(
        "--frames",
        type=int,
        metavar="N",
        help=f"skew frames, the paper's N1, at least 2 (default: {default.frames})",
    )
    parser.add_argument(
        "--hold",
        type=int,
        metavar="N",
        help=f"still frames of the full image, N2 (default: {default.hold})",
    )
    parser.add_argument(
        "--lead",
        type=int,
        metavar="N",
        help=f"frames of the background alone (default: {default.lead})",
    )
    parser.add_argument(
        "--fps", type=float, metavar="F", help=f"frames per second (default: {default.fps:g})"
    )
    parser.add_argument(
        "--interpolation",
        choices=INTERPOLATIONS,
        help=f"(default: {default.interpolation}, the paper's)",
    )
    parser.add_argument(
        "--composite",
        choices=COMPOSITES,
        help=f"how the foreground meets a background image (default: {default.composite})",
    )
    parser.add_argument(
        "--fit", choices=FITS, help=f"fitting a foreground of another size (default: {default.fit})"
    )
    parser.add_argument("--width", type=int, metavar="W", help="output width (with --height)")
    parser.add_argument("--height", type=int, metavar="H", help="output height (with --width)")
    parser.add_argument(
        "--edge",
        choices=("left", "right", "top", "bottom"),
        help="the edge that stays fixed (default: left / top, the paper's)",
    )
    parser.add_argument(
        "--sign",
        type=int,
        choices=(1, -1),
        help=f"shear direction (default: {default.sign}, the paper's)",
    )
    parser.add_argument(
        "--angles",
        type=_angles,
        metavar="A,B,...",
        help="explicit skew angles in degrees, e.g. 90,60,30,0",
    )
    parser.add_argument("--easing", choices=EASINGS, help=f"(default: {default.easing})")
    mp4 = OUTPUT_FORMATS["mp4"]
    parser.add_argument(
        "--codec",
        choices=mp4.codecs,
        help=f"mp4's video codec (default: {mp4.codecs[0]}; hevc is tagged hvc1 for Apple players)",
    )
    ranges = "; ".join(
        f"{c.name} {c.crf[0]}..{c.crf[1]}, default {c.crf[2]}"
        for c in CODECS.values()
        if c.crf is not None
    )
    parser.add_argument(
        "--crf",
        type=int,
        metavar="N",
        help=f"constant rate factor, lower is better (mp4 and webm: {ranges})",
    )
    presets = "; ".join(
        f"{c.name} {c.presets[0]}..{c.presets[-1]}, default {c.preset}"
        for c in CODECS.values()
        if c.presets
    )
    parser.add_argument("--preset", metavar="NAME", help=f"encoder speed preset (mp4: {presets})")
    parser.add_argument(
        "--thumbnail-width",
        type=int,
        metavar="W",
        help=f"thumbnail width in pixels (default: {OutputSpec().thumbnail_width})",
    )


def spec_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The spec options given on the command line, by field name (left-out ones omitted)."""
    return {name: getattr(args, name) for name in SPEC_OPTIONS if getattr(args, name) is not None}


def output_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The output options given on the command line (codec, crf, preset, thumbnail width),
    by field name (left-out ones omitted)."""
    return {name: getattr(args, name) for name in OUTPUT_OPTIONS if getattr(args, name) is not None}


def _angles(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"angles must be degrees separated by commas, e.g. 90,60,30,0; got {text!r}"
        ) from None
