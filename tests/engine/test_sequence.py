"""Sequences of overtures: several foregrounds in one video, each entering over the one
before exactly as the paper's movie 2 enters over a second image, decoded back from PNG
frames (lossless) and compared with single overtures rendered on their own."""

from __future__ import annotations

import io
import itertools
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from engine.errors import SpecError
from engine.frames import FrameRenderer, iter_frames
from engine.output_spec import OutputSpec
from engine.pipeline import render_overture
from engine.spec import OvertureSpec


def noise(seed: int, size: tuple[int, int] = (20, 14), channels: int = 3) -> np.ndarray:
    w, h = size
    return np.random.default_rng(seed).integers(1, 256, (h, w, channels), dtype=np.uint8)


def png(array: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(array).save(out, format="PNG")
    return out.getvalue()


def read_zip(path: Path) -> np.ndarray:
    with zipfile.ZipFile(path) as archive:
        names = sorted(archive.namelist())
        return np.stack([np.asarray(Image.open(io.BytesIO(archive.read(n)))) for n in names])


@pytest.mark.parametrize("composite", ["mask", "paper-xor"])
def test_step_k_is_image_k_entering_over_image_k_minus_1(tmp_path: Path, composite) -> None:
    images = [noise(k) for k in range(3)]
    spec = OvertureSpec(frames=4, hold=2, lead=1, composite=composite, background_color="red")
    result = render_overture([png(i) for i in images], tmp_path / "seq.zip", spec)
    frames = read_zip(result.output)
    assert result.frames == len(frames) == 1 + 3 * (4 + 2)
    first = np.stack(list(iter_frames(images[0], None, spec)))
    np.testing.assert_array_equal(frames[:7], first)
    for k in (1, 2):
        # the paper's movie 2: image k over image k-1 as a background image, same composite
        alone = render_overture(
            png(images[k]),
            tmp_path / f"alone{k}.zip",
            spec.replace(lead=0),
            background=png(images[k - 1]),
        )
        start = 7 + 6 * (k - 1)
        np.testing.assert_array_equal(frames[start : start + 6], read_zip(alone.output))


def test_each_step_takes_its_own_fields_and_the_rest_from_the_top(tmp_path: Path) -> None:
    images = [noise(k) for k in range(3)]
    spec = OvertureSpec(
        frames=3, hold=1, lead=2, steps=({"axis": "horizontal", "sign": -1}, {"frames": 5})
    )
    assert spec.sequence_frames(3) == 2 + (3 + 1) + (5 + 1) + (3 + 1)
    result = render_overture([png(i) for i in images], tmp_path / "seq.zip", spec)
    frames = read_zip(result.output)
    assert len(frames) == result.frames == 16
    step0 = np.stack(list(iter_frames(images[0], None, spec.step_spec(0))))
    np.testing.assert_array_equal(frames[:6], step0)
    assert spec.step_spec(0).axis == "horizontal" and spec.step_spec(2).axis == "vertical"
    under = FrameRenderer(images[1], None, spec).hold()
    step2 = np.stack(list(iter_frames(images[2], under, spec.step_spec(2))))
    assert len(step2) == 4  # no entry: the top-level frames and hold
    np.testing.assert_array_equal(frames[12:], step2)


def test_images_of_other_sizes_are_fitted_to_the_first(tmp_path: Path) -> None:
    images = [noise(0, (20, 14)), noise(1, (10, 30)), noise(2, (40, 28))]
    spec = OvertureSpec(frames=2, hold=1, fit="cover")
    result = render_overture([png(i) for i in images], tmp_path / "seq.zip", spec)
    frames = read_zip(result.output)
    assert frames.shape == (9, 14, 20, 3)
    big = np.asarray(Image.fromarray(images[2]).resize((20, 14), Image.Resampling.LANCZOS))
    assert np.abs(frames[-1].astype(int) - big).mean() < 4  # the last image, scaled down


def test_a_transparent_sequence_keeps_alpha_where_no_image_is(tmp_path: Path) -> None:
    # contain: the second (tall) image leaves margins, where the first shows through
    images = [noise(0, (20, 14), 4), noise(1, (7, 14))]
    images[0][..., 3] = 255
    images[0][:, :5, 3] = 0  # the first image's left columns are transparent
    spec = OvertureSpec(frames=2, hold=1, lead=1, background_color="transparent")
    result = render_overture([png(i) for i in images], tmp_path / "seq.apng", spec)
    assert result.frames == 7
    frames = np.stack(list(iter_frames(images[0], None, spec)))
    assert not frames[0].any()
    with Image.open(result.output) as animation:
        animation.seek(6)
        last = np.asarray(animation.convert("RGBA"))
    assert (last[:, :5, 3] == 0).all()  # neither image covers it
    assert (last[:, 10:13, 3] == 255).all()  # the second image, centred


def test_each_image_is_read_only_when_its_step_starts(tmp_path: Path) -> None:
    first, second, third = (tmp_path / f"{k}.png" for k in range(3))
    first.write_bytes(png(noise(0)))
    second.write_bytes(png(noise(1)))
    spec = OvertureSpec(frames=2, hold=1)
    asked = itertools.count()

    def before_each_frame() -> bool:  # should_stop is asked before each frame is computed
        if next(asked) == 6:  # frame 6 starts step 3: image 3 is not needed before now
            third.write_bytes(png(noise(2)))
        return False

    result = render_overture(
        [first, second, third], tmp_path / "seq.zip", spec, should_stop=before_each_frame
    )
    frames = read_zip(result.output)
    np.testing.assert_array_equal(frames[-1], noise(2))


def test_thumbnails_progress_and_poster_cover_the_whole_video(tmp_path: Path) -> None:
    seen: list[tuple[int, int]] = []
    result = render_overture(
        [png(noise(k)) for k in range(3)],
        tmp_path / "seq.mp4",
        OvertureSpec(frames=3, hold=2, lead=1),
        OutputSpec(thumbnail_width=16),
        thumbnails=tmp_path / "thumbs",
        poster=tmp_path / "poster.jpg",
        on_progress=lambda done, total: seen.append((done, total)),
    )
    # mp4: the progress is ffmpeg's own count of frames encoded (rising, up to all 16).
    assert result.frames == 16 and seen[-1] == (16, 16) and seen == sorted(set(seen))
    assert all(total == 16 for _, total in seen)
    assert len(result.thumbnails) == 16 and result.sprite is not None
    assert result.poster == 3  # the first image, whole


def test_more_steps_than_images_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    spec = OvertureSpec(steps=({}, {}, {}))
    with pytest.raises(SpecError) as caught:
        render_overture([png(noise(0)), png(noise(1))], tmp_path / "seq.mp4", spec)
    assert caught.value.field == "steps"
    assert list(tmp_path.iterdir()) == []


def test_one_image_with_one_step_takes_that_step(tmp_path: Path) -> None:
    spec = OvertureSpec(frames=3, hold=1, steps=({"axis": "horizontal", "hold": 2},))
    result = render_overture(png(noise(0)), tmp_path / "one.zip", spec)
    frames = read_zip(result.output)
    alone = OvertureSpec(frames=3, hold=2, axis="horizontal")
    want = np.stack(list(iter_frames(noise(0), None, alone)))
    np.testing.assert_array_equal(frames, want)
