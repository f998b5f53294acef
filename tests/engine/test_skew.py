"""The paper's shears: the compiled kernel (engine.kernels.skew_into) and its NumPy reference
(engine.skew_reference), against hand-worked tiny images and a per-pixel reference."""

from __future__ import annotations

import numpy as np
import pytest
import reference
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine import kernels
from engine.errors import EngineError
from engine.kernel_constants import TAPS
from engine.skew_reference import kernel_coverage_reference, skew_frame_reference
from engine.spec import EDGES_BY_AXIS

# angles where fl(k tan) has a fraction of exactly .5 for some line k (k = 1, 2, 2, 4)
HALF_ANGLES = [56.309932474020215, 14.036243467926479, 36.86989764584402, 7.125016348901798]
# tan one ulp above 0.5: m' - D lands within an ulp of a half in float64
NEAR_HALF = 26.565051177077994
EDGES = {"vertical": ("left", "right"), "horizontal": ("top", "bottom")}
F3 = np.arange(1, 10, dtype=np.uint8).reshape(3, 3)


def rgb(gray: np.ndarray) -> np.ndarray:
    return np.repeat(gray[..., None], 3, axis=2)


def compiled_skew(
    image: np.ndarray,
    phi: float,
    *,
    axis: str,
    edge: str | None = None,
    sign: int = 1,
    interpolation: str = "nearest",
) -> tuple[np.ndarray, np.ndarray]:
    """The compiled kernel's skew of ``image`` over 0, as the frame renderer runs it, and the
    coverage the kernel composites with (same parameters as ``skew_frame_reference``)."""
    coverage = kernel_coverage_reference(
        image, phi, axis=axis, edge=edge, sign=sign, interpolation=interpolation
    )
    src = np.ascontiguousarray(image)
    rows, cols, channels = src.shape
    vertical = axis == "vertical"
    last = (cols if vertical else rows) - 1
    out = np.empty_like(src)
    kernels.skew_into(
        src,
        np.zeros((1, cols * channels), dtype=np.uint8),
        0,
        out,
        alpha=False,
        vertical=vertical,
        phi=phi,
        fixed=0 if edge in (None, EDGES_BY_AXIS[axis][0]) else last,
        sign=sign,
        taps=TAPS[interpolation],
    )
    return out, coverage


@pytest.mark.parametrize(
    ("axis", "edge", "sign", "expected"),
    [
        # tan 45 = 0.9999999999999999: column n moves down by n (m = m' - n)
        ("vertical", "left", 1, [[1, 0, 0], [4, 2, 0], [7, 5, 3]]),
        ("vertical", "left", -1, [[1, 5, 9], [4, 8, 0], [7, 0, 0]]),
        ("vertical", "right", 1, [[7, 5, 3], [0, 8, 6], [0, 0, 9]]),
        ("vertical", "right", -1, [[0, 0, 3], [0, 2, 6], [1, 5, 9]]),
        # row m moves right by m (n = n' - m)
        ("horizontal", "top", 1, [[1, 2, 3], [0, 4, 5], [0, 0, 7]]),
        ("horizontal", "top", -1, [[1, 2, 3], [5, 6, 0], [9, 0, 0]]),
        ("horizontal", "bottom", 1, [[3, 0, 0], [5, 6, 0], [7, 8, 9]]),
        ("horizontal", "bottom", -1, [[0, 0, 1], [0, 4, 5], [7, 8, 9]]),
    ],
)
@pytest.mark.parametrize("interpolation", ["nearest", "bilinear"])
def test_45_degrees_by_hand(axis, edge, sign, expected, interpolation) -> None:
    pixels, coverage = compiled_skew(
        rgb(F3), 45, axis=axis, edge=edge, sign=sign, interpolation=interpolation
    )
    expected = np.array(expected)
    # tan 45 is 1 - 1.1e-16, so bilinear sees weights within 1e-16 of nearest's
    np.testing.assert_array_equal(pixels[..., 1], expected)
    np.testing.assert_array_equal(np.asarray(coverage) > 0.5, expected > 0)


def test_half_fraction_skips_the_first_source_pixel() -> None:
    # tan = 1.5 exactly: column 1 maps m' to m' - 1.5; m' = 1 gives -0.5, which rounds
    # away from zero to -1 (outside), m' = 2 gives 0.5 -> 1; source row 0 is never used.
    image = rgb(np.arange(1, 13, dtype=np.uint8).reshape(4, 3))
    pixels, coverage = compiled_skew(image, 56.309932474020215, axis="vertical")
    assert np.tan(np.deg2rad(56.309932474020215)) == 1.5
    np.testing.assert_array_equal(pixels[:, 1, 0], [0, 0, 5, 8])
    np.testing.assert_array_equal(pixels[:, 2, 0], [0, 0, 0, 3])
    np.testing.assert_array_equal(coverage[:, 1], [False, False, True, True])


