"""engine.media: decoding every input kind, refusing bad ones, fitting, and the writers read
back by independent decoders (Pillow, ffmpeg through imageio, OpenCV, zipfile)."""

from __future__ import annotations

import importlib
import io
import os
import struct
import subprocess
import zipfile
import zlib
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image, ImageSequence

from engine.errors import ImageDecodeError, ImageError, ImageTooLargeError, OutputFormatError
from engine.media import (
    AviWriter,
    ImageInfo,
    Repeats,
    decode_image,
    encoded_size,
    fit_image,
    load_image,
    open_writer,
    output_format,
    peek_image,
    probe_image,
)


def pattern(width: int = 64, height: int = 48) -> np.ndarray:
    rows, cols = np.mgrid[0:height, 0:width]
    return np.stack([cols * 3 + 10, rows * 4 + 20, (rows * 7 + cols * 5) % 200 + 30], 2).astype(
        np.uint8
    )


def encoded(image: Image.Image, format: str, **options: object) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format=format, **options)
    return buffer.getvalue()


def png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def png_header_only(width: int, height: int) -> bytes:
    """A PNG whose IHDR claims ``width x height`` (8-bit RGB) and one tiny IDAT."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + png_chunk(b"IHDR", ihdr)
        + png_chunk(b"IDAT", zlib.compress(b"\0" * 16))
        + png_chunk(b"IEND", b"")
    )


# -- decoding ----------------------------------------------------------------------------------

RGB = pattern()


@pytest.mark.parametrize("format", ["PNG", "BMP", "TIFF", "WEBP"])
def test_lossless_formats_decode_to_the_same_pixels(format: str) -> None:
    options = {"lossless": True} if format == "WEBP" else {}
    data = encoded(Image.fromarray(RGB), format, **options)
    pixels, info = decode_image(data)
    assert (info.width, info.height, info.format, info.mode) == (64, 48, format, "RGB")
    np.testing.assert_array_equal(pixels, RGB)


def test_jpeg_decodes_close_to_its_source() -> None:
    pixels = load_image(encoded(Image.fromarray(RGB), "JPEG", quality=95, subsampling=0))
    assert pixels.shape == (48, 64, 3) and pixels.dtype == np.uint8
    assert np.abs(pixels.astype(int) - RGB).mean() < 3


def test_greyscale_becomes_three_equal_channels() -> None:
    grey = RGB[..., 0]
    pixels = load_image(encoded(Image.fromarray(grey, "L"), "PNG"))
    assert pixels.shape == (48, 64, 3)
    for c in range(3):
        np.testing.assert_array_equal(pixels[..., c], grey)


def test_one_bit_image_is_black_and_white() -> None:
    bits = (np.indices((48, 64)).sum(axis=0) % 2).astype(bool)
    pixels = load_image(encoded(Image.fromarray(bits), "PNG"))
    np.testing.assert_array_equal(pixels[..., 1], np.where(bits, 255, 0))


def test_palette_without_transparency_is_rgb() -> None:
    palette_image = Image.fromarray(RGB).quantize(16)
    pixels = load_image(encoded(palette_image, "PNG"))
    np.testing.assert_array_equal(pixels, np.asarray(palette_image.convert("RGB")))


def test_palette_with_transparency_keeps_alpha() -> None:
    palette_image = Image.new("P", (4, 2))
    palette_image.putpalette([255, 0, 0, 0, 0, 255] + [0] * 762)
    palette_image.putdata([0, 1, 0, 1, 1, 1, 0, 0])
    pixels = load_image(encoded(palette_image, "PNG", transparency=1))
    assert pixels.shape == (2, 4, 4)
    np.testing.assert_array_equal(pixels[0, :, 3], [255, 0, 255, 0])
    np.testing.assert_array_equal(pixels[0, 0], [255, 0, 0, 255])


def test_sixteen_bit_greyscale_is_scaled_not_clipped() -> None:
    values = np.array([[0, 257, 32768, 65535]], dtype=np.uint16)
    data = encoded(Image.fromarray(values), "PNG")
    pixels, info = decode_image(data)
    assert info.mode.startswith("I")
    # round(v * 255 / 65535): 257 is exactly 1, 32768 rounds to 128.
    np.testing.assert_array_equal(pixels[0, :, 0], [0, 1, 128, 255])


def test_sixteen_bit_tiff_is_scaled() -> None:
    values = np.array([[65535, 0], [1000, 60000]], dtype=np.uint16)
    pixels = load_image(encoded(Image.fromarray(values), "TIFF"))
    np.testing.assert_array_equal(pixels[..., 2], np.rint(values.astype(float) * 255 / 65535))


def test_cmyk_jpeg_is_converted_to_rgb() -> None:
    cmyk = Image.new("CMYK", (16, 8), (0, 255, 255, 0))  # no cyan or black: red
    pixels = load_image(encoded(cmyk, "JPEG", quality=95))
    assert pixels.shape == (8, 16, 3)
    assert (pixels[..., 0] > 240).all() and (pixels[..., 1:] < 15).all()


def test_rgba_keeps_its_alpha_channel() -> None:
    rgba = np.dstack([RGB, (np.arange(64)[None, :] * 4).repeat(48, 0).astype(np.uint8)])
    np.testing.assert_array_equal(load_image(encoded(Image.fromarray(rgba), "PNG")), rgba)


def test_exif_orientation_is_applied() -> None:
    # A landscape image tagged "rotate 90 clockwise to display" (orientation 6): red on the
    # left half, blue on the right. Displayed, it is portrait with red on top.
    image = np.zeros((40, 80, 3), np.uint8)
    image[:, :40] = (255, 0, 0)
    image[:, 40:] = (0, 0, 255)
    exif = Image.Exif()
    exif[0x0112] = 6
    data = encoded(Image.fromarray(image), "JPEG", exif=exif, quality=95)
    pixels, info = decode_image(data)
    assert (info.width, info.height) == (40, 80)
    assert pixels.shape == (80, 40, 3)
    assert pixels[10, 20, 0] > 200 and pixels[10, 20, 2] < 50  # top: red
    assert pixels[70, 20, 2] > 200 and pixels[70, 20, 0] < 50  # bottom: blue


def test_gif_gives_its_first_frame() -> None:
    first = Image.new("RGB", (8, 6), (255, 0, 0))
    second = Image.new("RGB", (8, 6), (0, 0, 255))
    data = encoded(first, "GIF", save_all=True, append_images=[second], duration=100)
    assert Image.open(io.BytesIO(data)).n_frames == 2
    pixels = load_image(data)
    assert pixels.shape == (6, 8, 3)
    assert (pixels == (255, 0, 0)).all()


def test_load_image_reads_paths(tmp_path: Path) -> None:
    path = tmp_path / "in.png"
    Image.fromarray(RGB).save(path)
    np.testing.assert_array_equal(load_image(path), RGB)
    np.testing.assert_array_equal(load_image(str(path)), RGB)


# -- refusing bad input ------------------------------------------------------------------------

PNG = encoded(Image.fromarray(RGB), "PNG")
JPEG = encoded(Image.fromarray(RGB), "JPEG")


@pytest.mark.parametrize(
    "data",
    [
        pytest.param(b"", id="empty"),
        pytest.param(PNG[: len(PNG) // 2], id="png-cut-in-half"),
        pytest.param(PNG[:-12], id="png-without-iend"),
        pytest.param(JPEG[: len(JPEG) // 2], id="jpeg-cut-in-half"),
        pytest.param(JPEG[:-2], id="jpeg-without-eoi"),
        pytest.param(b"<!doctype html><html><body>not a picture</body></html>", id="html"),
        pytest.param(PNG[:100] + b"\0" * 50 + PNG[150:], id="png-corrupt-data"),
        pytest.param(b"%!PS-Adobe-3.0 EPSF-3.0\n%%BoundingBox: 0 0 10 10\n", id="eps-refused"),
    ],
)
def test_bad_bytes_raise_image_decode_error(data: bytes) -> None:
    with pytest.raises(ImageDecodeError):
        probe_image(data, max_pixels=10_000_000)
    with pytest.raises(ImageDecodeError):
        load_image(data)


def test_html_named_png_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "photo.png"
    path.write_text("<html><head><title>404</title></head></html>")
    with pytest.raises(ImageDecodeError) as caught:
        load_image(path)
    # The message reaches users (the API's detail): no Python object addresses in it.
    assert "cannot identify image file" in str(caught.value)
    assert "0x" not in str(caught.value)


def test_missing_file_is_an_image_error(tmp_path: Path) -> None:
    with pytest.raises(ImageError) as caught:
        load_image(tmp_path / "nowhere.png")
    assert "nowhere.png" in str(caught.value)


def test_more_pixels_than_the_limit() -> None:
    with pytest.raises(ImageTooLargeError) as caught:
        probe_image(PNG, max_pixels=64 * 48 - 1)
    assert (caught.value.pixels, caught.value.limit) == (64 * 48, 64 * 48 - 1)
    assert probe_image(PNG, max_pixels=64 * 48).width == 64


def test_huge_dimensions_in_the_header_are_refused_before_decoding() -> None:
    data = png_header_only(100_000, 100_000)  # ten gigapixels claimed in 80 bytes
    with pytest.raises(ImageTooLargeError) as caught:
        probe_image(data, max_pixels=50_000_000)
    assert caught.value.pixels == 10**10 and caught.value.limit == 50_000_000
    with pytest.raises(ImageTooLargeError):
        probe_image(data, max_pixels=None)  # Pillow's own ceiling, reported as ours


def test_header_over_our_limit_but_under_pillows() -> None:
    with pytest.raises(ImageTooLargeError) as caught:
        probe_image(png_header_only(5000, 4000), max_pixels=1_000_000)
    assert caught.value.pixels == 20_000_000


# -- fitting -----------------------------------------------------------------------------------


def test_contain_letterboxes_with_transparent_margins() -> None:
    fitted = fit_image(RGB, (100, 100), "contain")  # 64x48 scaled by 100/64 -> 100x75
    assert fitted.shape == (100, 100, 4)
    alpha = fitted[..., 3]
    assert (alpha[:12] == 0).all() and (alpha[87:] == 0).all()
    assert (alpha[12:87] == 255).all()


def test_cover_crops_the_centre() -> None:
    fitted = fit_image(RGB, (48, 48), "cover")  # scale 1: columns 8..55 kept
    np.testing.assert_array_equal(fitted, RGB[:, 8:56])


def test_stretch_fills_the_frame() -> None:
    fitted = fit_image(RGB, (32, 96), "stretch")
    assert fitted.shape == (96, 32, 3)


def test_same_size_is_untouched() -> None:
    assert fit_image(RGB, (64, 48), "cover") is RGB


# -- writers -----------------------------------------------------------------------------------

FRAMES = [np.roll(pattern(63, 47), 5 * k, axis=1) for k in range(6)]  # odd size on purpose


def write_all(path: Path, frames: list[np.ndarray], fps: float = 24.0) -> Path:
    height, width = frames[0].shape[:2]
    with open_writer(path, width, height, fps) as writer:
        for frame in frames:
            writer.write(
                np.ascontiguousarray(frame[..., ::-1]) if writer.channels == "bgr" else frame
            )
    return path


def ffmpeg_stream_info(path: Path) -> str:
    """The ``Stream #0:0: Video: ...`` line ffmpeg prints for ``path``."""
    run = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
        capture_output=True,
        text=True,
    )
    return next(line for line in run.stderr.splitlines() if "Video:" in line)


