"""Worst-case peak memory of a worker at the default limits, against the bound and a baseline.

Each case is rendered in a fresh process the way the worker renders it
(:func:`engine.pipeline.render_overture` with the worker's thumbnails), after the worker's
warm-up; the peak RSS of that process (``ru_maxrss``) and of its ffmpeg child
(``RUSAGE_CHILDREN``) are printed with the bound of docs/design.md ("Bounds and memory").
The baseline, measured in the same run: ffmpeg alone encoding frames of the same size with the
same arguments (frames from a file), and a worker process that rendered nothing.

    .venv/bin/python bench/memory.py            # every case
    .venv/bin/python bench/memory.py --case fg-bg-40mpx-mp4
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if sys.path[0] == str(Path(__file__).resolve().parent):
    sys.path[0] = str(REPO)  # bench/engine.py would shadow the engine package
MIB = 2**20

# The cases: the largest of each input and output the default limits accept.
CASES: dict[str, dict] = {
    # Two inputs of max_image_pixels (40 Mpx, RGBA foreground, EXIF-rotated JPEG background),
    # fitted into the largest frame (3840 x 2160), bicubic, mp4, widest thumbnails.
    "fg-bg-40mpx-mp4": {
        "fg": (6324, 6324, "RGBA"),
        "bg": (6324, 6324, "JPEG6"),
        "spec": {
            "frames": 4,
            "hold": 40,
            "lead": 2,
            "width": 3840,
            "height": 2160,
            "interpolation": "bicubic",
        },
        "format": "mp4",
        "thumbnail_width": 1024,
    },
    # The largest frame from the image itself, and the largest sprite sheet under its cap.
    "4k-webm-sprite": {
        "fg": (3840, 2160, "RGB"),
        "bg": None,
        "spec": {"frames": 30, "hold": 20, "interpolation": "bilinear"},
        "format": "webm",
        "thumbnail_width": 1024,
    },
    "4k-gif": {
        "fg": (3840, 2160, "RGB"),
        "bg": (3840, 2160, "RGB"),
        "spec": {"frames": 4, "hold": 4, "composite": "paper-xor"},
        "format": "gif",
        "thumbnail_width": 160,
    },
    # The tallest frame accepted (sides up to 16384): encoder padding, boxed thumbnails.
    "tall-1x16384-mp4": {
        "fg": (1, 16384, "RGB"),
        "bg": None,
        "spec": {"frames": 10, "hold": 1990},
        "format": "mp4",
        "thumbnail_width": 1024,
    },
}

CHILD = r"""
import io, json, resource, sys, tempfile
from pathlib import Path
import numpy as np
from PIL import Image
case = json.loads(sys.argv[1])
folder = Path(sys.argv[2])
from service.worker import warm_up
from engine.output_spec import OutputSpec
from engine.pipeline import render_overture
from engine.spec import OvertureSpec
from service.settings import Settings
settings = Settings()
warm_up()
idle = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
if case.get("idle"):
    print(json.dumps({"worker_kib": idle, "ffmpeg_kib": 0, "idle_kib": idle}))
    sys.exit()
paths = {}
for role in ("fg", "bg"):
    if case[role] is None:
        continue
    w, h, kind = case[role]
    # Smooth pictures: they compress under the upload limit, as real 40 Mpx photos do.
    x = np.linspace(0, 255, w, dtype=np.float32)[None, :]
    y = np.linspace(0, 255, h, dtype=np.float32)[:, None]
    rgb = np.stack(np.broadcast_arrays((x + y) / 2, x, y), axis=2).astype(np.uint8)
    if kind == "RGBA":
        alpha = np.full((h, w, 1), 200, np.uint8)
        im = Image.fromarray(np.concatenate([rgb, alpha], axis=2))
        path = folder / f"{role}.png"; im.save(path, compress_level=1)
    elif kind == "JPEG6":
        im = Image.fromarray(rgb); exif = im.getexif(); exif[0x0112] = 6
        path = folder / f"{role}.jpg"; im.save(path, quality=90, exif=exif)
    else:
        path = folder / f"{role}.png"; Image.fromarray(rgb).save(path, compress_level=1)
    del rgb
    paths[role] = path
    print(f"{role}: {path.stat().st_size / 2**20:.1f} MiB", file=sys.stderr)
import gc, os, threading; gc.collect()
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
# ffmpeg's own peak: VmHWM of each child after its exec (RUSAGE_CHILDREN would count the
# parent's pages the child shared before exec), read until it exits.
peaks = {}
stop = threading.Event()
def watch():
    while not stop.wait(0.01):
        for task in os.listdir("/proc/self/task"):
            try:
                kids = open(f"/proc/self/task/{task}/children").read().split()
            except OSError:
                continue
            for pid in kids:
                try:
                    status = open(f"/proc/{pid}/status").read()
                except OSError:
                    continue
                if "ffmpeg" not in status.splitlines()[0]:
                    continue
                hwm = int(status.split("VmHWM:")[1].split()[0])
                peaks[pid] = max(peaks.get(pid, 0), hwm)
