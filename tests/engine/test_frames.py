"""engine.frames: whole overture frames against the per-pixel reference, frame order, reuse."""

from __future__ import annotations

import numpy as np
import pytest
import reference
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.errors import EngineError, ImageError
from engine.frames import FrameRenderer, iter_frames, render_frame
from engine.spec import OvertureSpec

RED = (255, 0, 0)
EDGES = {"vertical": ("left", "right"), "horizontal": ("top", "bottom")}


def images(rows=8, cols=10, channels=3, seed=0):
    rng = np.random.default_rng(seed)
    fg = rng.integers(0, 256, (rows, cols, channels), dtype=np.uint8)
    bg = rng.integers(0, 256, (rows, cols, 3), dtype=np.uint8)
    return fg, bg


def expected_frame(fg, bg, spec, phi):
    out = reference.frame(
        fg,
        bg,
        spec.background_color,
        phi,
        axis=spec.axis,
        edge=spec.edge,
        sign=spec.sign,
        interpolation=spec.interpolation,
        composite=spec.composite,
    )
    return np.floor(out + 0.5)


def test_paper_movie_1_over_red() -> None:
    fg, _ = images()
    spec = OvertureSpec(frames=7, hold=3, background_color=RED)
    frames = list(iter_frames(fg, None, spec))
    assert len(frames) == spec.total_frames == 10
    # the 3rd frame is the 60 degree skew over red (paper's Figure 6)
    np.testing.assert_array_equal(frames[2], expected_frame(fg, None, spec, 60))
    np.testing.assert_array_equal(frames[0], expected_frame(fg, None, spec, 90))
    for still in frames[6:]:
        np.testing.assert_array_equal(still, fg)


@pytest.mark.parametrize("composite", ["mask", "paper-xor"])
def test_paper_movie_2_over_an_image(composite) -> None:
    fg, bg = images(seed=1)
    spec = OvertureSpec(frames=7, hold=3, lead=3, composite=composite)
    frames = list(iter_frames(fg, bg, spec))
    assert len(frames) == 13
    for lead in frames[:3]:
        np.testing.assert_array_equal(lead, bg)
    # the 6th frame is the 60 degree skew over the background (paper's Figure 8)
    np.testing.assert_array_equal(frames[5], expected_frame(fg, bg, spec, 60))
    assert frames[10] is frames[11] is frames[12]
    np.testing.assert_array_equal(frames[12], expected_frame(fg, bg, spec, 0))


def test_hold_and_lead_are_the_same_read_only_array() -> None:
    fg, bg = images()
    frames = list(iter_frames(fg, bg, OvertureSpec(frames=3, hold=4, lead=2)))
    assert frames[0] is frames[1]
    assert frames[5] is frames[6] is frames[7] is frames[8]
    assert len({id(f) for f in frames[2:5]}) == 3
    for frame in frames:
        assert frame.shape == (8, 10, 3) and frame.dtype == np.uint8
        assert frame.flags.c_contiguous and not frame.flags.writeable
    with pytest.raises(ValueError):
        frames[0][0, 0, 0] = 1


def test_out_direction_starts_with_the_still_and_ends_on_the_background() -> None:
    fg, bg = images(seed=2)
    spec = OvertureSpec(frames=4, hold=2, lead=2, direction="out")
    frames = list(iter_frames(fg, bg, spec))
    np.testing.assert_array_equal(frames[0], fg)
    np.testing.assert_array_equal(frames[3], expected_frame(fg, bg, spec, 30))
    np.testing.assert_array_equal(frames[-1], bg)
    np.testing.assert_array_equal(frames[5], expected_frame(fg, bg, spec, 90))


def test_frames_are_lazy_one_at_a_time() -> None:
    fg, _ = images()
    frames = iter_frames(fg, None, OvertureSpec(frames=5, hold=1))
    first = next(frames)
    second = next(frames)
    assert first is not second and not np.shares_memory(first, second)


@pytest.mark.parametrize("phi", [0, 15, 45, 60, 90])
@pytest.mark.parametrize("axis", ["vertical", "horizontal"])
@pytest.mark.parametrize("interpolation", ["nearest", "bilinear", "bicubic"])
@pytest.mark.parametrize("with_background", [False, True])
def test_render_frame_matches_the_reference(phi, axis, interpolation, with_background) -> None:
    fg, bg = images(seed=3)
    bg = bg if with_background else None
    spec = OvertureSpec(axis=axis, interpolation=interpolation, background_color=(10, 200, 30))
    out = render_frame(fg, bg, spec, phi).astype(int)
    tolerance = 0 if interpolation == "nearest" else 1
    assert np.abs(out - expected_frame(fg, bg, spec, phi)).max() <= tolerance


def test_black_foreground_stays_black_with_mask_but_not_with_paper_xor() -> None:
    fg = np.zeros((4, 4, 3), dtype=np.uint8)
    bg = np.full((4, 4, 3), 120, dtype=np.uint8)
    assert not render_frame(fg, bg, OvertureSpec(), 0).any()
    assert (render_frame(fg, bg, OvertureSpec(composite="paper-xor"), 0) == 120).all()


