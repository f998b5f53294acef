"""The kernel's two builds: the ahead-of-time module the set-up compiles, and numba's JIT.

Frames are held against the NumPy reference in test_skew.py through whichever build runs;
here the two builds are held against each other, byte for byte, on the same inputs.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine import kernels
from engine.kernel_constants import TAPS


def test_the_ahead_of_time_build_is_current_and_is_the_one_that_runs() -> None:
    assert kernels.load_aot() is not None, "run: python -m engine.build_kernels"
    assert kernels.kernel_build() == "aot"


def test_a_build_from_other_kernel_sources_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    built_from = kernels.source_digest()
    monkeypatch.setattr(kernels, "source_digest", lambda: built_from ^ 1)
    assert kernels.load_aot() is None


ENGINE = Path(kernels.__file__).parent


def _imported(name: str) -> set[str]:
    """The modules a file of the engine imports, dotted (``from a import b``: a and a.b)."""
    found = set()
    for node in ast.walk(ast.parse((ENGINE / name).read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            found |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
    return found


def _engine_files(name: str) -> set[str]:
    names = {m.split(".")[1] + ".py" for m in _imported(name) if m.startswith("engine.")}
    return {m for m in names if (ENGINE / m).exists()}


def test_the_digest_covers_the_compiled_sources_and_their_leaf_only() -> None:
    # what the two compiled entries import, transitively, is exactly what the digest reads
    seen, todo = set(), ["_compiled_skew.py", "_compiled_yuv.py"]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(_engine_files(name))
    assert seen == set(kernels.KERNEL_SOURCES)
    # the leaf imports neither the engine nor numba: a reference can use it without the JIT
    assert {m.split(".")[0] for m in _imported("kernel_constants.py")} <= {
        "__future__",
        "typing",
        "numpy",
    }


def test_the_jit_cache_folder_is_named_for_the_sources(monkeypatch: pytest.MonkeyPatch) -> None:
    # numba's cache checks only the date of the file defining each function, so an edit to
    # another compiled source must change the folder instead
    render = kernels.load_jit().render
    assert Path(render.stats.cache_path).is_relative_to(kernels.jit_cache_dir())
    before = kernels.jit_cache_dir()
    monkeypatch.setattr(kernels, "source_digest", lambda: 12345)
    assert kernels.jit_cache_dir() != before
    assert kernels.jit_cache_dir().parent == before.parent
    assert kernels.jit_cache_dir("/elsewhere") == Path("/elsewhere", kernels.jit_cache_dir().name)


def test_a_render_process_never_imports_numba(tmp_path) -> None:
    """What the ahead-of-time build is for: no numba, no LLVM, in a command-line render."""
    script = (
        "import sys\n"
        "from PIL import Image\n"
        "from engine.pipeline import render_overture\n"
        "from engine.spec import OvertureSpec\n"
        f"Image.new('RGB', (40, 30), 'teal').save({str(tmp_path / 'fg.png')!r})\n"
        f"render_overture({str(tmp_path / 'fg.png')!r}, {str(tmp_path / 'out.avi')!r},"
        " OvertureSpec(frames=4, hold=1, interpolation='bicubic'))\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'llvmlite')))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True
    )
    assert done.stdout.strip() == "[]"
    assert (tmp_path / "out.avi").stat().st_size > 40 * 30 * 3 * 5


@st.composite
def kernel_calls(draw):
    rows, cols = draw(st.integers(1, 40)), draw(st.integers(1, 40))
    alpha = draw(st.booleans())
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    src = rng.integers(0, 256, (rows, cols, 4 if alpha else draw(st.sampled_from([3, 4]))))
    src = src.astype(np.uint8)
    if alpha:  # premultiplied: no channel above its alpha
        src[..., :3] = np.minimum(src[..., :3], src[..., 3:])
    out_channels = 3 if alpha else src.shape[2]
    vertical = draw(st.booleans())
    image_background = draw(st.booleans())
    bg = rng.integers(0, 256, (rows if image_background else 1, cols * out_channels))
    return {
        "src": src,
        "bg": bg.astype(np.uint8),
        "bg_step": int(image_background),
        "out_shape": (rows, cols, out_channels),
        "alpha": alpha,
        "vertical": vertical,
        "phi": draw(st.one_of(st.floats(0, 90), st.sampled_from([0.0, 26.565051177, 45.0, 90.0]))),
        "fixed": draw(st.sampled_from([0, (cols if vertical else rows) - 1])),
        "sign": draw(st.sampled_from([1, -1])),
        "taps": TAPS[draw(st.sampled_from(sorted(TAPS)))],
    }


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kernel_calls())
def test_ahead_of_time_build_equals_numba_jit_byte_for_byte(call) -> None:
    aot, jit = kernels.load_aot(), kernels.load_jit()
    assert aot is not None
    shape = call.pop("out_shape")
    frames = []
    for render in (aot.render, jit.render):
        out = np.full(shape, 7, dtype=np.uint8)
        kernels.skew_into(out=out, render=render, **call)
        frames.append(out)
    np.testing.assert_array_equal(frames[0], frames[1])
