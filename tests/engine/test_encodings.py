"""Every output format and codec decoded back by ffmpeg: codec, tag, pixel format, size,
frame count, the pixels, and for the formats with alpha the alpha plane, against the frames
the engine rendered in memory. Tiny frames (32 x 24, 7 frames) keep each encode short."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest
from decoded import decode_rgba, probe
from PIL import Image
from webp_frames import webp_frames_at

from engine.errors import SpecError
from engine.frames import iter_frames
from engine.media import ffmpeg_output_args
from engine.media.formats import Encoding
from engine.output_spec import OutputSpec
from engine.pipeline import render_overture
from engine.spec import OvertureSpec

SIZE = (32, 24)
FRAMES = 7  # lead 1 + 4 skew + 2 hold


def photo(seed: int = 0, alpha: bool = False) -> np.ndarray:
    """Smooth colours (a gradient with a disc) that lossy codecs keep close."""
    w, h = SIZE
    y, x = np.mgrid[0:h, 0:w]
    rgb = np.stack([x * 255 // (w - 1), y * 255 // (h - 1), (x + y + 40 * seed) % 256], axis=2)
    image = rgb.astype(np.uint8)
    if alpha:
        a = np.full((h, w, 1), 255, np.uint8)
        a[(x - w // 2) ** 2 + (y - h // 2) ** 2 < 36] = 0  # a transparent hole
        image = np.concatenate([image, a], axis=2)
    return image


def png(array: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(array).save(out, format="PNG")
    return out.getvalue()


def spec(transparent: bool) -> OvertureSpec:
    color = "transparent" if transparent else "navy"
    return OvertureSpec(frames=4, hold=2, lead=1, interpolation="bilinear", background_color=color)


def expected(transparent: bool) -> np.ndarray:
    frames = list(iter_frames(photo(), None, spec(transparent)))
    return np.stack(frames)


def render(tmp_path: Path, fmt: str, transparent: bool, **output: object) -> Path:
    out = tmp_path / f"out.{fmt}"
    result = render_overture(
        png(photo()),
        out,
        spec(transparent),
        OutputSpec(format=fmt, **output),  # type: ignore[arg-type]
    )
    assert (result.frames, result.width, result.height) == (FRAMES, *SIZE)
    return out


@pytest.mark.parametrize(
    ("codec", "name", "tag"), [("h264", "h264", "avc1"), ("hevc", "hevc", "hvc1"),
                               ("av1", "av1", "av01")],
)  # fmt: skip
def test_mp4_codecs_decode_back(tmp_path: Path, codec: str, name: str, tag: str) -> None:
    out = render(tmp_path, "mp4", False, codec=codec)
    stream = probe(out)
    assert (stream.codec, stream.tag, stream.pix_fmt) == (name, tag, "yuv420p")
    assert (stream.width, stream.height) == SIZE
    frames = decode_rgba(out)
    assert frames.shape == (FRAMES, SIZE[1], SIZE[0], 4)
    diff = np.abs(frames[..., :3].astype(int) - expected(False)).mean(axis=(1, 2, 3))
    assert diff.max() < 10, diff


@pytest.mark.parametrize(
    ("fmt", "codec", "pix_fmt"),
    [("webm", "vp9", "yuv420p"), ("mov", "prores", "yuv444p"), ("apng", "apng", "rgb24")],
)
def test_opaque_formats_decode_back(tmp_path: Path, fmt: str, codec: str, pix_fmt: str) -> None:
    out = render(tmp_path, fmt, False)
    stream = probe(out)
    assert stream.codec == codec and stream.pix_fmt.startswith(pix_fmt), stream
    frames = decode_rgba(out)
    assert frames.shape == (FRAMES, SIZE[1], SIZE[0], 4)
    assert (frames[..., 3] == 255).all()
    diff = np.abs(frames[..., :3].astype(int) - expected(False)).mean()
    assert diff < (0.5 if fmt == "apng" else 8)


def test_transparent_prores_4444_keeps_the_alpha_plane(tmp_path: Path) -> None:
    out = render(tmp_path, "mov", True)
    stream = probe(out)
    assert (stream.codec, stream.tag) == ("prores", "ap4h")  # ProRes 4444
    assert stream.pix_fmt.startswith("yuva444p")
    frames, want = decode_rgba(out), expected(True)
    assert frames.shape == (FRAMES, SIZE[1], SIZE[0], 4)
    assert np.abs(frames[..., 3].astype(int) - want[..., 3]).max() <= 1
    assert not frames[0, ..., 3].any()  # the lead frame: nothing there
    opaque = want[..., 3] == 255
    assert np.abs(frames[..., :3].astype(int) - want[..., :3])[opaque].mean() < 3


def test_transparent_vp9_webm_keeps_an_alpha_plane_browsers_read(tmp_path: Path) -> None:
    out = render(tmp_path, "webm", True)
    stream = probe(out)
    assert stream.codec == "vp9" and stream.alpha_mode  # the alpha stream, as Chrome reads it
    frames, want = decode_rgba(out), expected(True)
    assert frames.shape == (FRAMES, SIZE[1], SIZE[0], 4)
    alpha_error = np.abs(frames[..., 3].astype(int) - want[..., 3])
    assert alpha_error.mean() < 4 and (frames[0, ..., 3] < 16).all()
    opaque = want[..., 3] == 255
    assert np.abs(frames[..., :3].astype(int) - want[..., :3])[opaque].mean() < 10


def test_transparent_apng_is_lossless(tmp_path: Path) -> None:
    out = render(tmp_path, "apng", True)
    assert probe(out).pix_fmt == "rgba"
    np.testing.assert_array_equal(decode_rgba(out), expected(True))
    with Image.open(out) as animation:  # a second, independent decoder
        assert animation.n_frames == FRAMES


def test_transparent_webp_keeps_alpha_and_the_duration(tmp_path: Path) -> None:
    out = render(tmp_path, "webp", True)
    # identical frames (the hold) are merged into one of their total duration
    assert webp_frames_at(out, 24.0) == FRAMES
    frames, want = decode_rgba(out), expected(True)
    last = frames[-1].astype(int)
    assert np.abs(last[..., 3] - want[-1][..., 3]).max() <= 2
    assert not frames[0, ..., 3].any()
    assert np.abs(last[..., :3] - want[-1][..., :3]).mean() < 8


def test_transparent_gif_has_a_transparent_palette_entry(tmp_path: Path) -> None:
    out = render(tmp_path, "gif", True)
    with Image.open(out) as gif:
        assert gif.n_frames == FRAMES
        assert "transparency" in gif.info
    frames, want = decode_rgba(out), expected(True)
    assert len(frames) == FRAMES
    binary = np.where(want[..., 3] >= 128, 255, 0)
    assert (frames[..., 3] == binary).mean() > 0.98
    assert not frames[0, ..., 3].any()


def test_transparent_png_frames_are_exact(tmp_path: Path) -> None:
    out = render(tmp_path, "zip", True)
    with zipfile.ZipFile(out) as archive:
        names = sorted(archive.namelist())
        frames = [np.asarray(Image.open(io.BytesIO(archive.read(n)))) for n in names]
    np.testing.assert_array_equal(np.stack(frames), expected(True))


@pytest.mark.parametrize("fmt", ["mp4", "avi"])
def test_transparency_without_alpha_is_refused_before_anything_is_written(
    tmp_path: Path, fmt: str
) -> None:
    with pytest.raises(SpecError) as caught:
        render(tmp_path, fmt, True)
    assert "mov, " in caught.value.message and caught.value.field == "background_color"
    assert list(tmp_path.iterdir()) == []


def test_a_lower_crf_is_a_larger_better_file(tmp_path: Path) -> None:
    sizes = {}
    for crf in (10, 45):
        folder = tmp_path / str(crf)
        folder.mkdir()
        out = render(folder, "mp4", False, codec="hevc", crf=crf)
        error = np.abs(decode_rgba(out)[..., :3].astype(int) - expected(False)).mean()
        sizes[crf] = (out.stat().st_size, error)
    assert sizes[10][0] > sizes[45][0] and sizes[10][1] < sizes[45][1]


def test_crf_and_preset_reach_the_encoder() -> None:
    args = ffmpeg_output_args("mp4", 32, 24, encoding=Encoding("av1", 40, "12"))
    assert args[args.index("-c:v") + 1] == "libsvtav1"
    assert args[args.index("-crf") + 1] == "40" and args[args.index("-preset") + 1] == "12"
    default = ffmpeg_output_args("mp4", 32, 24)
    assert default[default.index("-crf") + 1] == "20"
    assert default[default.index("-preset") + 1] == "veryfast"
    webm = ffmpeg_output_args("webm", 32, 24, encoding=Encoding(crf=50, alpha=True))
    assert webm[webm.index("-crf") + 1] == "50" and "yuva420p" in webm
    assert webm[webm.index("-auto-alt-ref") + 1] == "0"
