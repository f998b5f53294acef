"""``overture render``: a render read back, and one clear line with exit status 2 for each kind
of bad input."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import pytest
from PIL import Image

from engine.spec import OvertureSpec
from service.cli import main
from service.render_cli import THUMBNAIL_WIDTH, render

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
    assert status == 2
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("overture: error: ") and needle in lines[0]
    assert stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreground.png", "page.png"]


def test_progress_bar_only_on_a_terminal(tmp_path: Path, foreground: Path):
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    terminal, pipe = Terminal(), io.StringIO()
    spec = OvertureSpec(frames=3, hold=1)
    render(foreground, tmp_path / "a.zip", spec, progress=terminal)
    render(foreground, tmp_path / "b.zip", spec, progress=pipe)
    drawn = terminal.getvalue()
    assert drawn.count("\r[") == 4 and "4/4 frames" in drawn and drawn.endswith("\n")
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


def test_the_help_states_the_thumbnail_width_the_engine_uses():
    from engine.pipeline import ThumbnailSpec

    assert ThumbnailSpec(folder=Path("t")).width == THUMBNAIL_WIDTH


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