@pytest.mark.parametrize(
    ("suffix", "codec"), [(".mp4", "h264"), (".webm", "vp9"), (".avi", "rawvideo")]
)
def test_ffmpeg_formats_read_back(tmp_path: Path, suffix: str, codec: str) -> None:
    path = write_all(tmp_path / f"out{suffix}", FRAMES)
    decoded = list(iio.imiter(path, plugin="FFMPEG"))
    width, height = encoded_size(output_format(path), 63, 47)
    assert len(decoded) == len(FRAMES)
    assert decoded[0].shape == (height, width, 3)
    info = ffmpeg_stream_info(path)
    assert f"Video: {codec}" in info
    if suffix != ".avi":
        assert "yuv420p" in info


def test_mp4_pads_odd_sizes_to_even_and_starts_fast(tmp_path: Path) -> None:
    path = write_all(tmp_path / "out.mp4", FRAMES)
    assert encoded_size("mp4", 63, 47) == (64, 48)
    data = path.read_bytes()
    assert data.index(b"moov") < data.index(b"mdat")  # +faststart: the index comes first
    first = next(iter(iio.imiter(path, plugin="FFMPEG")))
    assert np.abs(first[:47, :63].astype(int) - FRAMES[0]).mean() < 6
    # The padding is black (up to the colour that 4:2:0 chroma shares with the last row).
    assert first[47].mean() < 25 and first[:, 63].mean() < 25 < first[:47, :63].mean()


