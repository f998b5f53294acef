"""engine.pipeline.render_overture: files in, files out, read back by decoders.

The lossless outputs (zip, PNG folder, AVI) must hold exactly the frames of
:func:`engine.frames.iter_frames`; the lossy ones the right number of frames of the right size.
"""

from __future__ import annotations

import io
import itertools
import zipfile
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from PIL import Image

from engine.errors import (
    ImageDecodeError,
    ImageError,
    ImageTooLargeError,
    OutputFormatError,
    RenderCanceled,
)
from engine.frames import iter_frames
from engine.imagefiles import PrefetchedImage
from engine.media import load_image, output_format, shrink
from engine.output_spec import OutputSpec
from engine.pipeline import RenderResult, render_overture
from engine.spec import OvertureSpec

SPEC = OvertureSpec(frames=5, hold=2, lead=1, background_color=(255, 0, 0))  # 8 frames


def expected_frames(foreground: Path, spec: OvertureSpec, background: Path | None = None):
    bg = None if background is None else load_image(background)
    return [frame.copy() for frame in iter_frames(load_image(foreground), bg, spec)]


def read_frames(path: Path, fmt: str) -> list[np.ndarray]:
    """Every frame of ``path`` as decoded by an independent reader."""
    if fmt == "zip":
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            assert names == sorted(names)
            return [np.asarray(Image.open(io.BytesIO(archive.read(n)))) for n in names]
    if fmt == "frames":
        files = sorted(path.iterdir())
        assert [f.name for f in files] == [f"frame_{k:05d}.png" for k in range(len(files))]
        return [np.asarray(Image.open(f)) for f in files]
    if fmt == "gif":
        with Image.open(path) as gif:
            frames = []
            for k in range(gif.n_frames):
                gif.seek(k)
                frames.append(np.asarray(gif.convert("RGB")))
            return frames
    return list(iio.imiter(path, plugin="FFMPEG"))


@pytest.mark.parametrize("name", ["out.zip", "frames", "out.avi"])
def test_lossless_outputs_hold_exactly_the_frames(tmp_path: Path, foreground: Path, name: str):
    result = render_overture(foreground, tmp_path / name, SPEC)
    got = read_frames(result.output, result.format)
    want = expected_frames(foreground, SPEC)
    assert len(got) == len(want) == SPEC.total_frames == result.frames == 8
    for k, (a, b) in enumerate(zip(got, want, strict=True)):
        np.testing.assert_array_equal(a, b, err_msg=f"frame {k}")


@pytest.mark.parametrize(
    ("name", "fmt", "size"),
    [
        ("out.mp4", "mp4", (64, 48)),
        ("out.webm", "webm", (64, 48)),
        ("out.gif", "gif", (64, 48)),
    ],
)
def test_lossy_outputs_have_every_frame(tmp_path: Path, foreground: Path, name, fmt, size):
    result = render_overture(foreground, tmp_path / name, SPEC)
    got = read_frames(result.output, fmt)
    assert (result.format, result.frames, result.width, result.height) == (fmt, 8, *size)
    assert len(got) == 8 and got[0].shape == (size[1], size[0], 3)
    want = expected_frames(foreground, SPEC)
    assert np.abs(got[-1].astype(int) - want[-1]).mean() < 10  # the full image at the end


def test_mp4_of_odd_size_reports_the_padded_size(tmp_path: Path, make_image):
    fg = make_image("odd.png", 33, 25)
    result = render_overture(fg, tmp_path / "out.mp4", OvertureSpec(frames=3, hold=0))
    assert (result.width, result.height) == (34, 26)
    assert (result.frame_width, result.frame_height) == (33, 25)
    assert iio.improps(result.output, plugin="FFMPEG").shape[-3:-1] == (26, 34)


def test_result_describes_the_video(tmp_path: Path, foreground: Path):
    spec = OvertureSpec(frames=4, hold=2, fps=12)
    result = render_overture(foreground, tmp_path / "out.avi", spec)
    assert isinstance(result, RenderResult)
    assert result.output == tmp_path / "out.avi" and result.output.exists()
    assert (result.frames, result.fps, result.duration) == (6, 12.0, 0.5)
    assert [p.name for p in tmp_path.iterdir()] == sorted(["foreground.png", "out.avi"])


