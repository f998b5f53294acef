"""Issue 9, point 6: every spec the service accepts renders, with the frame count it promised.

Hypothesis draws specs across (and a little past) the accepted ranges of every field, every
format and thumbnail width, on small images of random sizes (odd ones and 1-pixel sides
included), with or without a background image. Each goes through the submit validation
(:func:`service.submit.parse_spec` and :func:`check_limits`, as ``POST /v1/jobs``); each
one accepted is rendered the way the worker renders it and read back by a decoder. The run is
derandomized and bounded (12 examples per format, a few seconds) so that CI is stable.
"""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from PIL import Image
from webp_frames import webp_frames_at

from engine.media import FILE_FORMATS, OUTPUT_FORMATS, probe_image
from engine.pipeline import render_overture
from engine.spec import AXES, COMPOSITES, DIRECTIONS, EASINGS, EDGES_BY_AXIS, FITS, INTERPOLATIONS
from service.errors import ServiceError
from service.settings import Settings
from service.submit import ImageUpload, JobForm, check_limits, parse_spec

SETTINGS = Settings()  # the default limits


def image(width: int, height: int, seed: int, alpha: bool) -> bytes:
    channels = 4 if alpha else 3
    pixels = np.random.default_rng(seed).integers(0, 256, (height, width, channels), np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


def upload(role: str, data: bytes) -> ImageUpload:
    return ImageUpload(role=role, data=data, info=probe_image(data, SETTINGS.max_image_pixels))


sides = st.integers(1, 13)
fps = st.one_of(
    st.sampled_from([0.01, 0.5, 1, 23.976, 24, 29.97, 50, 60, 240, 1e-6, 0.009, 240.5]),
    st.floats(1e-7, 250, allow_nan=False),
)
spec_fields: dict[str, Any] = {
    "axis": st.sampled_from(AXES),
    "direction": st.sampled_from(DIRECTIONS),
    "frames": st.integers(2, 6),
    "hold": st.one_of(st.integers(0, 3), st.just(400)),
    "lead": st.integers(0, 3),
    "fps": fps,
    "interpolation": st.sampled_from(INTERPOLATIONS),
    "composite": st.sampled_from(COMPOSITES),
    "background_color": st.sampled_from(["red", "#102030", "0,255,7", [1, 2, 3], "transparent"]),
    "fit": st.sampled_from(FITS),
    "sign": st.sampled_from([1, -1]),
    "angles": st.lists(st.floats(0, 90), min_size=1, max_size=5),
    "easing": st.sampled_from(EASINGS),
    "thumbnail_width": st.integers(16, 1024),
    "codec": st.sampled_from(["h264", "hevc", "av1", "vp9", "prores", "gif"]),
    "crf": st.integers(-1, 64),
    "preset": st.sampled_from(["ultrafast", "veryfast", "0", "13", "fast!"]),
    "steps": st.lists(
        st.fixed_dictionaries(
            {},
            optional={
                "axis": st.sampled_from(AXES),
                "direction": st.sampled_from(DIRECTIONS),
                "frames": st.integers(1, 4),
                "hold": st.integers(0, 2),
                "sign": st.sampled_from([1, -1]),
                "easing": st.sampled_from(EASINGS),
            },
        ),
        max_size=3,
    ),
}


@st.composite
def jobs(draw: st.DrawFn, fmt: str) -> tuple[dict[str, Any], list[bytes], bytes | None]:
    spec = {
        name: draw(strategy)
        for name, strategy in spec_fields.items()
        if draw(st.booleans())  # each field given or left to its default
    }
    if fmt != "default":
        spec["format"] = fmt
    if draw(st.booleans()):
        spec["width"], spec["height"] = draw(sides), draw(sides)
    if draw(st.booleans()):
        axis = spec.get("axis", "vertical")
        spec["edge"] = draw(st.sampled_from([*EDGES_BY_AXIS[axis], None]))
    seed = draw(st.integers(0, 3))
    # one image, or a sequence of two or three (of any sizes: fitted to the first's frame)
    foregrounds = [
        image(draw(sides), draw(sides), seed + 2 * k, draw(st.booleans()))
        for k in range(draw(st.sampled_from([1, 1, 2, 3])))
    ]
    background = image(draw(sides), draw(sides), seed + 1, False) if draw(st.booleans()) else None
    return spec, foregrounds, background


def frames_read_back(path: Path, fmt: str, fps: float) -> int | None:
    """The frame count as an independent decoder reads it (WebP: its duration in frames, as
    the animated WebP encoder merges identical frames, a hold, into one longer frame; None
    when every frame was the same and it wrote a still)."""
    if fmt == "webp":
        return webp_frames_at(path, fps)
    if fmt == "zip":
        with zipfile.ZipFile(path) as archive:
            return len([n for n in archive.namelist() if n.endswith(".png")])
    if fmt in ("gif", "apng", "webp"):
        with Image.open(path) as animation:
            return int(animation.n_frames)
    reader = imageio_ffmpeg.read_frames(str(path))
    next(reader)  # the metadata
    return sum(1 for _ in reader)


@pytest.mark.parametrize("fmt", [*FILE_FORMATS, "default"])
@settings(
    max_examples=12,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(data=st.data())
def test_every_accepted_spec_renders_its_frames(fmt: str, data: st.DataObject) -> None:
    spec, fg_data, bg_data = data.draw(jobs(fmt))
    form = JobForm(
        foregrounds=tuple(upload("foreground", one) for one in fg_data),
        background=None if bg_data is None else upload("background", bg_data),
        spec_text=json.dumps(spec),
    )
    try:
        request = parse_spec(form.spec_text)
        check_limits(request, form, SETTINGS)
    except ServiceError as exc:
        event(f"refused: {exc.__class__.__name__}")
        return  # refused at submit with a 4xx: nothing to render
    event(f"rendered {request.format}")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / f"overture{OUTPUT_FORMATS[request.format].suffix}"
        result = render_overture(
            fg_data,
            out,
            request.spec,
            request.output,
            background=bg_data,
            thumbnails=Path(folder) / "thumbnails",
            max_image_pixels=SETTINGS.max_image_pixels,
        )
        total = request.spec.sequence_frames(len(fg_data))
        assert result.frames == total
        assert frames_read_back(out, request.format, request.spec.fps) in (total, None), spec
        assert len(result.thumbnails) == total