def test_avi_is_uncompressed_and_exact(tmp_path: Path) -> None:
    cv2 = pytest.importorskip("cv2")

    path = write_all(tmp_path / "out.avi", FRAMES)
    decoded = list(iio.imiter(path, plugin="FFMPEG"))
    for got, want in zip(decoded, FRAMES, strict=True):
        np.testing.assert_array_equal(got, want)
    capture = cv2.VideoCapture(str(path))  # a second decoder: rows not flipped, BGR order
    ok, bgr = capture.read()
    capture.release()
    assert ok
    np.testing.assert_array_equal(bgr[..., ::-1], FRAMES[0])
    payload = len(FRAMES) * 192 * 47  # rows of 189 bytes padded to 192, as DIBs want
    assert payload <= path.stat().st_size <= payload + 16_384


EVEN_FRAMES = [np.roll(pattern(64, 48), 7 * k, axis=0) for k in range(5)]


def riff_chunks(path: Path) -> list[tuple[bytes, int, bytes]]:
    """The top-level ``(RIFF, size, form)`` chunks of a file, walked by their sizes."""
    chunks = []
    with path.open("rb") as f:
        while header := f.read(12):
            kind, size, form = struct.unpack("<4sI4s", header)
            chunks.append((kind, size, form))
            f.seek(size - 4 + size % 2, 1)
    return chunks


