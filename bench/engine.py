"""Frames per second of the skew kernels against OpenCV, Pillow and a plain memory copy.

Run: ``/work/main/.venv/bin/python bench/engine.py [--quick] [--only vertical-nearest]``.

Every figure is measured in the same run, single-threaded (``cv2.setNumThreads(1)``), on a
1920x1080 RGB frame rendered into a preallocated buffer: ours (``FrameRenderer.render``) over a
colour and over an image; ``cv2.warpAffine`` with the same inverse shear matrix and
interpolation, over the colour (constant border) and over the image (the faster of a
transparent border onto a copy of the background, or a warped mask and ``copyTo`` /
``blendLinear``); Pillow's ``Image.transform(AFFINE)`` with the same inverse matrix; and
``np.copyto`` of one frame (the memory floor). The angles sweep the overture's
schedule (0..90). Each cell is the best of several interleaved repeats, the contenders' order
rotating between repeats (the machine is shared, so the best is the least disturbed), each
batch after a few untimed calls (``WARM_CALLS``), timed
by this thread's CPU time (``--wall`` for the wall clock: on a machine that other jobs load,
CPU time is what the renderer itself spent).
``mean`` is the mean of the per-angle fps and ``sched`` the schedule's rate (frames / total
time of one frame per angle).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from engine.frames import FrameRenderer  # noqa: E402
from engine.spec import OvertureSpec  # noqa: E402

COLOR = (200, 30, 40)


def photo_like(rows: int, cols: int, seed: int) -> np.ndarray:
    """Smooth gradients plus noise: compresses and caches like a photograph, not a constant."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols].astype(np.float32)
    base = np.stack([x / cols, y / rows, (x + y) / (rows + cols)], axis=2) * 200
    noise = rng.normal(0, 12, (rows, cols, 3))
    return np.clip(base + noise, 0, 255).astype(np.uint8)


CLOCK = {"cpu": time.thread_time, "wall": time.perf_counter}
# Untimed calls before each timed batch. After another contender (Pillow allocates a frame a
# call; OpenCV over an image copies one), a memory-bound renderer takes about three frames to
# be back at the speed it keeps through an overture's frames: with one call, ours at 90
# degrees measured 2,700-2,800 fps in the table against 3,800 alone; OpenCV, bound by its
# arithmetic there, moved by 1%. Each timed batch is then what a run of frames costs.
WARM_CALLS = 3


def best_fps(
    fns: dict[str, Callable[[], object]], repeats: int, inner: int, clock: str = "cpu"
) -> dict[str, float]:
    """Best-of-``repeats`` frames per second of each function, repeats interleaved."""
    for fn in fns.values():
        fn()  # warm-up: numba compile / cache load, first-touch of buffers
    best = dict.fromkeys(fns, float("inf"))
    names = list(fns)
    for repeat in range(repeats):
        # The order rotates: whichever runs right after Pillow (which allocates a frame per
        # call) measured 15-25% slow even after an untimed call, so no one may always be there.
        turn = repeat % len(names)
        for name in names[turn:] + names[:turn]:
            fn = fns[name]
            for _ in range(WARM_CALLS):  # untimed: back to the steady state of a frame sequence
                fn()
            start = CLOCK[clock]()
            for _ in range(inner):
                fn()
            best[name] = min(best[name], (CLOCK[clock]() - start) / inner)
    return {name: 1.0 / seconds for name, seconds in best.items()}


def shear_matrices(axis: str, phi: float) -> tuple[np.ndarray, tuple[float, ...]]:
    """Inverse maps (output -> source) for OpenCV (2x3, x = column) and Pillow (a..f)."""
    t = float(np.tan(np.deg2rad(phi)))
    if axis == "vertical":  # m = m' - n tan: y_src = y - t x
        return np.array([[1.0, 0.0, 0.0], [-t, 1.0, 0.0]]), (1.0, 0.0, 0.0, -t, 1.0, 0.0)
    return np.array([[1.0, -t, 0.0], [0.0, 1.0, 0.0]]), (1.0, -t, 0.0, 0.0, 1.0, 0.0)


def contenders(on_colour, on_image, fg, bg, fg_pil, out, dst, axis, phi, cv_flag, pil_flag):
    """The renderers of one (axis, interpolation, angle) cell.

    OpenCV over an image is timed two ways, and ours is compared with the faster at each
    angle: the background copied into the destination and ``warpAffine`` with
    ``BORDER_TRANSPARENT``; or the warp over black, a warped coverage mask and
    ``copyTo`` (nearest) / ``blendLinear`` (bilinear) over the background.
    """
    import cv2
    from PIL import Image

    rows, cols = fg.shape[:2]
    matrix, affine = shear_matrices(axis, phi)
    ones = _ones(rows, cols)
    return {
        "ours/colour": lambda: on_colour.render(phi, out=out),
        "ours/image": lambda: on_image.render(phi, out=out),
        "opencv/colour": lambda: cv2.warpAffine(
            fg,
            matrix,
            (cols, rows),
            dst=dst,
            flags=cv_flag | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=COLOR,
        ),
        "opencv/image-transparent": lambda: cv2.warpAffine(
            fg,
            matrix,
            (cols, rows),
            dst=_copied(dst, bg),
            flags=cv_flag | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_TRANSPARENT,
        ),
        "opencv/image-mask": lambda: _opencv_masked(fg, bg, ones, matrix, cv_flag, dst),
        "pillow": lambda: fg_pil.transform(
            (cols, rows), Image.Transform.AFFINE, affine, resample=pil_flag, fillcolor=COLOR
        ),
    }


