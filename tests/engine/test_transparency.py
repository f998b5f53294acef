"""Transparent overtures (``background_color='transparent'``): RGBA frames whose alpha is the
skewed foreground's coverage times its own alpha, against the per-pixel reference written
from the paper's equations (tests/engine/reference.py), and the paper's mode left as it was."""

from __future__ import annotations

import numpy as np
import pytest
from reference import skew, transparent_frame

from engine.frames import FrameRenderer, iter_frames
from engine.spec import OvertureSpec

ANGLES = [0, 20, 45, 60, 80, 90]


def noise(rows: int, cols: int, channels: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (rows, cols, channels), dtype=np.uint8)


def transparent(**fields: object) -> OvertureSpec:
    return OvertureSpec(background_color="transparent", **fields)  # type: ignore[arg-type]


@pytest.mark.parametrize("phi", ANGLES)
@pytest.mark.parametrize(
    ("axis", "edge", "sign"),
    [("vertical", None, 1), ("vertical", "right", -1), ("horizontal", None, 1),
     ("horizontal", "bottom", -1)],
)  # fmt: skip
def test_nearest_alpha_is_0_or_255_and_the_colour_is_the_paper_skew(phi, axis, edge, sign) -> None:
    fg = noise(7, 9, 3, seed=1)
    spec = transparent(axis=axis, edge=edge, sign=sign)
    frame = FrameRenderer(fg, None, spec).render(phi)
    assert frame.shape == (7, 9, 4)
    pixels, coverage = skew(fg, phi, axis=axis, edge=edge, sign=sign)
    covered = coverage > 0
    np.testing.assert_array_equal(frame[..., 3], np.where(covered, 255, 0))
    np.testing.assert_array_equal(frame[..., :3], np.where(covered[..., None], pixels, 0))


@pytest.mark.parametrize("phi", ANGLES)
@pytest.mark.parametrize("axis", ["vertical", "horizontal"])
@pytest.mark.parametrize("interpolation", ["bilinear", "bicubic"])
def test_interpolated_alpha_is_the_coverage(phi, axis, interpolation) -> None:
    fg = noise(8, 10, 3, seed=2)
    frame = FrameRenderer(fg, None, transparent(axis=axis, interpolation=interpolation))
    got = frame.render(phi).astype(np.float64)
    want = transparent_frame(fg, None, phi, axis=axis, interpolation=interpolation)
    # alpha: the coverage within one level (fixed-point weights)
    assert np.abs(got[..., 3] - want[..., 3]).max() <= 1.0
    # colour, premultiplied (what is seen): within two levels of the reference
    seen = got[..., :3] * got[..., 3:] / 255
    assert np.abs(seen - want[..., :3] * want[..., 3:] / 255).max() <= 2.0
    if phi in (20, 60, 80):  # a fractional shear: the sheared edge is partly covered
        assert ((got[..., 3] > 0) & (got[..., 3] < 255)).any()


@pytest.mark.parametrize("interpolation", ["nearest", "bilinear", "bicubic"])
@pytest.mark.parametrize("phi", [0, 30, 60])
def test_an_rgba_foreground_multiplies_the_coverage_by_its_alpha(interpolation, phi) -> None:
    fg = noise(8, 10, 4, seed=3)
    fg[:2, :, 3] = 0  # some fully transparent, some opaque rows
    fg[2:4, :, 3] = 255
    spec = transparent(interpolation=interpolation)
    got = FrameRenderer(fg, None, spec).render(phi).astype(np.float64)
    want = transparent_frame(fg, None, phi, axis="vertical", interpolation=interpolation)
    assert np.abs(got[..., 3] - want[..., 3]).max() <= 1.0
    # the foreground is premultiplied to uint8 before the skew: one more rounding
    seen = got[..., :3] * got[..., 3:] / 255
    assert np.abs(seen - want[..., :3] * want[..., 3:] / 255).max() <= 2.0


@pytest.mark.parametrize("interpolation", ["nearest", "bilinear"])
@pytest.mark.parametrize("bg_channels", [3, 4])
def test_over_a_background_image_its_alpha_is_kept(interpolation, bg_channels) -> None:
    fg = noise(8, 10, 4, seed=4)
    bg = noise(8, 10, bg_channels, seed=5)
    spec = transparent(interpolation=interpolation)
    got = FrameRenderer(fg, bg, spec).render(40).astype(np.float64)
    want = transparent_frame(fg, bg, 40, axis="vertical", interpolation=interpolation)
    assert np.abs(got[..., 3] - want[..., 3]).max() <= 1.0
    seen = got[..., :3] * got[..., 3:] / 255
    assert np.abs(seen - want[..., :3] * want[..., 3:] / 255).max() <= 2.0


def test_lead_frames_are_fully_transparent_and_the_hold_is_the_opaque_image() -> None:
    fg = noise(6, 8, 3, seed=6)
    frames = list(iter_frames(fg, None, transparent(frames=3, hold=2, lead=2)))
    assert len(frames) == 7
    assert not frames[0].any() and frames[1] is frames[0]
    np.testing.assert_array_equal(frames[-1][..., :3], fg)
    assert (frames[-1][..., 3] == 255).all()


def test_the_paper_mode_is_unchanged_rgb_frames() -> None:
    fg = noise(6, 8, 3, seed=7)
    frame = FrameRenderer(fg, None, OvertureSpec(frames=7, hold=3)).render(60)
    pixels, coverage = skew(fg, 60, axis="vertical")
    assert frame.shape == (6, 8, 3)
    np.testing.assert_array_equal(frame, np.where(coverage[..., None] > 0, pixels, 0))


def test_transparent_round_trips_through_the_spec_mapping() -> None:
    spec = OvertureSpec(background_color=" Transparent ")
    assert spec.transparent and spec.fill == (0, 0, 0)
    assert spec.to_mapping()["background_color"] == "transparent"
    assert OvertureSpec.from_mapping(spec.to_mapping()) == spec
    assert not OvertureSpec(background_color="black").transparent
