"""Draw the two sample images the README's examples use (CC0, see examples/README.md).

    .venv/bin/python examples/make_samples.py      # writes examples/sunrise.png, garden.jpg

Both are 640 x 480 and made here from NumPy gradients and Pillow's shapes and built-in font,
so they carry nobody's copyright and each run writes the same pixels. ``sunrise.png`` (a sky,
a sun, hills and a house) plays the paper's first image, ``garden.jpg`` (a green lawn with
flowers) its second: a skewed frame of either shows at a glance which way it moved.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

WIDTH, HEIGHT = 640, 480
HERE = Path(__file__).resolve().parent


def vertical_gradient(top: tuple[int, int, int], bottom: tuple[int, int, int]) -> Image.Image:
    """A ``WIDTH x HEIGHT`` RGB image fading from ``top`` to ``bottom`` row by row."""
    t = np.linspace(0.0, 1.0, HEIGHT)[:, None, None]
    rows = (1 - t) * np.array(top, float) + t * np.array(bottom, float)
    pixels = np.broadcast_to(np.rint(rows), (HEIGHT, WIDTH, 3)).astype(np.uint8)
    return Image.fromarray(np.ascontiguousarray(pixels), "RGB")


def label(draw: ImageDraw.ImageDraw, xy: tuple[int, int], text: str, fill: str) -> None:
    font = ImageFont.load_default(size=44)
    draw.text(xy, text, font=font, fill=fill, stroke_width=2, stroke_fill="black")


def sunrise() -> Image.Image:
    image = vertical_gradient((40, 70, 160), (250, 170, 90))
    draw = ImageDraw.Draw(image)
    draw.ellipse((420, 90, 540, 210), fill=(255, 220, 60), outline=(255, 250, 200), width=4)
    draw.polygon([(0, 360), (160, 250), (330, 360)], fill=(60, 120, 70))
    draw.polygon([(220, 360), (430, 220), (640, 360)], fill=(40, 95, 60))
    draw.rectangle((0, 360, WIDTH, HEIGHT), fill=(70, 140, 60))
    draw.rectangle((90, 300, 210, 400), fill=(200, 60, 50), outline="black", width=3)
    draw.polygon([(80, 300), (150, 245), (220, 300)], fill=(120, 40, 30), outline="black")
    draw.rectangle((135, 345, 165, 400), fill=(90, 50, 20))
    label(draw, (24, 20), "Overture 1", "white")
    return image


def garden() -> Image.Image:
    image = vertical_gradient((150, 210, 240), (40, 130, 50))
    draw = ImageDraw.Draw(image)
    colours = [(230, 60, 90), (250, 200, 40), (170, 90, 220), (250, 250, 250)]
    for k in range(12):
        x, y = 40 + 52 * k, 300 + 60 * (k % 3)
        draw.line((x, y, x, y + 70), fill=(30, 90, 30), width=5)
        for dx, dy in ((-14, 0), (14, 0), (0, -14), (0, 14)):
            draw.ellipse((x + dx - 12, y + dy - 12, x + dx + 12, y + dy + 12), fill=colours[k % 4])
        draw.ellipse((x - 8, y - 8, x + 8, y + 8), fill=(250, 170, 0))
    draw.rectangle((430, 60, 600, 180), outline="white", width=6)
    label(draw, (24, 20), "Overture 2", "yellow")
    return image


def main() -> None:
    sunrise().save(HERE / "sunrise.png", optimize=True)
    garden().save(HERE / "garden.jpg", quality=88, optimize=True)


if __name__ == "__main__":
    main()
