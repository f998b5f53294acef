"""Benchmark: how right the ETA of a running job is, for every format, against the frame count.

Run: ``.venv/bin/python bench/eta.py [--width 960 --height 540 --frames 160 --hold 80]``

Each format's overture is rendered in this process by :func:`engine.pipeline.render_overture`,
recording every progress report (the encoder's own frame count, as the worker writes it). At
the reports where a quarter, half and three quarters of the frames are done, the ETA the
service would answer (:func:`service.eta.seconds_left`) is compared with the time the render
really still took; the baseline is the estimate by frame count alone (the rate so far times
the frames left), computed from the same reports. Printed: the error of each, in per cent of
the true time left (the target: within 15% from a quarter of the frames on).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # bench/engine.py must not stand for the engine package

from engine.output_spec import OutputSpec  # noqa: E402
from engine.pipeline import render_overture  # noqa: E402
from engine.spec import OvertureSpec  # noqa: E402
from service.eta import seconds_left  # noqa: E402

FORMATS = ("mp4", "webm", "gif", "avi", "zip")
EXAMPLE = ROOT / "examples" / "garden.jpg"


def measure(fmt: str, spec: OvertureSpec, folder: Path) -> list[tuple[float, float, float]]:
    marks: list[tuple[float, int]] = []
    start = time.monotonic()
    render_overture(
        EXAMPLE,
        folder / f"out.{fmt}",
        spec,
        OutputSpec(format=fmt),
        thumbnails=folder / f"thumbs-{fmt}",
        on_progress=lambda done, total: marks.append((time.monotonic() - start, done)),
    )
    end = time.monotonic() - start
    total = spec.total_frames
    mapping = {**spec.to_mapping(), "format": fmt}
    rows = []
    for share in (0.25, 0.5, 0.75):
        at, done = next(m for m in marks if m[1] >= share * total)
        ours = seconds_left(mapping, done, total, at) or 0.0
        by_count = (total - done) * at / done
        rows.append((end - at, ours, by_count))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=960)
    parser.add_argument("--height", type=int, default=540)
    parser.add_argument("--frames", type=int, default=160)
    parser.add_argument("--hold", type=int, default=80)
    args = parser.parse_args()
    spec = OvertureSpec(frames=args.frames, hold=args.hold, width=args.width, height=args.height)
    print(f"{spec.total_frames} frames of {args.width}x{args.height} (garden.jpg)")
    print("format  done  true left  ETA (error)       frame count (error)")
    with tempfile.TemporaryDirectory() as folder:
        for fmt in FORMATS:
            for share, (true, ours, by_count) in zip(
                (25, 50, 75), measure(fmt, spec, Path(folder)), strict=True
            ):
                ours_error = (ours - true) / true
                count_error = (by_count - true) / true
                print(
                    f"{fmt:6}  {share:3}%  {true:7.2f} s  {ours:6.2f} s ({ours_error:+5.0%})"
                    f"  {by_count:6.2f} s ({count_error:+5.0%})"
                )


if __name__ == "__main__":
    main()
