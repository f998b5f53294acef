"""OvertureSpec: the paper's defaults, validation that names the bad field, round trips."""

import pytest

from engine.color import format_color, parse_color
from engine.errors import ColorError, SpecError
from engine.spec import OvertureSpec


def test_defaults_are_the_papers():
    spec = OvertureSpec()
    assert (spec.axis, spec.direction, spec.interpolation, spec.composite) == (
        "vertical",
        "in",
        "nearest",
        "mask",
    )
    assert spec.background_color == (0, 0, 0)
    assert spec.lead == 0 and spec.sign == 1 and spec.fixed_edge == "left"
    assert spec.fps == 24


@pytest.mark.parametrize(
    ("spec", "total"),
    [
        (dict(frames=7, hold=3), 10),  # the paper's movie 1
        (dict(lead=3, frames=7, hold=3), 13),  # the paper's movie 2
        (dict(angles=[90, 45, 0], hold=1, frames=50), 4),  # explicit angles replace N1
    ],
)
def test_total_frames(spec, total):
    assert OvertureSpec.from_mapping(spec).total_frames == total


@pytest.mark.parametrize(
    ("mapping", "field"),
    [
        ({"frames": 1}, "frames"),
        ({"frames": 2.5}, "frames"),
        ({"frames": True}, "frames"),
        ({"hold": -1}, "hold"),
        ({"lead": "3"}, "lead"),
        ({"axis": "diagonal"}, "axis"),
        ({"direction": "up"}, "direction"),
        ({"interpolation": "lanczos"}, "interpolation"),
        ({"composite": "xor"}, "composite"),
        ({"fit": "fill"}, "fit"),
        ({"easing": "bounce"}, "easing"),
        ({"fps": 0}, "fps"),
        ({"fps": float("nan")}, "fps"),
        ({"sign": 2}, "sign"),
        ({"edge": "top"}, "edge"),  # top is a horizontal edge
        ({"axis": "horizontal", "edge": "left"}, "edge"),
        ({"width": 100}, "width"),  # height missing
        ({"width": 0, "height": 10}, "width"),
        ({"background_color": "not-a-colour"}, "background_color"),
        ({"angles": 5}, "angles"),
        ({"angles": []}, "angles"),
        ({"angles": [91]}, "angles"),
        ({"angles": ["90"]}, "angles"),
        ({"colour": "red"}, "colour"),  # unknown field
    ],
)
def test_invalid_fields_raise_spec_error_naming_the_field(mapping, field):
    with pytest.raises(SpecError) as info:
        OvertureSpec.from_mapping(mapping)
    assert info.value.field == field


def test_mapping_round_trip():
    spec = OvertureSpec.from_mapping(
        {
            "axis": "horizontal",
            "edge": "bottom",
            "sign": -1,
            "background_color": "red",
            "angles": [90, 30, 0],
            "width": 64,
            "height": 48,
        }
    )
    again = OvertureSpec.from_mapping(spec.to_mapping())
    assert again == spec
    assert spec.to_mapping()["background_color"] == "#ff0000"


@pytest.mark.parametrize(
    ("text", "rgb"),
    [
        ("#ff0000", (255, 0, 0)),
        ("#0F0", (0, 255, 0)),
        ("red", (255, 0, 0)),
        ("RebeccaPurple", (102, 51, 153)),
        ("0, 0, 255", (0, 0, 255)),
        ("12,34,56", (12, 34, 56)),
        ((1, 2, 3), (1, 2, 3)),
    ],
)
def test_parse_color(text, rgb):
    assert parse_color(text) == rgb


@pytest.mark.parametrize("text", ["", "#12345", "256,0,0", "1,2", "rgb(1,2,3)", "nocolour", 5])
def test_parse_color_rejects(text):
    with pytest.raises(ColorError):
        parse_color(text)


def test_format_color():
    assert format_color((255, 0, 16)) == "#ff0010"


@pytest.mark.parametrize(
    "steps",
    [
        "x", [[1]], [{"lead": 1}], [{"frames": 1}], [{"axis": 5}], [{"axis": [1]}],
        [{"edge": "top"}], [{"sign": True}], [{"hold": -1}], [{"easing": "fast"}],
    ],
)  # fmt: skip
def test_a_bad_step_is_a_spec_error_on_steps(steps) -> None:
    with pytest.raises(SpecError) as caught:
        OvertureSpec(edge="right", steps=steps)
    assert caught.value.field == "steps"


def test_a_step_takes_its_own_fields_and_the_rest_from_the_top() -> None:
    spec = OvertureSpec(frames=5, hold=2, lead=3, edge="right", angles=(90, 0), steps=[
        {"axis": "horizontal"}, {"frames": 4, "direction": "out"}])  # fmt: skip
    first, second, third = spec.step_specs(3)
    assert (first.axis, first.edge, first.lead, first.angles) == ("horizontal", None, 3, (90, 0))
    assert (second.frames, second.angles, second.direction, second.lead) == (4, None, "out", 0)
    assert (third.axis, third.edge, third.hold, third.lead) == ("vertical", "right", 2, 0)
    assert spec.sequence_frames(3) == (3 + 2 + 2) + (4 + 2) + (2 + 2)
    assert OvertureSpec.from_mapping(spec.to_mapping()) == spec
    with pytest.raises(SpecError):
        spec.step_specs(1)
