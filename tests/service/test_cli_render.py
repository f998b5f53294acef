"""``overture render``: a render read back, and one clear line with exit status 2 for each kind
of bad input."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from decoded import decode_rgba, probe
from PIL import Image

from engine.spec import OvertureSpec
from service.cli import main
from service.cli.render import render

ROOT = Path(__file__).resolve().parents[2]


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        status = main(["render", *argv])
    except SystemExit as exc:  # argparse's own errors
        status = int(exc.code or 0)
    out, err = capsys.readouterr()
    return status, out, err


def test_render_writes_a_video_and_thumbnails(tmp_path: Path, foreground: Path, capsys):
    out = tmp_path / "out.mp4"
    status, stdout, stderr = run_cli(
        capsys, str(foreground), "--frames", "4", "--hold", "2", "--background-color", "white",
        "--thumbnails", str(tmp_path / "thumbs"), "--thumbnail-width", "32", "-o", str(out),
    )  # fmt: skip
    assert (status, stderr) == (0, "")
    assert stdout.startswith(f"wrote {out}: 6 frames, 64x48")
    assert len(list(iio.imiter(out, plugin="FFMPEG"))) == 6
    thumbs = sorted((tmp_path / "thumbs").glob("0*.jpg"))
    assert len(thumbs) == 6 and Image.open(thumbs[0]).size == (32, 24)


def test_poster_is_the_first_frame_of_the_whole_image(tmp_path: Path, foreground: Path, capsys):
    poster = tmp_path / "poster.jpg"
    frames = tmp_path / "frames"
    status, _, stderr = run_cli(
        capsys, str(foreground), "--frames", "3", "--hold", "2", "--lead", "1",
        "--poster", str(poster), "-o", str(frames),
    )  # fmt: skip
    assert (status, stderr) == (0, "")
    # lead 1, skew 90/45/0: frame 3 (0 degrees) is the whole image; PNG frames are exact
    whole = np.asarray(Image.open(frames / "frame_00003.png"), dtype=np.int16)
    with Image.open(poster) as image:
        assert (image.format, image.size) == ("JPEG", (64, 48))
        shown = np.asarray(image.convert("RGB"), dtype=np.int16)
    assert np.abs(shown - whole).mean() < 4


def test_several_foregrounds_make_one_sequence(
    tmp_path: Path, foreground: Path, background: Path, capsys
):
    out = tmp_path / "seq.mp4"
    status, stdout, stderr = run_cli(
        capsys, str(foreground), str(background), str(foreground), "--frames", "3",
        "--hold", "1", "--lead", "2", "--codec", "hevc", "--crf", "30", "--preset", "ultrafast",
        "-o", str(out),
    )  # fmt: skip
    assert (status, stderr) == (0, "")
    assert stdout.startswith(f"wrote {out}: 14 frames, 64x48")  # 2 + 3 x (3 + 1)
    stream = probe(out)
    assert (stream.codec, stream.tag) == ("hevc", "hvc1")
    assert len(decode_rgba(out)) == 14


def test_a_transparent_overture_to_prores(tmp_path: Path, foreground: Path, capsys):
    out = tmp_path / "overlay.mov"
    poster = tmp_path / "poster.png"
    status, _, stderr = run_cli(
        capsys, str(foreground), "--background-color", "transparent", "--frames", "3",
        "--hold", "1", "--poster", str(poster), "-o", str(out),
    )  # fmt: skip
    assert (status, stderr) == (0, "")
    assert probe(out).pix_fmt.startswith("yuva444p")
    frames = decode_rgba(out)
    assert len(frames) == 4 and frames[-1, ..., 3].min() == 255
    assert Image.open(poster).mode == "RGBA"


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (
            ["--background-color", "transparent", "-o", "x.mp4"],
            "format with alpha: mov, webm, apng",
        ),
        (["--background-color", "transparent", "-o", "x.avi"], "avi has none"),
        (["--crf", "52", "-o", "x.mp4"], "crf for h264 must be an integer 0..51 (default 20)"),
        (["--codec", "av1", "--preset", "slow", "-o", "x.mp4"], "preset for av1 must be one"),
        (["--crf", "20", "-o", "x.gif"], "crf is for"),
    ],
)
def test_encoding_mistakes_are_usage_errors(tmp_path: Path, foreground: Path, capsys, args, words):
    argv = [str(foreground), *args[:-1], str(tmp_path / args[-1])]
    status, _, stderr = run_cli(capsys, *argv)
    assert status == 2 and words in stderr, stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreground.png"]


def test_options_reach_the_spec(tmp_path: Path, foreground: Path, background: Path, capsys):
    out = tmp_path / "frames"
    status, _, stderr = run_cli(
        capsys, str(foreground), "--background", str(background), "--axis", "horizontal",
        "--direction", "out", "--angles", "0,45,90", "--hold", "1", "--lead", "2",
        "--edge", "bottom", "--sign", "-1", "--interpolation", "bilinear",
        "--composite", "paper-xor", "--fps", "12", "-o", str(out),
    )  # fmt: skip
    assert (status, stderr) == (0, "")
    assert len(list(out.iterdir())) == 3 + 1 + 2


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["{missing}", "-o", "{out}.mp4"], "missing.png"),
        (["{text}", "-o", "{out}.mp4"], "not a supported image"),
        (["{fg}", "--background-color", "blurple", "-o", "{out}.mp4"], "blurple"),
        (["{fg}", "--frames", "1", "-o", "{out}.mp4"], "frames"),
        (["{fg}", "--frames", "many", "-o", "{out}.mp4"], "many"),
        (["{fg}", "-o", "{out}.mkv"], ".mkv"),
        (["{fg}", "--axis", "diagonal", "-o", "{out}.mp4"], "diagonal"),
        (["{fg}", "--width", "100", "-o", "{out}.mp4"], "width and height"),
        (["{fg}", "--angles", "90,x,0", "-o", "{out}.mp4"], "90,x,0"),
        (["{fg}", "--angles", "120,0", "-o", "{out}.mp4"], "angles"),
        (["{fg}", "--edge", "top", "-o", "{out}.mp4"], "top"),
        (["{fg}", "--fps", "0", "-o", "{out}.mp4"], "fps"),
        (["{fg}", "--background", "{fg}", "--background-color", "red", "-o", "{out}.mp4"],
         "not allowed"),
        (["{fg}", "--background", "{missing}", "-o", "{out}.mp4"], "missing.png"),
        (["{fg}", "--thumbnails", "{out}-t", "--thumbnail-width", "0", "-o", "{out}.mp4"],
         "thumbnail width"),
        (["{fg}"], "-o"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_and_status_2(tmp_path: Path, foreground: Path, capsys, args,
                                            needle):  # fmt: skip
    text = tmp_path / "page.png"
    text.write_text("<html>not found</html>")
    names = {"fg": foreground, "missing": tmp_path / "missing.png", "text": text,
             "out": tmp_path / "out"}  # fmt: skip
    status, stdout, stderr = run_cli(capsys, *(a.format(**names) for a in args))
    error = assert_usage_error(status, stderr, "render")
    assert needle in error
    assert stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreground.png", "page.png"]


def assert_usage_error(status: int, stderr: str, command: str) -> str:
    """A mistake as argparse reports one: exit 2, the command's usage, one error line; returns
    that line."""
    assert status == 2, stderr
    lines = stderr.splitlines()
    assert lines and lines[0].startswith(f"usage: overture {command} "), stderr
    errors = [line for line in lines if "error:" in line]
    assert errors == [lines[-1]], stderr
    assert lines[-1].startswith(f"overture {command}: error: "), stderr
    # Every line before the error is the usage (wrapped): options, no traceback or text.
    assert all(line.startswith(("usage:", " ")) for line in lines[:-1]), stderr
    return lines[-1]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["{fg}", "--frmes", "3", "-o", "{out}.mp4"], "unrecognized arguments: --frmes 3"),
        # An abbreviation is a mistake too (allow_abbrev=False): --frame is not --frames.
        (["{fg}", "--frame", "3", "-o", "{out}.mp4"], "unrecognized arguments: --frame 3"),
        (["{fg}", "--thumb", "{out}-t", "-o", "{out}.mp4"], "--thumb"),
        (["{fg}", "--out", "{out}.mp4"], "--out"),
        (["{fg}", "-o", "{taken}/out.mp4"], "taken.mp4 is a file, not a folder"),
        (["{fg}", "-o", "{taken}/sub/out.mp4"], "taken.mp4 is a file, not a folder"),
        (["{fg}", "-o", "{taken}/frames"], "taken.mp4 is a file, not a folder"),
        # No suffix: a folder of PNG frames, where a file is.
        (["{fg}", "-o", "{notes}"], "notes: it is a file, not a folder"),
        (["{fg}", "--thumbnails", "{taken}", "-o", "{out}.mp4"], "it is a file, not a folder"),
        (["{fg}", "-o", "{long}/out.mp4"], "File name too long"),
    ],
)  # fmt: skip
def test_command_line_mistakes_are_usage_errors(
    tmp_path: Path, foreground: Path, capsys, args, needle
):
    taken = tmp_path / "taken.mp4"
    taken.write_bytes(b"a file where a folder would go")
    (tmp_path / "notes").write_text("a file")
    names = {"fg": foreground, "out": tmp_path / "out", "taken": taken,
             "notes": tmp_path / "notes", "long": tmp_path / ("x" * 300)}  # fmt: skip
    argv = [a.format(**names) for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    status, stdout, stderr = run_cli(capsys, *argv)
    error = assert_usage_error(status, stderr, "render")
    assert needle in error and "Errno" not in error
    assert stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "nothing was written"
    assert taken.read_bytes() == b"a file where a folder would go"


def test_a_folder_that_cannot_be_made_is_a_usage_error(tmp_path: Path, foreground: Path):
    # Found only when the render creates it (a permission check passes as root): /proc
    # refuses new folders whoever asks. The installed command, exit status and all.
    run = subprocess.run(
        [sys.executable, "-m", "service.cli", "render", str(foreground), "--frames", "2",
         "-o", "/proc/overture-test/out.mp4"],
        capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=ROOT,
        timeout=120,
    )  # fmt: skip
    error = assert_usage_error(run.returncode, run.stderr, "render")
    assert "/proc/overture-test" in error and "Errno" not in error, error


@pytest.mark.parametrize(
    ("argv", "command"),
    [
        (["serve", "--prot", "8000"], "serve"),
        (["serve", "--work", "2"], "serve"),  # an abbreviation of --workers
        (["api", "--port", "0"], "api"),
        (["api", "--no-mig"], "api"),
        (["worker", "--workers", "many"], "worker"),
        (["worker", "--host", "x"], "worker"),
        (["migrate", "now"], "migrate"),
    ],
)
def test_service_command_mistakes_report_their_own_usage(capsys, argv, command):
    try:
        status = main(argv)
    except SystemExit as exc:
        status = int(exc.code or 0)
    out, err = capsys.readouterr()
    assert_usage_error(status, err, command)
    assert out == ""


def test_progress_bar_only_on_a_terminal(tmp_path: Path, foreground: Path):
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    terminal, pipe = Terminal(), io.StringIO()
    spec = OvertureSpec(frames=3, hold=1)
    render(foreground, tmp_path / "a.zip", spec, progress=terminal)
    render(foreground, tmp_path / "b.zip", spec, progress=pipe)
    drawn = terminal.getvalue()
    # redrawn at each report (the frames written, rising), the last at the total
    assert 1 <= drawn.count("\r[") <= 4
    assert drawn.rsplit("\r", 1)[-1].startswith("[" + "#" * 30 + "] 4/4 frames")
    assert drawn.endswith("\n")
    assert pipe.getvalue() == ""


def test_the_installed_command_runs(tmp_path: Path, foreground: Path):
    out = tmp_path / "out.gif"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run(
        [sys.executable, "-m", "service.cli", "render", str(foreground), "--frames", "3",
         "--hold", "0", "-o", str(out)],
        capture_output=True, text=True, env=env, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""  # not a terminal: no progress bar
    with Image.open(out) as gif:
        assert gif.n_frames == 3


def test_render_loads_none_of_the_service(tmp_path: Path, foreground: Path):
    # A render on the command line has no use for the job queue, the database or the API; they
    # would only add to its start-up.
    out = tmp_path / "out.avi"
    script = (
        "import sys; from service.cli import main; status = main(sys.argv[1:]); "
        "print(sorted({m.split('.')[0] for m in sys.modules} & "
        "{'huey', 'redis', 'sqlalchemy', 'fastapi', 'pydantic_settings', 'psycopg'}))"
    )
    run = subprocess.run(
        [sys.executable, "-c", script, "render", str(foreground), "--frames", "2", "--hold", "0",
         "-o", str(out)],
        capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=ROOT,
        timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[-1] == "[]"
    assert len(list(iio.imiter(out, plugin="FFMPEG"))) == 2


def test_the_help_states_the_thumbnail_width_the_engine_uses(capsys):
    from engine.output_spec import OutputSpec
    from service.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["render", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert f"thumbnail width in pixels (default: {OutputSpec().thumbnail_width})" in help_text


def test_building_the_parser_imports_no_numpy():
    # The command line decodes its inputs in threads while numpy loads: the parser and the
    # prefetch must come before it.
    script = (
        "import sys; from service.cli import build_parser; build_parser(); "
        "from engine.imagefiles import PrefetchedImage; print('numpy' in sys.modules)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"