def test_paper_movie_1_avi_is_about_14_4_megabytes(tmp_path: Path, make_image):
    # Movie 1: 600x800 two-children picture, N1 = 7, N2 = 3, red fill, uncompressed.
    fg = make_image("children.png", 600, 800)
    spec = OvertureSpec(frames=7, hold=3, background_color="red")
    result = render_overture(fg, tmp_path / "movie1.avi", spec)
    payload = 10 * 600 * 800 * 3  # 14.4 MB of pixels
    size = result.output.stat().st_size
    assert payload <= size <= payload + 64 * 1024, size
    frames = read_frames(result.output, "avi")
    assert len(frames) == 10 and frames[0].shape == (800, 600, 3)
    np.testing.assert_array_equal(frames[2], expected_frames(fg, spec)[2])  # the 60-degree one


def test_foreground_is_fitted_into_the_backgrounds_size(tmp_path: Path, make_image, background):
    small = make_image("small.png", 32, 16)  # 2:1 into 4:3 -> 64x32 at y = 8
    spec = OvertureSpec(frames=3, hold=1, fit="contain")
    result = render_overture(small, tmp_path / "out.zip", spec, background=background)
    assert (result.width, result.height) == (64, 48)
    last = read_frames(result.output, "zip")[-1]  # the full image over the background
    bg = load_image(background)
    np.testing.assert_array_equal(last[:8], bg[:8])  # the letterbox shows the background
    np.testing.assert_array_equal(last[40:], bg[40:])
    upscaled = np.repeat(np.repeat(load_image(small), 2, axis=0), 2, axis=1)
    assert np.abs(last[8:40].astype(int) - upscaled).mean() < 12


def test_background_of_another_size_is_cover_cropped(tmp_path: Path, foreground, background):
    spec = OvertureSpec(frames=3, hold=0, lead=1, width=48, height=48, fit="stretch")
    result = render_overture(foreground, tmp_path / "out.zip", spec, background=background)
    first = read_frames(result.output, "zip")[0]  # a lead frame: the background alone
    np.testing.assert_array_equal(first, load_image(background)[:, 8:56])


def test_thumbnails_and_sprite(tmp_path: Path, foreground: Path):
    output = OutputSpec("avi", thumbnail_width=40, sprite_columns=3)
    result = render_overture(
        foreground, tmp_path / "out.avi", SPEC, output, thumbnails=tmp_path / "thumbs"
    )
    names = sorted(p.name for p in (tmp_path / "thumbs").iterdir())
    assert names == [f"{k:05d}.jpg" for k in range(8)] + ["sprite.jpg"]
    assert result.thumbnails == [tmp_path / "thumbs" / f"{k:05d}.jpg" for k in range(8)]
    for path in result.thumbnails:
        assert Image.open(path).size == (40, 30)
    sheet = result.sprite
    assert sheet is not None
    assert (sheet.columns, sheet.rows, sheet.tile_width, sheet.tile_height) == (3, 3, 40, 30)
    sprite = np.asarray(Image.open(sheet.path))
    assert sprite.shape == (90, 120, 3)
    for k, path in enumerate(result.thumbnails):
        x, y, w, h = sheet.tile(k)
        tile = sprite[y : y + h, x : x + w].astype(int)
        assert np.abs(tile - np.asarray(Image.open(path))).mean() < 8, k
    # Hold frames are the same picture: the same thumbnail bytes.
    assert result.thumbnails[-1].read_bytes() == result.thumbnails[-2].read_bytes()


def test_webp_thumbnails(tmp_path: Path, foreground: Path):
    output = OutputSpec("zip", thumbnail_width=16, thumbnail_format="webp", sprite=False)
    result = render_overture(
        foreground, tmp_path / "out.zip", SPEC, output, thumbnails=tmp_path / "t"
    )
    assert [p.name for p in result.thumbnails][:2] == ["00000.webp", "00001.webp"]
    assert Image.open(result.thumbnails[0]).format == "WEBP"
    assert result.sprite is None and not (tmp_path / "t" / "sprite.jpg").exists()


def test_progress_rises_to_the_total_as_frames_are_written(tmp_path: Path, foreground: Path):
    calls: list[tuple[int, int]] = []
    render_overture(
        foreground, tmp_path / "out.zip", SPEC, on_progress=lambda d, t: calls.append((d, t))
    )
    done = [d for d, _ in calls]
    assert done == sorted(set(done)) and done[-1] == 8 and {t for _, t in calls} == {8}