def test_render_into_a_given_buffer() -> None:
    fg, bg = images()
    renderer = FrameRenderer(fg, bg, OvertureSpec(interpolation="bilinear"))
    out = np.empty((8, 10, 3), dtype=np.uint8)
    assert renderer.render(30, out=out) is out
    np.testing.assert_array_equal(out, renderer.render(30))
    with pytest.raises(EngineError):
        renderer.render(30, out=np.empty((8, 10, 4), dtype=np.uint8))


@pytest.mark.parametrize("phi", [-0.1, 91, "45"])
def test_bad_angle(phi) -> None:
    fg, _ = images()
    with pytest.raises(EngineError) as info:
        render_frame(fg, None, OvertureSpec(), phi)
    assert info.value.value == phi


def test_background_of_another_size_is_refused_before_any_frame() -> None:
    fg, _ = images()
    with pytest.raises(ImageError) as info:
        iter_frames(fg, np.zeros((5, 5, 3), dtype=np.uint8), OvertureSpec())
    assert info.value.field == "background"
    with pytest.raises(ImageError):
        iter_frames(fg[..., :2], None, OvertureSpec())


@st.composite
def frame_cases(draw):
    axis = draw(st.sampled_from(["vertical", "horizontal"]))
    rows, cols = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    channels = draw(st.sampled_from([3, 4]))
    fg, bg = images(rows, cols, channels, seed=draw(st.integers(0, 2**31)))
    if channels == 4 and draw(st.booleans()):  # some fully opaque / transparent alpha
        fg[..., 3] = np.where(fg[..., 3] > 128, 255, 0)
    spec = OvertureSpec(
        axis=axis,
        edge=draw(st.sampled_from(EDGES[axis])),
        sign=draw(st.sampled_from([1, -1])),
        interpolation=draw(st.sampled_from(["nearest", "bilinear", "bicubic"])),
        composite=draw(st.sampled_from(["mask", "paper-xor"])),
        background_color=tuple(draw(st.lists(st.integers(0, 255), min_size=3, max_size=3))),
    )
    background = bg if draw(st.booleans()) else None
    phi = draw(
        st.one_of(st.floats(0, 90), st.sampled_from([0.0, 30.0, 45.0, 90.0, 56.309932474020215]))
    )
    return fg, background, spec, phi


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frame_cases())
def test_any_frame_matches_the_reference(case) -> None:
    fg, bg, spec, phi = case
    out = render_frame(fg, bg, spec, phi).astype(int)
    expected = expected_frame(fg, bg, spec, phi)
    exact = spec.interpolation == "nearest" and (
        fg.shape[2] == 3 or spec.composite == "paper-xor" and bg is not None
    )
    # RGBA: the foreground is premultiplied to uint8 before the skew (one more rounding)
    tolerance = 0 if exact else (1 if fg.shape[2] == 3 else 2)
    if spec.composite == "paper-xor" and bg is not None and spec.interpolation != "nearest":
        # r1 is rounded before the xor: a level-1 difference can flip a zero test
        diff = np.abs(out - expected)
        assert (diff > 1).mean() <= 0.05
    else:
        assert np.abs(out - expected).max() <= tolerance


@pytest.mark.parametrize("channels", [3, 4])
@pytest.mark.parametrize("with_image", [False, True])
@pytest.mark.parametrize("composite", ["mask", "paper-xor"])
@pytest.mark.parametrize("interpolation", ["nearest", "bilinear", "bicubic"])
def test_bgr_frames_are_the_rgb_frames_with_red_and_blue_swapped(
    channels, with_image, composite, interpolation
) -> None:
    fg, bg = images(channels=channels, seed=7)
    if channels == 4:
        fg[0, :, 3] = 0  # a transparent row, and partly transparent pixels elsewhere
    bg = bg if with_image else None
    before = (fg.copy(), None if bg is None else bg.copy())
    spec = OvertureSpec(
        frames=5,
        hold=1,
        lead=2,
        composite=composite,
        interpolation=interpolation,
        background_color=(10, 120, 230),
    )
    rgb = list(iter_frames(fg, bg, spec))
    bgr = list(iter_frames(fg, bg, spec, channels="bgr"))
    assert len(bgr) == len(rgb) == spec.total_frames
    for a, b in zip(rgb, bgr, strict=True):
        np.testing.assert_array_equal(b, a[..., ::-1])
        assert not b.flags.writeable
    np.testing.assert_array_equal(fg, before[0])  # the inputs are not swapped in place
    if bg is not None:
        np.testing.assert_array_equal(bg, before[1])


def test_an_unknown_channel_order_is_refused() -> None:
    fg, _ = images()
    with pytest.raises(EngineError) as info:
        FrameRenderer(fg, None, OvertureSpec(), channels="rgba")
    assert info.value.field == "channels"