def write_bgr(path: Path, frames: list[np.ndarray], riff_limit: int | None = None) -> AviWriter:
    height, width = frames[0].shape[:2]
    writer = AviWriter(path, width, height, 24)
    if riff_limit is not None:
        writer._riff_limit = riff_limit  # several RIFF chunks without writing a gigabyte
    for frame in frames:
        writer.write(np.ascontiguousarray(frame[..., ::-1]))
    writer.close()
    return writer


def test_avi_takes_bgr_frames_and_needs_no_padding_at_width_64(tmp_path: Path) -> None:
    cv2 = pytest.importorskip("cv2")

    writer = open_writer(tmp_path / "out.avi", 64, 48, 24)
    assert writer.channels == "bgr"
    for frame in EVEN_FRAMES:
        writer.write(np.ascontiguousarray(frame[..., ::-1]))
    path = writer.close()
    for got, want in zip(iio.imiter(path, plugin="FFMPEG"), EVEN_FRAMES, strict=True):
        np.testing.assert_array_equal(got, want)
    capture = cv2.VideoCapture(str(path))
    ok, bgr = capture.read()
    capture.release()
    assert ok
    np.testing.assert_array_equal(bgr[..., ::-1], EVEN_FRAMES[0])
    assert "Video: rawvideo" in ffmpeg_stream_info(path)
    assert "bgr24" in ffmpeg_stream_info(path)
    assert riff_chunks(path) == [(b"RIFF", path.stat().st_size - 8, b"AVI ")]
    payload = len(EVEN_FRAMES) * 64 * 48 * 3
    assert payload <= path.stat().st_size <= payload + 16_384


def test_avi_over_the_riff_limit_continues_in_avix_chunks(tmp_path: Path) -> None:
    frames = EVEN_FRAMES * 3  # 15 frames of 9 KiB in RIFFs of at most 40 kB: 4 chunks
    path = tmp_path / "long.avi"
    write_bgr(path, frames, riff_limit=40_000)
    chunks = riff_chunks(path)
    assert [(kind, form) for kind, _, form in chunks] == [(b"RIFF", b"AVI ")] + [
        (b"RIFF", b"AVIX")
    ] * (len(chunks) - 1)
    assert len(chunks) == 4 and all(size + 8 <= 40_000 for _, size, _ in chunks)
    assert sum(size + 8 for _, size, _ in chunks) == path.stat().st_size
    decoded = list(iio.imiter(path, plugin="FFMPEG"))
    assert len(decoded) == len(frames)
    for k, (got, want) in enumerate(zip(decoded, frames, strict=True)):
        np.testing.assert_array_equal(got, want, err_msg=f"frame {k}")
    assert imageio_ffmpeg.count_frames_and_secs(str(path))[0] == len(frames)


def test_avi_over_one_gibibyte_is_read_back_whole(tmp_path: Path) -> None:
    first = np.full((1080, 1920, 3), 40, np.uint8)
    last = np.ascontiguousarray(np.broadcast_to(pattern(64, 48)[:1, :1], first.shape))
    path = tmp_path / "big.avi"
    write_bgr(path, [first] * 179 + [last])  # 1.12 GB
    chunks = riff_chunks(path)
    assert path.stat().st_size > 1 << 30
    assert [form for _, _, form in chunks] == [b"AVI ", b"AVIX"]
    assert all(size < 1 << 30 for _, size, _ in chunks)
    count = 0
    for count, frame in enumerate(iio.imiter(path, plugin="FFMPEG"), start=1):
        if count in (1, 179):
            np.testing.assert_array_equal(frame, first)
    assert count == 180
    np.testing.assert_array_equal(frame, last)
    path.unlink()


