"""Benchmark: a whole ``overture render`` against ffmpeg alone encoding the same frames.

Run: ``.venv/bin/python bench/render.py [--repeat 3] [--width 1920 --height 1080]``

What is timed, in the same run, on the same machine:

- ``overture``: the real command line as a subprocess (``python -m service.cli render
  fg.png --frames 48 --hold 24 -o out.mp4``): Python start-up, imports, decoding the PNG,
  rendering every frame and streaming it into ffmpeg, until the file is complete.
- ``in-process``: :func:`engine.pipeline.render_overture` called in this process after a warm-up
  (no start-up): the steady-state cost of rendering while encoding.
- ``ffmpeg``: the baseline. The same frames are pre-rendered once to ``frames.raw``; then
  ``ffmpeg -f rawvideo -pix_fmt rgb24 -s WxH -r 24 -i frames.raw <the same encoder arguments>``
  (:func:`engine.media.ffmpeg_command`, so the settings are identical).
- ``ffmpeg fed`` (ffmpeg formats): overture sends ffmpeg the lead / hold runs at the movie's
  ends once each and lets ``tpad`` repeat them (:class:`engine.media.Repeats`), and sends mp4
  frames already converted to yuv420p (:mod:`engine.yuv`); this is ffmpeg alone fed that way,
  to tell what those save from overture's own costs.

For ``.mp4`` (libx264 veryfast) encoding dominates; for ``.avi`` (rawvideo bgr24) moving the
bytes does. Target: overture at most 1.1x ffmpeg's time, since rendering overlaps encoding.

Transparent overtures (``--background-color transparent``): the same comparison for ``.mov``
(ProRes 4444, yuva444p10le) and ``.webm`` (VP9 with alpha, yuva420p), the baseline being ffmpeg
alone encoding the same RGBA frames from a raw file with the same arguments; goal within 1.10x.

Peak memory (``getrusage`` in the child): the render process's own RSS and, apart, its ffmpeg
child's, for 24 and for 240 frames; target: the render process within 10% (memory does not grow
with frames). ffmpeg alone is measured too: x264's own queues fill up over the first few dozen
1080p frames, whoever feeds it. And a sequence of 10 images against one of 2 (each image
decoded when its step starts): the render process's peak within 10%.
Every file goes to a temporary folder that is removed at the end.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from engine import media  # noqa: E402
from engine.frames import iter_frames  # noqa: E402
from engine.kernels import rgb_to_yuv420  # noqa: E402
from engine.media.formats import Encoding  # noqa: E402
from engine.pipeline import render_overture  # noqa: E402
from engine.plan import repeated_ends  # noqa: E402
from engine.spec import OvertureSpec  # noqa: E402


def make_foreground(path: Path, width: int, height: int) -> None:
    """A photo-like test card: smooth gradients plus noise, so x264 has real work to do."""
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float32)
    rng = np.random.default_rng(1)
    base = np.stack(
        [
            128 + 100 * np.sin(cols / 97.0),
            128 + 100 * np.cos(rows / 61.0),
            128 + 90 * np.sin((rows + cols) / 143.0),
        ],
        axis=2,
    )
    noise = rng.normal(0, 6, size=base.shape)
    Image.fromarray(np.clip(base + noise, 0, 255).astype(np.uint8)).save(path)


def run(command: list[str]) -> tuple[float, int]:
    """Wall seconds and peak RSS in MiB (the process or any child it waited for)."""
    started = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    elapsed = time.perf_counter() - started
    process.returncode = os.waitstatus_to_exitcode(status)
    stderr = process.stderr.read().decode() if process.stderr else ""
    if process.returncode != 0:
        raise SystemExit(f"{command[:4]}... failed ({process.returncode}): {stderr}")
    return elapsed, usage.ru_maxrss // 1024


def cli(
    foreground: Path | list[Path], output: Path, frames: int, hold: int, *extra: str
) -> list[str]:
    images = [str(p) for p in (foreground if isinstance(foreground, list) else [foreground])]
    return [sys.executable, "-m", "service.cli", "render", *images, "--frames",
            str(frames), "--hold", str(hold), *extra, "-o", str(output)]  # fmt: skip


def repeats_of(spec: OvertureSpec) -> media.Repeats:
    return media.Repeats(*repeated_ends(spec), spec.total_frames)


def prerender(foreground: Path, spec: OvertureSpec, raw: Path, fed_as: str | None = None) -> None:
    """Every frame to ``raw`` as rgb24; with ``fed_as`` a format, the frames as overture sends
    them to ffmpeg for it: the repeats left out, converted to yuv420p where the writer does."""
    image = media.load_image(foreground)
    height, width = image.shape[:2]
    repeats = repeats_of(spec)
    yuv = fed_as is not None and media.sends_yuv420(fed_as, width, height, alpha=spec.transparent)
    with raw.open("wb") as out:
        for k, frame in enumerate(iter_frames(image, None, spec)):
            if fed_as is None or not repeats.repeated(k):
                data = rgb_to_yuv420(frame) if yuv else np.ascontiguousarray(frame)
                out.write(memoryview(data).cast("B"))


def compare(tmp: Path, foreground: Path, suffix: str, spec: OvertureSpec, repeat: int) -> None:
    height, width = np.asarray(Image.open(foreground)).shape[:2]
    fmt = media.output_format(f"x{suffix}")
    alpha = spec.transparent
    encoding = Encoding(alpha=alpha)
    raw = tmp / "frames.raw"
    prerender(foreground, spec, raw)
    raw_pixels = "rgba" if alpha else "rgb24"
    baseline = media.ffmpeg_command(fmt, width, height, spec.fps, str(tmp / f"ff{suffix}"),
                                    source=str(raw), pixels=raw_pixels,
                                    encoding=encoding)  # fmt: skip
    # Like for like: ffmpeg alone fed what overture feeds it (repeats left out, yuv420p).
    sent = tmp / "sent.raw"
    prerender(foreground, spec, sent, fed_as=fmt)
    yuv = media.sends_yuv420(fmt, width, height, alpha=alpha)
    pixels = "yuv420p" if yuv else raw_pixels
    fed = media.ffmpeg_command(fmt, width, height, spec.fps, str(tmp / f"fed{suffix}"),
                               str(sent), repeats_of(spec), pixels, encoding)  # fmt: skip
    extra = ("--background-color", "transparent") if alpha else ()
    command = cli(foreground, tmp / f"cli{suffix}", spec.frames, spec.hold, *extra)
    render_overture(foreground, tmp / f"warm{suffix}", spec)  # JIT and caches warm
    (tmp / f"warm{suffix}").unlink()

    def in_process() -> float:
        started = time.perf_counter()
        render_overture(foreground, tmp / f"inproc{suffix}", spec)
        return time.perf_counter() - started

    contenders = {
        "ffmpeg": lambda: run(baseline)[0],
        "overture": lambda: run(command)[0],
        "in-process": in_process,
    }
    if fmt != "avi":  # the AVI is written directly, every frame
        contenders["ffmpeg fed"] = lambda: run(fed)[0]
    times: dict[str, list[float]] = {name: [] for name in contenders}
    order = list(contenders)
    for _ in range(repeat):  # interleaved, so drift on the shared machine hits all three
        for name in order:
            times[name].append(contenders[name]())
            # Deleting each output drops its dirty pages: no write-back left for the next one.
            for leftover in tmp.glob(f"*{suffix}"):
                leftover.unlink()
        order = order[1:] + order[:1]  # and nobody always goes first
    raw.unlink()
    sent.unlink()
    total = spec.total_frames
    ff = statistics.median(times["ffmpeg"])
    kind = ", transparent (RGBA frames)" if alpha else ""
    print(f"\n{suffix}{kind}  {width}x{height}, {spec.frames} skew + {spec.hold} hold = "
          f"{total} frames, median of {repeat}")  # fmt: skip
    args = media.ffmpeg_output_args(fmt, width, height, encoding=encoding)
    print(f"  ffmpeg args: {' '.join(args)}")
    ff_min = min(times["ffmpeg"])
    for name, values in times.items():
        median = statistics.median(values)
        fastest = min(values)
        print(
            f"  {name:<12} median {median:6.3f} s ({total / median:5.1f} fps) ratio "  # fmt: skip
            f"{median / ff:4.2f}x | min {fastest:6.3f} s ratio {fastest / ff_min:4.2f}x"
        )
    started = time.perf_counter()
    media.load_image(foreground)
    print(
        f"  (of which decoding the {foreground.stat().st_size / 1e6:.1f} MB PNG, which the "
        f"baseline does not do: {time.perf_counter() - started:.3f} s)"
    )
    if fmt != "avi":
        repeats = repeats_of(spec)
        print(
            f"  overture sends ffmpeg {total - repeats.first - repeats.last} of the {total} "
            f"frames, as {pixels}; tpad repeats the rest. 'ffmpeg fed': ffmpeg alone fed so"
        )


# Runs the real command line in a child Python and reports that process's own peak RSS and
# its ffmpeg child's, separately (os.wait4 alone gives the maximum over the process tree).
_MEASURED_CLI = """
import resource, sys
from service.cli import main
status = main(sys.argv[1:])
mib = lambda who: resource.getrusage(who).ru_maxrss // 1024
print("RSS", mib(resource.RUSAGE_SELF), mib(resource.RUSAGE_CHILDREN), file=sys.stderr)
sys.exit(status)
"""


def measured_cli(foreground: Path, output: Path, frames: int) -> tuple[int, int]:
    command = [sys.executable, "-c", _MEASURED_CLI, *cli(foreground, output, frames, 0)[3:]]
    run = subprocess.run(command, capture_output=True, text=True, check=True)
    line = next(x for x in run.stderr.splitlines() if x.startswith("RSS "))
    own, child = (int(v) for v in line.split()[1:])
    return own, child


def memory(tmp: Path, foreground: Path) -> None:
    print("\npeak RSS, .mp4, N skew frames and no hold (MiB)")
    print("  frames   render process   its ffmpeg   ffmpeg alone (from a raw file)")
    width, height = Image.open(foreground).size
    own, child, alone = {}, {}, {}
    for frames in (24, 240):
        own[frames], child[frames] = measured_cli(foreground, tmp / f"mem{frames}.mp4", frames)
        raw = tmp / "frames.raw"
        prerender(foreground, OvertureSpec(frames=frames, hold=0), raw)
        command = media.ffmpeg_command("mp4", width, height, 24, str(tmp / "alone.mp4"), str(raw))
        alone[frames] = run(command)[1]
        raw.unlink()
        print(f"  {frames:>6}   {own[frames]:14d}   {child[frames]:10d}   {alone[frames]:12d}")
    print(
        f"  ratio 240/24: render process {own[240] / own[24]:.3f} (target <= 1.10), "
        f"its ffmpeg {child[240] / child[24]:.3f}, ffmpeg alone {alone[240] / alone[24]:.3f}"
    )


def sequence_memory(tmp: Path, width: int, height: int) -> None:
    """Peak RSS of a sequence of 10 images against one of 2 (.mp4, 8 skew + 2 hold each)."""
    images = []
    for k in range(10):
        path = tmp / f"seq{k}.png"
        make_foreground(path, width, height)
        images.append(path)
    print(f"\npeak RSS, a sequence of N {width}x{height} images, .mp4, 8 skew + 2 hold each (MiB)")
    print("  images   render process   its ffmpeg")
    own = {}
    for count in (2, 10):
        command = [sys.executable, "-c", _MEASURED_CLI,
                   *cli(images[:count], tmp / f"seq{count}.mp4", 8, 2)[3:]]  # fmt: skip
        done = subprocess.run(command, capture_output=True, text=True, check=True)
        line = next(x for x in done.stderr.splitlines() if x.startswith("RSS "))
        own[count], child = (int(v) for v in line.split()[1:])
        print(f"  {count:>6}   {own[count]:14d}   {child:10d}")
    print(f"  ratio 10/2: render process {own[10] / own[2]:.3f} (target <= 1.10)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--only",
        choices=(".mp4", ".avi", "alpha", "memory", "sequence"),
        help="one part: a format, the transparent ones (.mov, .webm), or a memory part",
    )
    parser.add_argument(
        "--alpha-frames", type=int, default=24, help="skew frames of the transparent runs"
    )
    args = parser.parse_args()
    os.chdir(ROOT)  # so that ``python -m service.cli`` finds the project
    spec = OvertureSpec(frames=48, hold=24)
    with tempfile.TemporaryDirectory(prefix="overture-bench-") as folder:
        tmp = Path(folder)
        foreground = tmp / "fg.png"
        make_foreground(foreground, args.width, args.height)
        print(f"overture render vs ffmpeg alone; {os.cpu_count()} cores; ffmpeg "
              f"{media.ffmpeg_command('avi', 1, 1, 24, '-')[0]}")  # fmt: skip
        tiny = tmp / "tiny.png"
        make_foreground(tiny, 64, 48)
        fixed = statistics.median(run(cli(tiny, tmp / "tiny.avi", 2, 0))[0] for _ in range(3))
        print(f"fixed cost of one CLI run (start-up, imports; 64x48, 2 frames): {fixed:.3f} s")
        for suffix in (".mp4", ".avi"):
            if args.only in (None, suffix):
                compare(tmp, foreground, suffix, spec, args.repeat)
        if args.only in (None, "alpha"):
            frames = args.alpha_frames
            clear = OvertureSpec(frames=frames, hold=frames // 2, background_color="transparent")
            for suffix in (".mov", ".webm"):
                compare(tmp, foreground, suffix, clear, args.repeat)
        if args.only in (None, "memory"):
            memory(tmp, foreground)
        if args.only in (None, "sequence"):
            sequence_memory(tmp, args.width, args.height)


if __name__ == "__main__":
    main()
