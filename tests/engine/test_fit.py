"""engine.fit: the output size rule and where each fit mode puts an image."""

from __future__ import annotations

import pytest

from engine.errors import SpecError
from engine.fit import output_size, placement
from engine.spec import OvertureSpec

SPEC = OvertureSpec()


def test_output_takes_the_foregrounds_size_alone() -> None:
    assert output_size((600, 800), None, SPEC) == (600, 800)


def test_output_takes_the_backgrounds_size() -> None:
    assert output_size((600, 800), (1920, 1080), SPEC) == (1920, 1080)


def test_explicit_size_wins() -> None:
    spec = SPEC.replace(width=320, height=240)
    assert output_size((600, 800), (1920, 1080), spec) == (320, 240)
    assert output_size((600, 800), None, spec) == (320, 240)


@pytest.mark.parametrize("size", [(0, 10), (10, -1), (1.5, 2), (3,)])
def test_bad_sizes_are_refused(size: tuple) -> None:
    with pytest.raises(ValueError, match="size"):
        output_size(size, None, SPEC)


@pytest.mark.parametrize(
    ("src", "dst", "rect"),
    [
        ((64, 48), (100, 100), (0, 12, 100, 75)),  # wide into square: bars above and below
        ((48, 64), (100, 100), (12, 0, 75, 100)),  # tall into square: bars left and right
        ((600, 800), (1920, 1080), (555, 0, 810, 1080)),  # portrait photo in a 16:9 frame
        ((10, 10), (40, 20), (10, 0, 20, 20)),  # upscaled
        ((1000, 1), (10, 10), (0, 4, 10, 1)),  # never thinner than one pixel
    ],
)
def test_contain_centres_the_whole_image(src, dst, rect) -> None:
    place = placement(src, dst, "contain")
    assert (place.x, place.y, place.width, place.height) == rect
    assert place.box == (0.0, 0.0, float(src[0]), float(src[1]))


@pytest.mark.parametrize(
    ("src", "dst", "box"),
    [
        ((64, 48), (48, 48), (8.0, 0.0, 56.0, 48.0)),  # the centre square
        ((48, 64), (48, 48), (0.0, 8.0, 48.0, 56.0)),
        ((1920, 1080), (600, 800), (555.0, 0.0, 1365.0, 1080.0)),  # 16:9 into a portrait frame
        ((100, 50), (400, 100), (0.0, 12.5, 100.0, 37.5)),  # upscaled, fractional crop
    ],
)
def test_cover_crops_the_centre_and_fills_the_frame(src, dst, box) -> None:
    place = placement(src, dst, "cover")
    assert place.box == pytest.approx(box)
    assert (place.x, place.y, place.size) == (0, 0, dst)
    assert place.covers


def test_stretch_maps_everything_to_everything() -> None:
    place = placement((64, 48), (10, 90), "stretch")
    assert place.box == (0.0, 0.0, 64.0, 48.0)
    assert (place.x, place.y, place.size) == (0, 0, (10, 90))


@pytest.mark.parametrize("fit", ["contain", "cover", "stretch"])
def test_same_size_is_the_identity(fit: str) -> None:
    place = placement((64, 48), (64, 48), fit)
    assert place.box == (0.0, 0.0, 64.0, 48.0) and place.size == (64, 48)


def test_unknown_fit_carries_the_value() -> None:
    with pytest.raises(SpecError) as caught:
        placement((64, 48), (10, 10), "zoom")
    assert caught.value.value == "zoom"
