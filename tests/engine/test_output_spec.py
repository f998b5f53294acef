"""OutputSpec, the format table it reads, and the RenderResult a render returns."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from engine.errors import OutputFormatError, SpecError
from engine.media import FILE_FORMATS, FORMATS, OUTPUT_FORMATS, encoded_size, output_format
from engine.output_spec import REQUEST_FIELDS, OutputSpec, check_format
from engine.pipeline import poster_frame, render_overture
from engine.spec import OvertureSpec


def png(width: int, height: int) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(np.full((height, width, 3), 90, np.uint8)).save(buffer, format="PNG")
    return buffer.getvalue()


def test_defaults_round_trip_through_a_mapping() -> None:
    spec = OutputSpec()
    assert spec.to_mapping() == {
        "format": "mp4",
        "codec": None,
        "crf": None,
        "preset": None,
        "thumbnail_width": 160,
        "thumbnail_format": "jpeg",
        "sprite": True,
        "sprite_columns": 10,
    }
    assert OutputSpec.from_mapping(spec.to_mapping()) == spec
    assert OutputSpec.from_mapping({"format": None, "thumbnail_width": None}) == spec
    assert set(REQUEST_FIELDS) <= set(spec.to_mapping())


@pytest.mark.parametrize(
    ("mapping", "field"),
    [
        ({"format": "mkv"}, "format"),
        ({"format": 3}, "format"),
        ({"thumbnail_width": 0}, "thumbnail_width"),
        ({"thumbnail_width": True}, "thumbnail_width"),
        ({"thumbnail_width": "big"}, "thumbnail_width"),
        ({"thumbnail_format": "png"}, "thumbnail_format"),
        ({"sprite": 1}, "sprite"),
        ({"sprite_columns": 0}, "sprite_columns"),
        ({"codec": "h265"}, "codec"),
        ({"format": "webm", "codec": "h264"}, "codec"),
        ({"crf": 52}, "crf"),
        ({"crf": -1}, "crf"),
        ({"crf": 20.5}, "crf"),
        ({"codec": "av1", "crf": 64}, "crf"),
        ({"format": "webm", "crf": 64}, "crf"),
        ({"format": "gif", "crf": 20}, "crf"),
        ({"format": "mov", "crf": 20}, "crf"),
        ({"preset": "turbo"}, "preset"),
        ({"codec": "av1", "preset": "veryfast"}, "preset"),
        ({"codec": "av1", "preset": 14}, "preset"),
        ({"format": "webm", "preset": "fast"}, "preset"),
    ],
)
def test_a_bad_field_is_a_spec_error_naming_it(mapping: dict, field: str) -> None:
    with pytest.raises(SpecError) as caught:
        OutputSpec.from_mapping(mapping)
    assert caught.value.field == field


@pytest.mark.parametrize(
    ("mapping", "words"),
    [
        ({"crf": 60}, ["0..51", "default 20"]),
        ({"codec": "hevc", "crf": 60}, ["0..51", "default 24"]),
        ({"codec": "av1", "crf": 70}, ["0..63", "default 32"]),
        ({"format": "webm", "crf": 70}, ["0..63", "default 32"]),
        ({"codec": "av1", "preset": "20"}, ["0, 1", "13", "default 8"]),
        ({"preset": "x"}, ["ultrafast", "placebo", "default veryfast"]),
    ],
)
def test_a_value_outside_the_encoder_range_names_the_range(mapping: dict, words: list) -> None:
    with pytest.raises(SpecError) as caught:
        OutputSpec.from_mapping(mapping)
    for word in words:
        assert word in caught.value.message


def test_codecs_crf_and_presets_within_range_are_taken() -> None:
    assert OutputSpec(codec="hevc", crf=0, preset="placebo").codec_info.encoder == "libx265"
    av1 = OutputSpec.from_mapping({"codec": "av1", "crf": 63, "preset": 13})
    assert (av1.preset, av1.codec_info.encoder) == ("13", "libsvtav1")
    assert OutputSpec(format="webm", crf=10).codec_info.name == "vp9"
    assert OutputSpec(format="mov", codec="prores").encoding(alpha=True).alpha


@pytest.mark.parametrize("fmt", ["mp4", "avi"])
def test_transparency_in_a_format_without_alpha_names_the_formats_with_it(fmt: str) -> None:
    with pytest.raises(SpecError) as caught:
        check_format(OvertureSpec(background_color="transparent"), fmt)
    assert caught.value.field == "background_color"
    for name in ("mov", "webm", "apng", "webp", "gif"):
        assert name in caught.value.message


def test_unknown_fields_are_refused_once_with_the_first_named() -> None:
    with pytest.raises(SpecError) as caught:
        OutputSpec.from_mapping({"zeta": 1, "alpha": 2})
    assert caught.value.field == "alpha" and caught.value.value == ["alpha", "zeta"]


def test_every_format_list_is_the_table() -> None:
    assert FILE_FORMATS == ("mp4", "webm", "avi", "gif", "zip", "mov", "apng", "webp")
    assert {f".{name}": name for name in FILE_FORMATS} == FORMATS
    assert all(output_format(f"x{OUTPUT_FORMATS[name].suffix}") == name for name in FILE_FORMATS)
    assert output_format("folder") == "frames"
    padded = [name for name in OUTPUT_FORMATS if encoded_size(name, 3, 5) != (3, 5)]
    assert padded == ["mp4"] == [n for n, f in OUTPUT_FORMATS.items() if f.pads_even]


def test_the_fps_limit_comes_from_the_table() -> None:
    check_format(OvertureSpec(fps=50), "gif")
    check_format(OvertureSpec(fps=240), "mp4")
    with pytest.raises(SpecError, match="at most 50 for gif") as caught:
        check_format(OvertureSpec(fps=51), "gif")
    assert caught.value.field == "fps"


@pytest.mark.parametrize(
    ("spec", "poster"),
    [
        (OvertureSpec(frames=7, hold=3), 6),  # the last skew frame: 0 degrees, the whole image
        (OvertureSpec(frames=7, hold=0), 6),
        (OvertureSpec(lead=3, frames=7, hold=3), 9),
        (OvertureSpec(direction="out", frames=5, hold=2), 0),  # out: the hold comes first
        (OvertureSpec(angles=(80, 30, 45), hold=0), 1),  # never 0 degrees: the smallest
    ],
)
def test_the_poster_is_the_first_frame_of_the_whole_image(spec: OvertureSpec, poster: int) -> None:
    assert poster_frame(spec) == poster


def test_the_result_carries_what_the_service_stores(tmp_path: Path) -> None:
    spec = OvertureSpec(frames=3, hold=1)
    result = render_overture(
        png(21, 10),
        tmp_path / "out.mp4",
        spec,
        OutputSpec("mp4", thumbnail_width=16, sprite_columns=2),
        thumbnails=tmp_path / "thumbs",
        poster=tmp_path / "poster.jpg",
    )
    mapping = result.to_mapping(relative_to=tmp_path)
    assert mapping == {
        "format": "mp4",
        "width": 22,
        "height": 10,
        "frame_width": 21,
        "frame_height": 10,
        "frames": 4,
        "fps": 24.0,
        "duration": 4 / 24,
        "poster": 2,
        "poster_path": "poster.jpg",
        "video": "out.mp4",
        "thumbnails": {"count": 4, "width": 16, "height": 8, "format": "jpeg"},
        "sprite": {
            "path": "thumbs/sprite.jpg",
            "columns": 2,
            "rows": 2,
            "tile_width": 16,
            "tile_height": 8,
        },
    }
    assert result.sprite is not None and result.sprite.tile(3) == (16, 8, 16, 8)


def test_without_thumbnails_the_result_says_so(tmp_path: Path) -> None:
    result = render_overture(png(8, 8), tmp_path / "frames", OvertureSpec(frames=2, hold=0))
    assert result.format == "frames"
    assert result.to_mapping()["thumbnails"] is None and result.to_mapping()["sprite"] is None


def test_an_output_path_of_another_format_is_refused_before_anything_is_written(
    tmp_path: Path,
) -> None:
    with pytest.raises(OutputFormatError) as caught:
        render_overture(png(8, 8), tmp_path / "out.gif", OvertureSpec(), OutputSpec("mp4"))
    assert caught.value.field == "output"
    assert list(tmp_path.iterdir()) == []
