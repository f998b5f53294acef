"""Colour fill, coverage mask and the paper's xor formula (engine.composite; the fill and the
mask are fused into the compiled skew, so they are held here through engine.frames)."""

from __future__ import annotations

import numpy as np
import pytest
import reference

from engine.composite import composite_paper_xor, premultiply
from engine.frames import render_frame
from engine.skew_reference import skew_frame_reference
from engine.spec import OvertureSpec


def paper_xor_literal(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """r2 (x) xor(r2, r1) + r1, element by element as MATLAB does it on uint8."""
    out = np.zeros_like(r1)
    for index in np.ndindex(r1.shape):
        x = (r2[index] != 0) != (r1[index] != 0)  # xor of logicals
        out[index] = min(int(r2[index]) * int(x) + int(r1[index]), 255)  # saturating
    return out


def test_paper_xor_by_hand() -> None:
    fg = np.array([[[0, 10, 255], [5, 0, 0], [0, 0, 0]]], dtype=np.uint8)
    bg = np.array([[[7, 7, 7], [0, 9, 0], [255, 255, 255]]], dtype=np.uint8)
    # a channel shows the foreground where it is non-zero, else the background
    expected = [[[7, 10, 255], [5, 9, 0], [255, 255, 255]]]
    np.testing.assert_array_equal(composite_paper_xor(fg, bg), expected)


def test_paper_xor_equals_the_literal_formula() -> None:
    rng = np.random.default_rng(5)
    fg = rng.integers(0, 256, (6, 7, 3), dtype=np.uint8) * rng.integers(0, 2, (6, 7, 3))
    bg = rng.integers(0, 256, (6, 7, 3), dtype=np.uint8) * rng.integers(0, 2, (6, 7, 3))
    fg, bg = fg.astype(np.uint8), bg.astype(np.uint8)
    np.testing.assert_array_equal(composite_paper_xor(fg, bg), paper_xor_literal(fg, bg))


def test_paper_xor_keeps_its_artefact_a_zero_red_channel_shows_the_background() -> None:
    fg = np.full((2, 2, 3), (0, 200, 200), dtype=np.uint8)
    bg = np.full((2, 2, 3), (90, 10, 10), dtype=np.uint8)
    assert composite_paper_xor(fg, bg)[0, 0].tolist() == [90, 200, 200]


def test_color_fill_with_nearest_is_the_papers_fill() -> None:
    image = np.full((4, 4, 3), 50, dtype=np.uint8)
    _, coverage = skew_frame_reference(image, 45, axis="vertical")
    out = render_frame(image, None, OvertureSpec(background_color=(255, 0, 0)), 45)
    np.testing.assert_array_equal(out[coverage], 50)
    np.testing.assert_array_equal(out[~coverage], [[255, 0, 0]] * int((~coverage).sum()))


def test_mask_keeps_a_black_foreground_black() -> None:
    fg = np.zeros((3, 3, 3), dtype=np.uint8)
    bg = np.full((3, 3, 3), 255, dtype=np.uint8)
    pixels, _ = skew_frame_reference(fg, 0, axis="vertical")
    np.testing.assert_array_equal(render_frame(fg, bg, OvertureSpec(composite="mask"), 0), 0)
    # where paper-xor lets the background through
    np.testing.assert_array_equal(composite_paper_xor(pixels, bg), 255)


# bicubic is held against the reference in test_frames, with the rest of the fused renderer
@pytest.mark.parametrize("interpolation", ["nearest", "bilinear"])
@pytest.mark.parametrize("axis", ["vertical", "horizontal"])
def test_mask_over_image_matches_the_reference(interpolation, axis) -> None:
    rng = np.random.default_rng(6)
    fg = rng.integers(0, 256, (8, 9, 3), dtype=np.uint8)
    bg = rng.integers(0, 256, (8, 9, 3), dtype=np.uint8)
    spec = OvertureSpec(axis=axis, interpolation=interpolation, composite="mask")
    out = render_frame(fg, bg, spec, 33)
    expected = reference.frame(fg, bg, (0, 0, 0), 33, axis=axis, interpolation=interpolation)
    assert np.abs(out.astype(int) - np.floor(expected + 0.5)).max() <= (
        0 if interpolation == "nearest" else 2
    )


def test_rgba_alpha_is_respected() -> None:
    fg = np.zeros((2, 2, 4), dtype=np.uint8)
    fg[..., 0] = 255
    fg[..., 3] = [[255, 128], [0, 64]]
    bg = np.full((2, 2, 3), (0, 0, 200), dtype=np.uint8)
    out = render_frame(fg, bg, OvertureSpec(composite="mask"), 0).astype(int)
    a = fg[..., 3] / 255
    expected = np.stack([255 * a, 0 * a, 200 * (1 - a)], axis=-1)
    assert np.abs(out - expected).max() <= 1


def test_premultiply() -> None:
    rgba = np.array([[[200, 100, 0, 128], [255, 255, 255, 0]]], dtype=np.uint8)
    np.testing.assert_array_equal(premultiply(rgba), [[[100, 50, 0, 128], [0, 0, 0, 0]]])