@pytest.mark.parametrize("name", ["out.mp4", "out.webm", "out.zip"])
def test_the_frames_handed_to_the_encoder_are_told_one_by_one_ahead_of_its_count(
    tmp_path: Path, foreground: Path, name: str
):
    spec = OvertureSpec(frames=24, hold=8, lead=2)  # 34 frames, the lead's and hold's repeated
    sent: list[int] = []
    behind: list[tuple[int, int]] = []

    def on_progress(done: int, total: int) -> None:
        if done > (sent[-1] if sent else 0):
            behind.append((done, sent[-1] if sent else 0))

    render_overture(foreground, tmp_path / name, spec, on_progress=on_progress, on_sent=sent.append)
    # ffmpeg repeats the hold's 8 frames itself after the last one sent: those are never in
    # its queue before then (counted as under way, they made the ETA's rate jump at the hold);
    # the lead's repeats count with the frame after them, each frame in its turn.
    handed = 26 if name != "out.zip" else 34
    assert sent == list(range(1, handed + 1))
    # the encoder never counts a frame it was not handed, but for the hold it makes itself
    assert all(done > 26 and was == handed for done, was in behind)


@pytest.mark.parametrize("name", ["out.mp4", "out.zip", "frames"])
def test_should_stop_cancels_and_cleans_up(tmp_path: Path, foreground: Path, name: str):
    done: list[int] = []
    asked = itertools.count(1)
    with pytest.raises(RenderCanceled):
        render_overture(
            foreground,
            tmp_path / name,
            SPEC,
            OutputSpec(output_format(tmp_path / name), thumbnail_width=16),
            thumbnails=tmp_path / "thumbs",
            on_progress=lambda d, t: done.append(d),
            should_stop=lambda: next(asked) > 3,  # asked before each frame: after 3 frames
        )
    # The frames the writer has finished of the 3 sent (ffmpeg's count, the PNG writer's
    # thread's), rising: none is reported done before it is.
    assert done == sorted(set(done))
    assert all(d <= 3 for d in done)
    assert [p.name for p in tmp_path.iterdir()] == ["foreground.png"]


def test_a_failing_callback_leaves_no_partial_output(tmp_path: Path, foreground: Path):
    def explode(done: int, total: int) -> None:
        if done >= 2:  # the writer's thread may have written two frames by the next report
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        render_overture(foreground, tmp_path / "out.zip", SPEC, on_progress=explode)
    assert [p.name for p in tmp_path.iterdir()] == ["foreground.png"]


def test_bad_inputs_raise_before_any_output(tmp_path: Path, foreground: Path):
    broken = tmp_path / "broken.png"
    broken.write_bytes(foreground.read_bytes()[:200])
    with pytest.raises(ImageDecodeError):
        render_overture(broken, tmp_path / "out.mp4", SPEC)
    with pytest.raises(ImageTooLargeError):
        render_overture(foreground, tmp_path / "out.mp4", SPEC, max_image_pixels=100)
    with pytest.raises(OutputFormatError):
        render_overture(tmp_path / "missing.png", tmp_path / "out.mkv", SPEC)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.png", "foreground.png"]


@pytest.mark.parametrize("format", ["JPEG", "PNG"])
def test_exif_rotated_input_renders_at_its_displayed_size(tmp_path: Path, format: str):
    exif = Image.Exif()
    exif[0x0112] = 6  # stored landscape 64x48, displayed portrait 48x64
    path = tmp_path / f"rotated.{format.lower()}"
    Image.new("RGB", (64, 48), (0, 200, 0)).save(path, format=format, exif=exif)
    result = render_overture(path, tmp_path / "out.zip", OvertureSpec(frames=2, hold=0))
    assert (result.width, result.height) == (48, 64)
    assert read_frames(result.output, "zip")[-1].shape == (64, 48, 3)


