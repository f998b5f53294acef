"""Shared fixtures: small real image files made on the fly in a temporary folder."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

# Fixtures that tests of several folders ask for by name (the plugin modules are on
# ``pythonpath``, see pyproject.toml).
pytest_plugins = ["postgres", "s3server", "exclusive"]


def gradient(width: int = 64, height: int = 48, seed: int = 0) -> np.ndarray:
    """An ``(height, width, 3)`` uint8 image with distinct, known pixels: red follows the
    column, green the row, blue a smooth wave shifted by ``seed`` (no pixel is black)."""
    rows, cols = np.mgrid[0:height, 0:width]
    red = 10 + (cols * 240 // max(width - 1, 1))
    green = 10 + (rows * 240 // max(height - 1, 1))
    blue = np.rint(130 + 100 * np.sin(cols / 5 + rows / 7 + seed))
    return np.stack([red, green, blue], axis=2).astype(np.uint8)


MakeImage = Callable[..., Path]


@pytest.fixture
def make_image(tmp_path: Path) -> MakeImage:
    """``make_image(name, width=64, height=48, seed=0, format=None, pixels=None, **save)``
    writes the gradient (or ``pixels``) to ``tmp_path / name`` in the format of its suffix
    and returns the path."""

    def make(
        name: str,
        width: int = 64,
        height: int = 48,
        *,
        seed: int = 0,
        format: str | None = None,
        pixels: np.ndarray | None = None,
        **save: object,
    ) -> Path:
        array = gradient(width, height, seed) if pixels is None else pixels
        path = tmp_path / name
        Image.fromarray(array).save(path, format=format, **save)
        return path

    return make


@pytest.fixture
def foreground(make_image: MakeImage) -> Path:
    """A 64x48 PNG foreground."""
    return make_image("foreground.png")


@pytest.fixture
def background(make_image: MakeImage) -> Path:
    """A 64x48 PNG background, other pixels than :func:`foreground`'s."""
    return make_image("background.png", seed=7, pixels=gradient(64, 48, 7)[:, ::-1].copy())
