"""Overture's engine: the paper's skew overture as pure NumPy functions, plus one media edge.

The core modules (``skew``, ``schedule``, ``composite``, ``plan``, ``frames``, ``fit``,
``color``, ``spec``) take arrays and return arrays. Only ``media`` (decoding images, encoding
video and thumbnails) and ``pipeline`` (which wires media to the core) touch files.
"""

from engine.errors import EngineError
from engine.spec import OvertureSpec

__all__ = ["EngineError", "OvertureSpec"]