@pytest.mark.parametrize(
    "spec",
    [
        OvertureSpec(frames=4, hold=1, lead=1, composite="mask"),
        OvertureSpec(frames=4, hold=1, composite="paper-xor"),
        OvertureSpec(frames=4, hold=1, axis="vertical", interpolation="bilinear"),
    ],
)
def test_avi_with_a_background_and_alpha_holds_exactly_the_frames(
    tmp_path: Path, make_image, background: Path, spec: OvertureSpec
):
    # The AVI writer takes BGR frames, so the pipeline renders from channel-swapped inputs:
    # alpha, a background image and both composites must still give iter_frames' RGB pixels.
    rgba = np.dstack([load_image(background)[::-1], np.tile(np.arange(0, 256, 4, np.uint8), 48)
                      .reshape(48, 64)])  # fmt: skip
    foreground = make_image("alpha.png", pixels=rgba)
    result = render_overture(foreground, tmp_path / "out.avi", spec, background=background)
    got = read_frames(result.output, "avi")
    want = expected_frames(foreground, spec, background)
    assert len(got) == len(want) == spec.total_frames
    for k, (a, b) in enumerate(zip(got, want, strict=True)):
        np.testing.assert_array_equal(a, b, err_msg=f"frame {k}")


def test_avi_thumbnails_keep_their_colours(tmp_path: Path, foreground: Path):
    output = OutputSpec("avi", thumbnail_width=16)
    result = render_overture(
        foreground, tmp_path / "out.avi", SPEC, output, thumbnails=tmp_path / "thumbs"
    )
    lead = np.asarray(Image.open(result.thumbnails[0])).astype(int)  # SPEC's red background
    assert np.abs(lead - [255, 0, 0]).max() < 8
    hold = np.asarray(Image.open(result.thumbnails[-1])).astype(int)
    # A 16x12 JPEG of a noisy gradient is off by ~11 on average; swapped channels by ~49.
    want = shrink(expected_frames(foreground, SPEC)[-1], 16).astype(int)
    assert np.abs(hold - want).mean() < 16 < np.abs(hold - want[..., ::-1]).mean()


def test_avi_of_odd_width_holds_exactly_the_frames(tmp_path: Path, make_image):
    foreground = make_image("odd.png", 33, 25)  # 99-byte rows, padded to 100 in the file
    result = render_overture(foreground, tmp_path / "out.avi", SPEC)
    got = read_frames(result.output, "avi")
    want = expected_frames(foreground, SPEC)
    assert (result.width, result.height) == (33, 25) and len(got) == len(want) == 8
    for k, (a, b) in enumerate(zip(got, want, strict=True)):
        np.testing.assert_array_equal(a, b, err_msg=f"frame {k}")


def test_prefetched_inputs_give_the_same_frames(tmp_path: Path, foreground: Path, background):
    spec = OvertureSpec(frames=5, hold=2, composite="paper-xor")
    result = render_overture(
        PrefetchedImage(foreground),
        tmp_path / "out.avi",
        spec,
        background=PrefetchedImage(background),
    )
    got = read_frames(result.output, result.format)
    want = expected_frames(foreground, spec, background)
    assert len(got) == len(want) == 7
    for k, (a, b) in enumerate(zip(got, want, strict=True)):
        np.testing.assert_array_equal(a, b, err_msg=f"frame {k}")


@pytest.mark.parametrize(
    ("content", "error", "message"),
    [
        (None, ImageError, "cannot read"),  # no such file
        (b"<html>not a picture</html>", ImageDecodeError, "not a supported image"),
        ("truncated", ImageDecodeError, "no IEND chunk"),
        ("eps", ImageDecodeError, "not a supported image"),
    ],
)
def test_a_prefetch_that_failed_is_reported_as_the_file_would_be(
    tmp_path: Path, foreground: Path, content, error, message
) -> None:
    path = tmp_path / "input.png"
    out = tmp_path / "out"
    out.mkdir()
    if content == "truncated":
        data = foreground.read_bytes()
        path.write_bytes(data[: data.index(b"IEND") - 4])  # all image data, no IEND chunk
    elif content == "eps":  # a format the engine refuses, though Pillow has a plugin for it
        path.write_bytes(b"%!PS-Adobe-3.0 EPSF-3.0\n%%BoundingBox: 0 0 8 8\nshowpage\n")
    elif content is not None:
        path.write_bytes(content)
    for source in (path, PrefetchedImage(path)):
        with pytest.raises(error, match=message):
            render_overture(source, out / "out.mp4", SPEC)
    assert list(out.iterdir()) == []  # and nothing written