def test_tan_half_column_by_hand() -> None:
    # tan(14.036...) = 0.25: column 2 shifts by exactly 0.5 (m' = 0 -> -0.5 -> outside)
    image = rgb(np.arange(1, 13, dtype=np.uint8).reshape(3, 4))
    pixels, _ = compiled_skew(image, 14.036243467926479, axis="vertical")
    np.testing.assert_array_equal(pixels[:, 2, 0], [0, 7, 11])
    np.testing.assert_array_equal(pixels[:, 1, 0], [2, 6, 10])  # 0.25 rounds to 0


@pytest.mark.parametrize("axis", ["vertical", "horizontal"])
@pytest.mark.parametrize("interpolation", ["nearest", "bilinear", "bicubic"])
@pytest.mark.parametrize("channels", [3, 4])
def test_zero_degrees_is_the_identity(axis, interpolation, channels) -> None:
    image = np.random.default_rng(1).integers(0, 256, (7, 9, channels), dtype=np.uint8)
    pixels, coverage = compiled_skew(image, 0, axis=axis, interpolation=interpolation)
    np.testing.assert_array_equal(pixels, image)
    assert np.all(np.asarray(coverage) == 1)


@pytest.mark.parametrize(
    ("axis", "edge", "line"),
    [
        ("vertical", "left", (slice(None), 0)),
        ("vertical", "right", (slice(None), -1)),
        ("horizontal", "top", (0, slice(None))),
        ("horizontal", "bottom", (-1, slice(None))),
    ],
)
@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize("interpolation", ["nearest", "bilinear", "bicubic"])
def test_90_degrees_leaves_exactly_the_fixed_line(axis, edge, line, sign, interpolation) -> None:
    image = np.random.default_rng(2).integers(1, 256, (6, 5, 3), dtype=np.uint8)
    pixels, coverage = compiled_skew(
        image, 90, axis=axis, edge=edge, sign=sign, interpolation=interpolation
    )
    expected_cov = np.zeros(image.shape[:2], dtype=bool)
    expected_cov[line] = True
    np.testing.assert_array_equal(np.asarray(coverage) > 0, expected_cov)
    np.testing.assert_array_equal(pixels[line], image[line])
    assert not pixels[~expected_cov].any()


@pytest.mark.parametrize("phi", [0, 15, 30, 45, 60, 75, 90, NEAR_HALF, *HALF_ANGLES])
@pytest.mark.parametrize("axis", ["vertical", "horizontal"])
@pytest.mark.parametrize("sign", [1, -1])
def test_nearest_matches_the_per_pixel_reference(phi, axis, sign) -> None:
    image = np.random.default_rng(3).integers(0, 256, (9, 11, 3), dtype=np.uint8)
    for edge in EDGES[axis]:
        pixels, coverage = compiled_skew(image, phi, axis=axis, edge=edge, sign=sign)
        acc, cov = reference.skew(image, phi, axis=axis, edge=edge, sign=sign)
        np.testing.assert_array_equal(pixels, acc.astype(np.uint8))
        np.testing.assert_array_equal(coverage, cov > 0)


def test_a_naive_float64_rounding_would_differ_here() -> None:
    # the case the exact evaluation exists for: fl(2 - 0.5000000000000001) is 1.5 in float64
    # (rounds to 2) while the true value 1.4999999999999999 rounds to 1
    tan = np.tan(np.deg2rad(NEAR_HALF))
    assert np.floor(np.float64(2) - tan + 0.5) == 2.0
    assert reference.round_half_away(reference.inverse(2, 1, 0, 1, float(tan))) == 1
    image = rgb(np.arange(1, 13, dtype=np.uint8).reshape(4, 3))
    pixels, _ = compiled_skew(image, NEAR_HALF, axis="vertical")
    np.testing.assert_array_equal(pixels[:, 1, 0], [0, 2, 5, 8])  # m' - 0.50..01 -> m' - 1


sizes = st.integers(1, 40)
angles = st.one_of(
    st.floats(0, 90, allow_nan=False),
    st.sampled_from([0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, NEAR_HALF, *HALF_ANGLES]),
    st.integers(0, 6).map(lambda k: 15.0 * k),
)


@st.composite
def cases(draw):
    axis = draw(st.sampled_from(["vertical", "horizontal"]))
    rows, cols, channels = draw(sizes), draw(sizes), draw(st.sampled_from([3, 4]))
    seed = draw(st.integers(0, 2**31))
    image = np.random.default_rng(seed).integers(0, 256, (rows, cols, channels), dtype=np.uint8)
    return (
        image,
        draw(angles),
        axis,
        draw(st.sampled_from(EDGES[axis])),
        draw(st.sampled_from([1, -1])),
    )


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_nearest_fast_equals_numpy_reference(case) -> None:
    image, phi, axis, edge, sign = case
    fast = compiled_skew(image, phi, axis=axis, edge=edge, sign=sign)
    slow = skew_frame_reference(image, phi, axis=axis, edge=edge, sign=sign)
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases(), st.sampled_from(["bilinear", "bicubic"]))
def test_interpolated_fast_within_one_level_of_numpy_reference(case, interpolation) -> None:
    image, phi, axis, edge, sign = case
    fast, fcov = compiled_skew(
        image, phi, axis=axis, edge=edge, sign=sign, interpolation=interpolation
    )
    slow, scov = skew_frame_reference(
        image, phi, axis=axis, edge=edge, sign=sign, interpolation=interpolation
    )
    assert np.abs(fast.astype(int) - slow).max(initial=0) <= 1
    np.testing.assert_allclose(fcov, scov, atol=1e-3)