def test_gif_has_every_frame(tmp_path: Path) -> None:
    path = write_all(tmp_path / "out.gif", FRAMES)
    with Image.open(path) as gif:
        assert gif.n_frames == len(FRAMES)
        assert gif.size == (63, 47)
        gif.seek(3)
        got = np.asarray(gif.convert("RGB"))
    assert np.abs(got.astype(int) - FRAMES[3]).mean() < 12


def test_zip_holds_png_frames_in_order(tmp_path: Path) -> None:
    path = write_all(tmp_path / "out.zip", FRAMES)
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        assert names == sorted(names) == [f"frame_{k:05d}.png" for k in range(len(FRAMES))]
        for name, want in zip(names, FRAMES, strict=True):
            got = np.asarray(Image.open(io.BytesIO(archive.read(name))))
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("name", ["frames", "existing"])
def test_folder_receives_png_frames(tmp_path: Path, name: str) -> None:
    folder = tmp_path / name
    if name == "existing":
        folder = tmp_path / "existing.dir"
        folder.mkdir()
    write_all(folder, FRAMES)
    files = sorted(folder.iterdir())
    assert [f.name for f in files] == [f"frame_{k:05d}.png" for k in range(len(FRAMES))]
    np.testing.assert_array_equal(np.asarray(Image.open(files[4])), FRAMES[4])


def test_unknown_suffix_is_an_output_format_error(tmp_path: Path) -> None:
    with pytest.raises(OutputFormatError) as caught:
        open_writer(tmp_path / "out.mkv", 8, 8, 24)
    assert caught.value.value == str(tmp_path / "out.mkv")


@pytest.mark.parametrize("suffix", [".mp4", ".zip", ""])
def test_abort_leaves_nothing_behind(tmp_path: Path, suffix: str) -> None:
    writer = open_writer(tmp_path / f"out{suffix}", 63, 47, 24)
    writer.write(FRAMES[0])
    writer.write(FRAMES[1])
    writer.abort()
    assert list(tmp_path.iterdir()) == []


def test_files_appear_only_when_closed(tmp_path: Path) -> None:
    writer = open_writer(tmp_path / "out.avi", 63, 47, 24)
    writer.write(FRAMES[0])
    assert not (tmp_path / "out.avi").exists()
    writer.close()
    assert (tmp_path / "out.avi").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["out.avi"]


def test_a_frame_of_the_wrong_size_fails_and_cleans_up(tmp_path: Path) -> None:
    writer = open_writer(tmp_path / "out.mp4", 63, 47, 24)
    writer.write(np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="frame must be"):
        writer.close()
    assert list(tmp_path.iterdir()) == []


# A movie of 10 frames with runs at both ends, as an overture's lead and hold: frame 0 three
# times, four distinct frames, then frame 5 three times. Flat colours far apart, so that each
# decoded frame is told by its mean even through lossy H.264, VP9 and a GIF palette.
COLOURS = [
    (200, 40, 40),
    (40, 200, 40),
    (40, 40, 200),
    (200, 200, 40),
    (40, 200, 200),
    (220, 220, 220),
]
RUNS = [0, 0, 0, 1, 2, 3, 4, 5, 5, 5]
SOLID = [np.full((48, 64, 3), colour, np.uint8) for colour in COLOURS]


@pytest.mark.parametrize("suffix", [".mp4", ".webm", ".gif", ".zip", ".avi"])
def test_repeated_end_frames_come_back_as_every_frame_in_order(tmp_path: Path, suffix) -> None:
    """ffmpeg is sent each run's frame once; the file must still hold all ten, in order."""
    path = tmp_path / f"out{suffix}"
    with open_writer(path, 64, 48, 24, repeats=Repeats(2, 2, len(RUNS))) as writer:
        solid = SOLID if writer.channels == "rgb" else [f[..., ::-1].copy() for f in SOLID]
        for k in RUNS:
            writer.write(solid[k])  # the same array object for a run, as iter_frames gives
    if suffix == ".zip":
        with zipfile.ZipFile(path) as archive:
            decoded = [iio.imread(archive.read(name)) for name in sorted(archive.namelist())]
    elif suffix == ".gif":
        with Image.open(path) as gif:
            decoded = [np.asarray(frame.convert("RGB")) for frame in ImageSequence.Iterator(gif)]
    else:
        decoded = list(iio.imiter(path, plugin="FFMPEG"))
    assert len(decoded) == len(RUNS)
    means = [frame[..., :3].reshape(-1, 3).mean(axis=0) for frame in decoded]
    told = [int(np.argmin([np.abs(mean - colour).sum() for colour in COLOURS])) for mean in means]
    assert told == RUNS
    assert max(np.abs(mean - COLOURS[k]).max() for mean, k in zip(means, RUNS, strict=True)) < 12