_ONES: dict[tuple[int, int], np.ndarray] = {}


def _ones(rows: int, cols: int) -> np.ndarray:
    if (rows, cols) not in _ONES:
        _ONES[(rows, cols)] = np.full((rows, cols), 255, np.uint8)
    return _ONES[(rows, cols)]


def _opencv_masked(fg, bg, ones, matrix, cv_flag, dst):
    """OpenCV's other way over an image: warp, warp a coverage mask, composite by it."""
    import cv2

    rows, cols = fg.shape[:2]
    flags = cv_flag | cv2.WARP_INVERSE_MAP
    warped = cv2.warpAffine(fg, matrix, (cols, rows), flags=flags, borderValue=0)
    mask = cv2.warpAffine(ones, matrix, (cols, rows), flags=flags, borderValue=0)
    if cv_flag == cv2.INTER_NEAREST:
        np.copyto(dst, bg)
        return cv2.copyTo(warped, mask, dst)
    weight = mask.astype(np.float32) * (1 / 255)
    return cv2.blendLinear(warped, bg, weight, 1 - weight, dst=dst)


def _copied(dst: np.ndarray, src: np.ndarray) -> np.ndarray:
    np.copyto(dst, src)
    return dst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer angles and repeats")
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument(
        "--wall",
        action="store_true",
        help="time by the wall clock instead of this thread's CPU time",
    )
    parser.add_argument(
        "--only",
        action="append",
        metavar="AXIS-INTERP",
        help="bench only these cells, e.g. vertical-nearest (repeatable)",
    )
    args = parser.parse_args()
    clock = "wall" if args.wall else "cpu"

    import cv2
    from PIL import Image

    cv2.setNumThreads(1)
    rows, cols = args.height, args.width
    angles = [0, 30, 60, 90] if args.quick else [0, 15, 30, 45, 60, 75, 90]
    repeats, inner = (3, 3) if args.quick else (7, 4)
    fg, bg = photo_like(rows, cols, 1), photo_like(rows, cols, 2)[:, ::-1].copy()
    out = np.empty_like(fg)
    dst = np.empty_like(fg)
    fg_pil = Image.fromarray(fg)

    clock_name = "wall clock" if args.wall else "thread CPU time"
    floor = best_fps({"copy": lambda: np.copyto(out, fg)}, repeats, inner * 2, clock)["copy"]
    print(
        f"{cols}x{rows} RGB, single thread, {clock_name}; np.copyto of one frame: {floor:7.0f} fps "
        f"(memory floor)\n"
    )
    methods = (
        "ours/colour",
        "opencv/colour",
        "ours/image",
        "opencv/image-transparent",
        "opencv/image-mask",
        "pillow",
    )
    header = (
        f"{'axis':<10} {'interp':<8} {'method':<25}"
        + "".join(f"{a:>7}" for a in angles)
        + f"{'mean':>8}{'sched':>8}{'x cv2':>7}{'xcv2 s':>7}"
    )
    print(header)
    print("-" * len(header))
    summary = []
    for axis in ("vertical", "horizontal"):
        for interpolation in ("nearest", "bilinear"):
            if args.only and f"{axis}-{interpolation}" not in args.only:
                continue
            spec = OvertureSpec(axis=axis, interpolation=interpolation, background_color=COLOR)
            on_colour = FrameRenderer(fg, None, spec)
            on_image = FrameRenderer(fg, bg, spec)
            cv_flag = cv2.INTER_NEAREST if interpolation == "nearest" else cv2.INTER_LINEAR
            pil_flag = (
                Image.Resampling.NEAREST
                if interpolation == "nearest"
                else Image.Resampling.BILINEAR
            )
            table = {m: [] for m in (*methods, "opencv/image")}
            for phi in angles:
                fps = best_fps(
                    contenders(
                        on_colour, on_image, fg, bg, fg_pil, out, dst, axis, phi, cv_flag, pil_flag
                    ),
                    repeats,
                    inner,
                    clock,
                )
                for m in methods:
                    table[m].append(fps[m])
                table["opencv/image"].append(
                    max(fps["opencv/image-transparent"], fps["opencv/image-mask"])
                )
            for m in methods:
                values = np.array(table[m])
                mean = float(values.mean())
                sched = len(angles) / float(np.sum(1.0 / values))
                # Each is compared with OpenCV doing the same job: over a colour, or over the
                # image (the faster of its two ways at each angle); Pillow with OpenCV over a
                # colour, which is what it does.
                baseline = np.array(
                    table["opencv/image" if m.endswith("image") else "opencv/colour"]
                )
                cv_mean = float(baseline.mean())
                cv_sched = len(angles) / float(np.sum(1.0 / baseline))
                print(
                    f"{axis:<10} {interpolation:<8} {m:<25}"
                    + "".join(f"{v:7.0f}" for v in values)
                    + f"{mean:8.0f}{sched:8.0f}{mean / cv_mean:7.2f}{sched / cv_sched:7.2f}"
                )
                if m.startswith("ours"):
                    summary.append((axis, interpolation, m, mean / cv_mean, sched / cv_sched))
            print()
    print(f"ratios to OpenCV (mean of per-angle fps / schedule rate); memory floor {floor:.0f} fps")
    for axis, interpolation, m, ratio, sched in summary:
        print(f"  {axis:<10} {interpolation:<8} {m:<12} {ratio:5.2f}x  {sched:5.2f}x")


if __name__ == "__main__":
    main()
