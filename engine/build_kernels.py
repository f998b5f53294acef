"""Compiles the kernels ahead of time: ``python -m engine.build_kernels [--cpu host]``.

Writes ``engine/_compiled_aot.<platform>.so`` (see :mod:`engine.kernels`) with numba's ``pycc``:
:func:`engine._compiled_skew.render` and :func:`engine._compiled_yuv.rgb_to_yuv420` for their
one signature each, plus ``source_digest()``, the digest of the kernel sources it was built
from (:data:`engine.kernels.KERNEL_SOURCES`), so that a build left behind by older sources is
not used.
Nothing is compiled when the module present is already current (``--force`` rebuilds). The
module is linked in a temporary folder and moved into place, so a process that has the old one
loaded is not disturbed and an interrupted build leaves nothing half-written.

``--cpu``: LLVM's target, ``host`` (the default: this machine's vector instructions) or a
portable one such as ``x86-64-v2`` for an image that will run on other machines.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

from engine import kernels


def _digest_function(value: int) -> Callable[[], int]:
    def source_digest() -> int:
        return value

    return source_digest


def is_current() -> bool:
    """True if ``engine._compiled_aot`` is built from the installed kernel sources."""
    return kernels.load_aot() is not None


def build(cpu: str = "host", force: bool = False) -> Path | None:
    """Compile and install the module; the path written, or None when it was current."""
    if not force and is_current():
        return None
    with warnings.catch_warnings():
        # pycc has been "pending deprecation" since numba 0.57, its replacement not out yet
        warnings.simplefilter("ignore")
        from numba.pycc import CC

        # imported as the JIT imports them, so that the callees pycc compiles through their
        # dispatchers are cached in the digest's folder, not beside the sources
        kernels.load_jit()
        from engine import _compiled_skew, _compiled_yuv

    package = Path(kernels.__file__).parent
    name = kernels.AOT_MODULE.rpartition(".")[2]
    with tempfile.TemporaryDirectory(prefix="overture-aot-") as tmp:
        cc = CC(name)
        cc.output_dir = tmp
        cc.target_cpu = cpu
        cc.verbose = False
        cc.export("render", _compiled_skew.RENDER_SIGNATURE)(_compiled_skew.render.py_func)
        cc.export("rgb_to_yuv420", _compiled_yuv.YUV_SIGNATURE)(_compiled_yuv.rgb_to_yuv420.py_func)
        cc.export("source_digest", "i8()")(_digest_function(kernels.source_digest()))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cc.compile()
        (built,) = Path(tmp).glob(f"{name}.*")
        target = package / built.name
        os.replace(built, target)
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m engine.build_kernels", description=__doc__)
    parser.add_argument("--cpu", default="host", help="LLVM target CPU (default: host)")
    parser.add_argument("--force", action="store_true", help="rebuild even when current")
    args = parser.parse_args(argv)
    try:
        written = build(args.cpu, args.force)
    except ImportError as exc:  # a numba without pycc: the JIT build still runs everything
        print(f"kernels: no ahead-of-time build ({exc}); numba's JIT will be used", file=sys.stderr)
        return 0
    print(f"kernels: built {written}" if written else "kernels: ahead-of-time build is current")
    return 0


if __name__ == "__main__":
    sys.exit(main())