def test_a_repeat_that_is_another_array_is_refused(tmp_path: Path) -> None:
    writer = open_writer(tmp_path / "out.mp4", 64, 48, 24, repeats=Repeats(1, 0, 3))
    writer.write(SOLID[0])
    writer.write(SOLID[0].copy())  # equal pixels, but not the frame the writer sent
    with pytest.raises(ValueError, match="frame 1 is not the frame that ffmpeg repeats"):
        writer.close()
    assert list(tmp_path.iterdir()) == []


def test_fewer_frames_than_the_repeats_assume_is_an_error(tmp_path: Path) -> None:
    writer = open_writer(tmp_path / "out.mp4", 64, 48, 24, repeats=Repeats(0, 2, 5))
    for k in range(3):
        writer.write(SOLID[k])
    with pytest.raises(ValueError, match="3 frames written of the 5"):
        writer.close()
    assert list(tmp_path.iterdir()) == []


def test_peek_reads_the_header_only_and_probe_everything() -> None:
    cut = PNG[: len(PNG) // 2]
    assert peek_image(cut) == ImageInfo(64, 48, "PNG", "RGB")  # header intact
    with pytest.raises(ImageDecodeError):
        probe_image(cut)
    with pytest.raises(ImageTooLargeError):
        peek_image(png_header_only(100_000, 100_000), max_pixels=10**6)


def test_bundled_ffmpeg_is_the_binary_imageio_ffmpeg_finds(monkeypatch) -> None:
    """The adapter over imageio-ffmpeg's package layout finds the binary its own (private)
    lookup validates, so ffmpeg_exe can skip the ``ffmpeg -version`` check."""
    import imageio_ffmpeg

    from engine.media import bundled_ffmpeg

    monkeypatch.delenv("IMAGEIO_FFMPEG_EXE", raising=False)
    found = bundled_ffmpeg()
    if found is None:
        pytest.skip("this imageio-ffmpeg ships no binary")
    assert found.is_file() and os.access(found, os.X_OK)
    assert Path(imageio_ffmpeg.get_ffmpeg_exe()).resolve() == found.resolve()


def test_every_public_name_of_the_package_loads_from_its_module() -> None:
    import engine.media as media

    for name in media.__all__:
        value = getattr(media, name)
        module = importlib.import_module(f"engine.media.{media._EXPORTS[name]}")
        assert value is getattr(module, name)


def test_probe_reads_a_file_from_disk_with_the_same_checks_as_its_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An upload is checked from its scratch file (never read into memory whole): the same
    answer as for its bytes, and the same refusals (truncated, empty, too many pixels, not an
    image). The PNG end marker is found across the scan's chunk boundary too."""
    import engine.media.decode as decode

    good = tmp_path / "good.png"
    good.write_bytes(PNG)
    assert probe_image(good) == probe_image(PNG) == ImageInfo(64, 48, "PNG", "RGB")
    # The IEND chunk straddles two reads of the scan.
    monkeypatch.setattr(decode, "_SCAN_BYTES", len(PNG) - 5)
    assert probe_image(good) == ImageInfo(64, 48, "PNG", "RGB")
    cases = {
        "cut.png": (PNG[: len(PNG) // 2], ImageDecodeError),
        "no-end.png": (PNG[: PNG.rindex(b"IEND") - 4], ImageDecodeError),
        "empty.png": (b"", ImageDecodeError),
        "page.png": (b"<!doctype html><html></html>", ImageDecodeError),
    }
    for name, (data, error) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(error) as raised:
            probe_image(path)
        assert str(tmp_path) not in str(raised.value), "no path in the message"
    with pytest.raises(ImageTooLargeError):
        probe_image(good, max_pixels=100)
    with pytest.raises(ImageError):
        probe_image(tmp_path / "missing.png")