small_cases = cases().filter(lambda c: c[0].shape[0] * c[0].shape[1] <= 300)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_cases, st.sampled_from(["nearest", "bilinear", "bicubic"]))
def test_numpy_reference_equals_per_pixel_reference(case, interpolation) -> None:
    image, phi, axis, edge, sign = case
    pixels, coverage = skew_frame_reference(
        image, phi, axis=axis, edge=edge, sign=sign, interpolation=interpolation
    )
    acc, cov = reference.skew(
        image, phi, axis=axis, edge=edge, sign=sign, interpolation=interpolation
    )
    if interpolation == "nearest":
        np.testing.assert_array_equal(pixels, acc.astype(np.uint8))
        np.testing.assert_array_equal(coverage, cov > 0)
    else:
        expected = np.clip(np.floor(acc + 0.5), 0, 255)
        assert np.abs(pixels.astype(int) - expected).max(initial=0) <= 1
        np.testing.assert_allclose(coverage, np.clip(cov, 0, 1), atol=1e-6)


def test_bilinear_antialiases_the_edge_by_coverage() -> None:
    image = np.full((10, 10, 3), 200, dtype=np.uint8)
    _, coverage = compiled_skew(image, 10, axis="vertical", interpolation="bilinear")
    inside = coverage[(coverage > 0) & (coverage < 1)]
    assert inside.size > 0  # fractional coverage along the sheared edge, not a stair
    nearest = compiled_skew(image, 10, axis="vertical")[1]
    assert abs(coverage.sum() - nearest.sum()) <= image.shape[1]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"axis": "diagonal"}, "axis"),
        ({"axis": "vertical", "edge": "top"}, "edge"),
        ({"axis": "vertical", "sign": 0}, "sign"),
        ({"axis": "vertical", "interpolation": "lanczos"}, "interpolation"),
    ],
)
def test_bad_arguments_raise_with_the_value(kwargs, field) -> None:
    with pytest.raises(EngineError) as info:
        skew_frame_reference(rgb(F3), 10, **kwargs)
    assert info.value.field == field


@pytest.mark.parametrize("phi", [-1, 90.5, float("nan")])
def test_angle_out_of_range_raises(phi) -> None:
    with pytest.raises(EngineError) as info:
        skew_frame_reference(rgb(F3), phi, axis="vertical")
    assert info.value.value is phi


def test_non_uint8_image_raises() -> None:
    with pytest.raises(EngineError):
        skew_frame_reference(np.zeros((3, 3, 3), dtype=np.float32), 10, axis="vertical")


@pytest.mark.parametrize("phi", [0.05, 0.5, 2.0, 3.0])
@pytest.mark.parametrize("axis", ["vertical", "horizontal"])
@pytest.mark.parametrize("interpolation", ["nearest", "bilinear", "bicubic"])
@pytest.mark.parametrize("channels", [3, 4])
def test_long_runs_match_the_numpy_reference(phi, axis, interpolation, channels) -> None:
    # wide enough that columns sharing one offset form runs of many pixels
    image = np.random.default_rng(4).integers(0, 256, (40, 320, channels), dtype=np.uint8)
    if axis == "horizontal":
        image = np.ascontiguousarray(image.transpose(1, 0, 2))
    for sign in (1, -1):
        fast, _ = compiled_skew(image, phi, axis=axis, sign=sign, interpolation=interpolation)
        slow, _ = skew_frame_reference(
            image, phi, axis=axis, sign=sign, interpolation=interpolation
        )
        assert np.abs(fast.astype(int) - slow).max() <= (0 if interpolation == "nearest" else 1)


@pytest.mark.parametrize("phi", [46.0, 60.0, 75.0, 89.0])
@pytest.mark.parametrize("edge", ["left", "right"])
@pytest.mark.parametrize("sign", [1, -1])
def test_steep_vertical_shears_match_the_numpy_reference(phi, edge, sign) -> None:
    # tall and wide enough for the kernel's bands of rows and blocks of columns, with a
    # height that is not a whole number of bands
    image = np.random.default_rng(5).integers(0, 256, (203, 150, 3), dtype=np.uint8)
    fast, _ = compiled_skew(image, phi, axis="vertical", edge=edge, sign=sign)
    slow, _ = skew_frame_reference(image, phi, axis="vertical", edge=edge, sign=sign)
    np.testing.assert_array_equal(fast, slow)