threading.Thread(target=watch, daemon=True).start()
spec = OvertureSpec.from_mapping(case["spec"])
out = folder / f"overture.{case['format']}"
result = render_overture(paths["fg"], out, spec, background=paths.get("bg"),
    output_spec=OutputSpec(case["format"], thumbnail_width=case["thumbnail_width"]),
    thumbnails=folder / "thumbnails",
    max_image_pixels=settings.max_image_pixels)
print(json.dumps({
    "worker_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
    "ffmpeg_kib": (stop.set(), max(peaks.values(), default=0))[1],
    "idle_kib": idle, "before_kib": before,
    "frame": [result.frame_width, result.frame_height], "frames": result.frames,
    "sprite": None if result.sprite is None else [result.sprite.columns * result.sprite.tile_width,
                                                  result.sprite.rows * result.sprite.tile_height],
}))
"""


def run_case(case: dict) -> dict:
    with tempfile.TemporaryDirectory(prefix="overture-bench-memory-") as folder:
        done = subprocess.run(
            [sys.executable, "-c", CHILD, json.dumps(case), folder],
            capture_output=True, text=True, cwd=REPO, check=False,
        )  # fmt: skip
        if done.returncode != 0:
            raise SystemExit(done.stderr[-3000:])
        return json.loads(done.stdout.strip().splitlines()[-1])


def ffmpeg_alone(fmt: str, width: int, height: int, frames: int) -> int:
    """Peak RSS (KiB) of ffmpeg encoding ``frames`` frames of that size with our arguments."""
    from engine.media import ffmpeg_command, sends_yuv420
    from engine.yuv import yuv420_bytes

    pixels = "yuv420p" if sends_yuv420(fmt, width, height) else "rgb24"
    size = yuv420_bytes(width, height) if pixels == "yuv420p" else width * height * 3
    with tempfile.TemporaryDirectory(prefix="overture-bench-ffmpeg-") as folder:
        raw = Path(folder) / "frames.raw"
        with raw.open("wb") as handle:
            frame = bytes(range(256)) * (size // 256) + bytes(size % 256)
            for _ in range(frames):
                handle.write(frame)
        command = ffmpeg_command(fmt, width, height, 24.0, str(Path(folder) / f"o.{fmt}"),
                                 source=str(raw), pixels=pixels)  # fmt: skip
        done = subprocess.run(
            ["/usr/bin/time", "-f", "%M", *command], capture_output=True, text=True, check=True
        )
        return int(done.stderr.strip().splitlines()[-1])


def bound_mib(case: dict, result: dict) -> float:
    """The bound of docs/design.md for the worker process: B0 + 10 B/px of the largest input
    + 4 B/px of the other + 40 B/px of the frame + 4 B/px of the sprite (+ 10 B/px of a
    thumbnail)."""
    inputs = sorted(
        (w * h for w, h, _ in (case["fg"], case["bg"] or (0, 0, "")) if w), reverse=True
    ) + [0]
    frame = result["frame"][0] * result["frame"][1]
    sprite = 0 if result["sprite"] is None else result["sprite"][0] * result["sprite"][1]
    thumb = 4 * case["thumbnail_width"] ** 2
    return (result["idle_kib"] * 1024 + 10 * inputs[0] + 4 * inputs[1] + 40 * frame
            + 4 * sprite + 10 * thumb) / MIB  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), action="append")
    args = parser.parse_args()
    idle = run_case({"idle": True, "fg": None, "bg": None})["idle_kib"]
    print(f"worker process after warm-up, no job: {idle / 1024:.0f} MiB peak RSS (baseline)")
    print(f"{'case':<20} {'frame':>11} {'worker':>8} {'bound':>7} {'ffmpeg':>8} "
          f"{'ffmpeg alone':>12} {'ratio':>6}")  # fmt: skip
    worst = ("", 0.0)
    for name in args.case or CASES:
        case = CASES[name]
        result = run_case(case)
        worker = result["worker_kib"] / 1024
        ffmpeg = result["ffmpeg_kib"] / 1024
        alone = 0.0
        if case["format"] in ("mp4", "webm", "gif"):
            alone = ffmpeg_alone(case["format"], *result["frame"], min(result["frames"], 60)) / 1024
        bound = bound_mib(case, result)
        w, h = result["frame"]
        ratio = f"{ffmpeg / alone:6.2f}" if alone else "     -"
        print(f"{name:<20} {f'{w}x{h}':>11} {worker:7.0f}M {bound:6.0f}M {ffmpeg:7.0f}M "
              f"{alone:11.0f}M {ratio}")  # fmt: skip
        assert worker <= bound, f"{name}: {worker:.0f} MiB over the bound {bound:.0f} MiB"
        if worker + ffmpeg > worst[1]:
            worst = (name, worker + ffmpeg)
    print(f"worst case: {worst[0]}, worker + its ffmpeg = {worst[1]:.0f} MiB peak RSS")


if __name__ == "__main__":
    main()
