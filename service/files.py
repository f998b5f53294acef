"""Where a job's files live: under the files folder, addressed by job id only.

A client never chooses a name that reaches the file system: uploads are stored as
``foreground`` / ``background`` plus an extension taken from the decoded format.
"""

from __future__ import annotations

import errno
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from engine.media.formats import OUTPUT_FORMATS, POSTER_FORMATS

# fullmatch, not match with "$": "$" also matches before a final newline.
_JOB_ID = re.compile(r"[0-9a-f]{32}")


def is_job_id(text: str) -> bool:
    """Whether ``text`` is a job id (32 lowercase hexadecimal digits, nothing around them)."""
    return _JOB_ID.fullmatch(text) is not None


# "No space left on device" and "disk quota exceeded": no room for the files, whatever the
# free space the file system reports to everyone else.
DISK_FULL_ERRNOS: frozenset[int] = frozenset({errno.ENOSPC, errno.EDQUOT})


@dataclass(frozen=True)
class JobFiles:
    """The folder of one job and the names inside it."""

    root: Path
    job_id: str

    def __post_init__(self) -> None:
        if not is_job_id(self.job_id):
            raise ValueError(f"not a job id: {self.job_id!r}")

    @property
    def folder(self) -> Path:
        # Two levels of fan-out keep any one folder small with many jobs.
        return self.root / self.job_id[:2] / self.job_id

    def input_path(self, role: str, extension: str, index: int = 0) -> Path:
        """``role`` is 'foreground' or 'background'; ``extension`` like '.png'. ``index``: the
        foreground's place in a sequence, from 0 (``foreground.png``, then
        ``foreground-01.png``, ``foreground-02.png``, ...)."""
        if role not in ("foreground", "background"):
            raise ValueError(f"unknown input role {role!r}")
        if index < 0 or (index and role != "foreground"):
            raise ValueError(f"no {role} input number {index}")
        name = role if index == 0 else f"{role}-{index:02d}"
        return self.folder / "inputs" / f"{name}{extension}"

    def poster_path(self, format: str) -> Path:
        """The job's poster: ``poster.jpg`` (``jpeg``) or ``poster.png`` (``png``, for a
        transparent overture)."""
        return self.folder / f"poster.{POSTER_FORMATS[format]}"

    def video_path(self, format: str) -> Path:
        """The job's output in ``format``: ``overture`` with the format table's suffix."""
        return self.folder / f"overture{OUTPUT_FORMATS[format].suffix}"

    @property
    def thumbnails_dir(self) -> Path:
        return self.folder / "thumbnails"

    @property
    def work_dir(self) -> Path:
        """Scratch space for an attempt's temporary outputs (renamed into place on success)."""
        return self.folder / "work"

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
