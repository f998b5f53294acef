"""Issue 9, points 1 and 6 in the engine: every size a render derives is bounded, every
accepted value renders, and a cancel stops a render even while ffmpeg finishes its tail.

Sizes are read back from the written files (Pillow, ffmpeg), never from our own results.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from engine.errors import RenderCanceled, SpecError
from engine.media import encode_still, thumbnail_size
from engine.output_spec import OutputSpec, check_format
from engine.pipeline import SPRITE_MAX_PIXELS, render_overture, sprite_size
from engine.spec import MAX_SIDE, OvertureSpec


def png(width: int, height: int, seed: int = 0) -> bytes:
    pixels = np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


@pytest.mark.parametrize("fps", [1e-6, 0.001, 0.0099, 0.0, -1.0, 240.5])
def test_fps_outside_the_range_every_encoder_plays_is_refused(fps: float) -> None:
    with pytest.raises(SpecError) as caught:
        OvertureSpec(fps=fps)
    assert caught.value.field == "fps"


def test_fps_at_the_ends_of_the_range_renders_every_frame(tmp_path: Path) -> None:
    for fps in (0.01, 240.0):
        out = tmp_path / f"out-{fps}.mp4"
        render_overture(png(8, 6), out, OvertureSpec(frames=2, hold=1, fps=fps))
        import imageio_ffmpeg

        reader = imageio_ffmpeg.read_frames(str(out))
        next(reader)
        assert sum(1 for _ in reader) == 3


def test_a_gif_over_50_fps_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    spec = OvertureSpec(frames=2, hold=0, fps=60)
    with pytest.raises(SpecError) as caught:
        render_overture(png(8, 6), tmp_path / "out.gif", spec)
    assert caught.value.field == "fps"
    assert list(tmp_path.iterdir()) == []
    check_format(spec, "mp4")  # the same rate is fine in a video format


def test_a_gif_at_50_fps_keeps_its_frames_and_their_delay(tmp_path: Path) -> None:
    out = tmp_path / "out.gif"
    render_overture(png(8, 6), out, OvertureSpec(frames=3, hold=2, fps=50))
    with Image.open(out) as gif:
        delays = []
        for k in range(gif.n_frames):
            gif.seek(k)
            delays.append(gif.info["duration"])
    assert delays == [20] * 5


def test_an_output_side_over_the_maximum_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SpecError) as caught:
        OvertureSpec(width=MAX_SIDE + 1, height=1)
    assert caught.value.field == "width"
    # The 1 x 100000 PNG: refused from its header, before ffmpeg starts.
    with pytest.raises(SpecError) as caught:
        render_overture(png(1, MAX_SIDE + 1), tmp_path / "out.mp4", OvertureSpec(frames=2))
    assert caught.value.field == "width"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("frame", "width", "expected"),
    [
        ((64, 48), 160, (160, 120)),  # the aspect ratio, as before
        ((9, 16), 160, (160, 284)),  # portrait: unchanged
        ((1, 4), 16, (16, 64)),  # exactly the box
        ((1, 16384), 160, (1, 640)),  # fitted in the box 160 x 640
        ((3, 100), 100, (12, 400)),
        ((16384, 1), 1024, (1024, 1)),  # wide: at least one pixel high
    ],
)
def test_thumbnails_fit_in_a_box_of_width_by_four_widths(
    frame: tuple[int, int], width: int, expected: tuple[int, int]
) -> None:
    assert thumbnail_size(frame, width) == expected


def test_a_tall_frame_renders_with_thumbnails_and_sprite_in_their_box(tmp_path: Path) -> None:
    # 2 x 4000: the thumbnail of width 160 would have been 160 x 320000 pixels.
    result = render_overture(
        png(2, 4000),
        tmp_path / "out.mp4",
        OvertureSpec(frames=3, hold=1),
        OutputSpec("mp4", thumbnail_width=160),
        thumbnails=tmp_path / "thumbs",
    )
    with Image.open(result.thumbnails[0]) as thumb:
        assert thumb.size == (1, 640)
    assert result.sprite is not None
    with Image.open(result.sprite.path) as sprite:
        assert sprite.size == (4, 640)


def test_a_sprite_over_its_pixel_limit_is_not_written(tmp_path: Path) -> None:
    # 1000 frames of 1000 x 1000 at thumbnail width 1024: 10 x 100 tiles of 1024 x 1024 would
    # be 10240 x 102400 (over JPEG's side); 300 frames: 10240 x 30720 = 315 Mpx, over the cap.
    assert sprite_size((1000, 1000), 300, 1024) is None
    assert sprite_size((1000, 1000), 30, 1024) == (10240, 3072)
    assert SPRITE_MAX_PIXELS >= 10240 * 3072
    result = render_overture(
        png(40, 40),
        tmp_path / "out.zip",
        OvertureSpec(frames=2, hold=298),
        OutputSpec("zip", thumbnail_width=1024),
        thumbnails=tmp_path / "thumbs",
    )
    assert result.sprite is None and not (tmp_path / "thumbs" / "sprite.jpg").exists()
    assert len(result.thumbnails) == 300


def test_the_sprite_holds_each_thumbnail_at_its_tile(tmp_path: Path) -> None:
    result = render_overture(
        png(20, 10),
        tmp_path / "out.zip",
        OvertureSpec(frames=3, hold=0),
        OutputSpec("zip", thumbnail_width=16, sprite_columns=2),
        thumbnails=tmp_path / "thumbs",
    )
    assert result.sprite is not None
    sprite = np.asarray(Image.open(result.sprite.path)).astype(int)
    assert sprite.shape == (16, 32, 3)
    for k, path in enumerate(result.thumbnails):
        x, y, w, h = result.sprite.tile(k)
        tile = np.asarray(Image.open(path)).astype(int)
        assert np.abs(sprite[y : y + h, x : x + w] - tile).mean() < 10, k
    # The fourth tile was never drawn: black.
    assert sprite[8:, 16:].max() < 24


@pytest.mark.parametrize("name", ["out.mp4", "out.webm", "out.gif"])
def test_a_cancel_while_ffmpeg_encodes_the_held_frames_stops_the_render(
    tmp_path: Path, name: str
) -> None:
    # The hold frame goes to ffmpeg once and ffmpeg repeats it 1500 times after the last
    # frame was sent: the cancel comes during that tail, after the loop's last check.
    spec = OvertureSpec(frames=2, hold=1500)
    calls: list[int] = []

    def should_stop() -> bool:
        calls.append(1)
        return len(calls) > spec.skew_frame_count + 2  # every frame handed over, then stop

    with pytest.raises(RenderCanceled):
        render_overture(png(320, 240), tmp_path / name, spec, should_stop=should_stop)
    assert list(tmp_path.iterdir()) == []


def test_an_exif_rotated_input_decodes_as_before(tmp_path: Path) -> None:
    # The in-place transpose (a copy fewer): the pixels of ImageOps.exif_transpose.
    from PIL import ImageOps

    from engine.media import load_image

    pixels = np.random.default_rng(1).integers(0, 256, (6, 10, 3), dtype=np.uint8)
    image = Image.fromarray(pixels)
    exif = image.getexif()
    exif[0x0112] = 6
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", exif=exif)
    expected = np.asarray(ImageOps.exif_transpose(Image.open(io.BytesIO(buffer.getvalue()))))
    assert np.array_equal(load_image(buffer.getvalue()), expected)
    assert load_image(buffer.getvalue()).shape == (10, 6, 3)
    assert encode_still(expected)  # a JPEG of it is fine too
