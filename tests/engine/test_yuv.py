"""The frames' conversion to BT.709 limited-range yuv420p before ffmpeg: engine.yuv, its
reference engine.yuv_reference and the compiled engine.kernels.rgb_to_yuv420.

Held against the standard's equations written here in floating point, the kernel against
the NumPy reference byte for byte (both builds), and the videos against ffmpeg's own
conversion of the same RGB frames, decoded back by ffmpeg.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engine import kernels, media
from engine.yuv import yuv420_bytes, yuv420_size
from engine.yuv_reference import rgb_to_yuv420_reference


def bt709(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rec. BT.709 item 3.2 with 8-bit limited range, chroma of each 2x2 block's mean colour
    (black padding to an even size), in float64."""
    height, width = frame.shape[:2]
    w2, h2 = yuv420_size(width, height)
    rgb = np.zeros((h2, w2, 3))
    rgb[:height, :width] = frame
    luma = lambda c: 0.2126 * c[..., 0] + 0.7152 * c[..., 1] + 0.0722 * c[..., 2]  # noqa: E731
    y = 16 + 219 / 255 * luma(rgb)
    mean = rgb.reshape(h2 // 2, 2, w2 // 2, 2, 3).mean(axis=(1, 3))
    cb = 128 + 224 / 255 * (mean[..., 2] - luma(mean)) / 1.8556
    cr = 128 + 224 / 255 * (mean[..., 0] - luma(mean)) / 1.5748
    return y, cb, cr


def planes(data: np.ndarray, width: int, height: int) -> list[np.ndarray]:
    w2, h2 = yuv420_size(width, height)
    y = data[: w2 * h2].reshape(h2, w2)
    quarter = (w2 // 2) * (h2 // 2)
    cb = data[w2 * h2 : w2 * h2 + quarter].reshape(h2 // 2, w2 // 2)
    cr = data[w2 * h2 + quarter :].reshape(h2 // 2, w2 // 2)
    return [y, cb, cr]


frames = st.tuples(st.integers(1, 40), st.integers(1, 40), st.integers(0, 2**31)).map(
    lambda t: np.random.default_rng(t[2]).integers(0, 256, (t[0], t[1], 3), dtype=np.uint8)
)


@settings(max_examples=200, deadline=None)
@given(frames)
def test_reference_is_the_standard_rounded(frame) -> None:
    height, width = frame.shape[:2]
    got = planes(rgb_to_yuv420_reference(frame), width, height)
    for plane, exact in zip(got, bt709(frame), strict=True):
        # fixed point: at most half a level from the exact value, so within one of its rounding
        assert np.abs(plane - exact).max() <= 0.5 + 2e-3


def test_black_white_and_grey_land_on_the_range_ends_and_centre() -> None:
    frame = np.array([[[0, 0, 0], [255, 255, 255]], [[128, 128, 128], [128, 128, 128]]], np.uint8)
    y, cb, cr = planes(rgb_to_yuv420_reference(frame), 2, 2)
    assert y.tolist() == [[16, 235], [126, 126]]
    assert cb.tolist() == [[128]] and cr.tolist() == [[128]]


@settings(max_examples=300, deadline=None)
@given(frames)
def test_both_kernel_builds_equal_the_reference_byte_for_byte(frame) -> None:
    expected = rgb_to_yuv420_reference(frame)
    for build in (kernels.load_aot(), kernels.load_jit()):
        assert build is not None
        out = np.full(yuv420_bytes(frame.shape[1], frame.shape[0]), 7, np.uint8)
        kernels.rgb_to_yuv420(frame, out, convert=build.rgb_to_yuv420)
        np.testing.assert_array_equal(out, expected)


def photo(width: int, height: int) -> np.ndarray:
    rows, cols = np.mgrid[0:height, 0:width]
    return np.stack(
        [(cols * 255) // max(width - 1, 1), (rows * 255) // max(height - 1, 1),
         (128 + 100 * np.sin((rows + cols) / 9.0)).astype(int)], axis=2,
    ).astype(np.uint8)  # fmt: skip


@pytest.mark.parametrize(("suffix", "size"), [(".mp4", (96, 64)), (".mp4", (95, 63)),
                                              (".webm", (96, 64))])  # fmt: skip
def test_videos_decode_like_ffmpegs_own_conversion_of_the_same_frames(
    tmp_path: Path, suffix: str, size: tuple[int, int]
) -> None:
    """The same RGB frames encoded twice, converted by us (what the writer does) and by
    ffmpeg's scale filter, decoded back to RGB by ffmpeg: ours as close to the frames as
    ffmpeg's, the colour of a flat frame kept, and the stream tagged BT.709 limited range."""
    width, height = size
    frames = [photo(width, height), np.full((height, width, 3), (250, 20, 120), np.uint8)]
    ours = tmp_path / f"ours{suffix}"
    with media.open_writer(ours, width, height, 24) as writer:
        for frame in frames:
            writer.write(frame)
    raw = tmp_path / "frames.raw"
    raw.write_bytes(b"".join(frame.tobytes() for frame in frames))
    theirs = tmp_path / f"theirs{suffix}"
    fmt = media.output_format(ours)
    command = media.ffmpeg_command(fmt, width, height, 24, str(theirs), source=str(raw))
    subprocess.run(command, check=True, capture_output=True)
    a = [f.astype(int) for f in iio.imiter(ours, plugin="FFMPEG")]
    b = [f.astype(int) for f in iio.imiter(theirs, plugin="FFMPEG")]
    assert len(a) == len(b) == len(frames)
    for got, other, frame in zip(a, b, frames, strict=True):
        assert got.shape == other.shape
        ours_error = np.abs(got[:height, :width] - frame).mean()
        theirs_error = np.abs(other[:height, :width] - frame).mean()
        assert ours_error < 6 and ours_error <= theirs_error + 0.5, (ours_error, theirs_error)
    assert np.abs(a[1][8:-8, 8:-8].mean(axis=(0, 1)) - (250, 20, 120)).max() < 3
    probe = subprocess.run([media.ffmpeg_exe(), "-hide_banner", "-i", str(ours)],
                           capture_output=True, text=True).stderr  # fmt: skip
    assert "yuv420p(tv, bt709" in probe
