"""One mapping from exceptions to problem types: the API's answer and a failed job's error
take the same slug from :func:`service.errors.as_service_error`."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy.exc import OperationalError

from engine.errors import (
    EngineError,
    ImageDecodeError,
    ImageError,
    ImageTooLargeError,
    OutputFormatError,
    SpecError,
)
from service.errors import NotFound, as_service_error, job_error

ROOT = Path(__file__).resolve().parents[2]

CASES = [
    (ImageTooLargeError("too big", pixels=2_000, limit=1_000), "limit-exceeded", 422),
    (ImageDecodeError("not a PNG"), "invalid-image", 422),
    (ImageError("cannot read it"), "invalid-image", 422),
    (
        SpecError("frames must be at least 2, got 1", field="frames", value=1),
        "validation-error",
        422,
    ),
    (OutputFormatError("no format for '.xyz'"), "validation-error", 422),
    (EngineError("image is empty: (0, 0, 3)", field="image"), "render-failed", 422),
    (MemoryError(), "resources-exhausted", 503),
    (OSError(errno.ENOSPC, "No space left on device"), "storage-full", 507),
    (RuntimeError("ffmpeg: No space left on device"), "storage-full", 507),
    (OperationalError("SELECT 1", {}, Exception("refused")), "service-unavailable", 503),
    (KeyError("format"), "internal-error", 500),
    (NotFound("no job 'x'"), "not-found", 404),
]


@pytest.mark.parametrize(("exc", "slug", "status"), CASES, ids=lambda c: type(c).__name__)
def test_one_slug_for_the_api_and_for_a_failed_job(exc, slug: str, status: int) -> None:
    error = as_service_error(exc)
    assert (error.slug, error.status) == (slug, status)
    assert job_error(exc) == {"type": slug, "detail": error.job_detail}
    assert error.job_detail.endswith(".") or isinstance(exc, NotFound)


def test_the_part_an_upload_names_is_the_field() -> None:
    too_large = as_service_error(ImageTooLargeError("x", pixels=9, limit=4), field="background")
    assert too_large.extensions == {
        "limit": "max_image_pixels",
        "limit_value": 4,
        "field": "background",
    }
    assert too_large.detail == "the background image has 9 pixels, over the limit of 4"
    not_image = as_service_error(ImageDecodeError("cannot identify image"), field="background")
    assert not_image.extensions["field"] == "background"
    assert not_image.detail == "the background is not a usable image: cannot identify image"


def test_a_cause_that_filled_the_disk_is_storage_full() -> None:
    try:
        try:
            raise OSError(errno.EDQUOT, "Disk quota exceeded")
        except OSError as inner:
            raise RuntimeError("the encoder stopped") from inner
    except RuntimeError as outer:
        assert job_error(outer)["type"] == "storage-full"


def test_the_worker_loads_no_http_framework() -> None:
    script = (
        "import sys, service.worker; print(sorted({'fastapi', 'starlette'} & set(sys.modules)))"
    )
    run = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"
