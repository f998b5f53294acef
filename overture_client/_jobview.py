"""The part of a job handle that does no I/O, shared by :class:`overture_client.Job` and
:class:`overture_client.AsyncJob`: the state's accessors, what an event or an answer means,
and the bookkeeping of a resumable download."""

from __future__ import annotations

import re
from pathlib import Path
from typing import BinaryIO, TypeVar

import httpx

from overture_client._http import ServerSentEvent
from overture_client.errors import DownloadFailed, JobCanceled, JobFailed
from overture_client.models import (
    JobErrorInfo,
    JobInfo,
    JobLinks,
    JobOutput,
    JobSpec,
    JobStatus,
    Progress,
)

_CONTENT_RANGE = re.compile(r"bytes (\d+)-(\d+)/(\d+|\*)")
View = TypeVar("View", bound="JobView")


class JobView:
    """A job's last known state and the accessors of it."""

    #: Consecutive failures to open (or keep) the event stream before polling instead.
    STREAM_ATTEMPTS = 3
    #: With no byte for this long (the service sends a comment every 15 s), reconnect.
    STREAM_READ_SECONDS = 25.0

    def __init__(self, info: JobInfo) -> None:
        self.info = info

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.id} {self.status}>"

    @property
    def id(self) -> str:
        return self.info.id

    @property
    def status(self) -> JobStatus:
        return self.info.status

    @property
    def progress(self) -> Progress:
        return self.info.progress

    @property
    def output(self) -> JobOutput | None:
        return self.info.output

    @property
    def error(self) -> JobErrorInfo | None:
        return self.info.error

    @property
    def spec(self) -> JobSpec:
        return self.info.spec

    @property
    def links(self) -> JobLinks:
        return self.info.links

    def changed_by(self, info: JobInfo) -> bool:
        """Whether ``info`` says something new (status, progress or attempts)."""

        def key(i: JobInfo) -> tuple[object, ...]:
            return (i.status, i.progress.frames_done, i.progress.frames_total, i.attempts)

        return key(info) != key(self.info)

    def stream_timeout(self, left: float | None) -> httpx.Timeout:
        read = self.STREAM_READ_SECONDS if left is None else min(self.STREAM_READ_SECONDS, left)
        return httpx.Timeout(10.0, read=max(read, 0.01))

    @staticmethod
    def is_event_stream(response: httpx.Response) -> bool:
        content_type = response.headers.get("content-type", "")
        return response.status_code == 200 and content_type.startswith("text/event-stream")

    @staticmethod
    def parse_event(event: ServerSentEvent) -> JobInfo:
        return JobInfo.model_validate_json(event.data)

    def _poster_link(self) -> str:
        # A service from before posters: its path is the same, it answers 404.
        return self.links.poster or f"{self.links.self}/poster"

    def new_download(self) -> DownloadState:
        return DownloadState(self.id)


def outcome(job: View) -> View:
    """``job`` when it succeeded; else its :class:`JobFailed` / :class:`JobCanceled`."""
    if job.info.status == "failed":
        raise JobFailed(job.info)
    if job.info.status == "canceled":
        raise JobCanceled(job.info)
    return job


def download_target(path: Path, info: JobInfo) -> Path:
    """``path``, or the output's file name in it when ``path`` is a folder."""
    if path.is_dir():
        name = info.output.filename if info.output is not None else f"overture-{info.id}"
        return path / name
    return path


class DownloadState:
    """Where a download is: bytes written, the file's validator and size, drops so far."""

    def __init__(self, job_id: str) -> None:
        self.job_id = job_id
        self.written = 0
        self.total: int | None = None
        self.etag: str | None = None
        self.drops = 0

    def headers(self) -> dict[str, str]:
        """The request's headers: the rest of the file after a drop."""
        # identity: a Range counts the bytes as stored, so they are written as they come.
        headers = {"Accept-Encoding": "identity"}
        if not self.written:
            return headers
        headers["Range"] = f"bytes={self.written}-"
        if self.etag is not None and not self.etag.startswith("W/"):
            headers["If-Range"] = self.etag  # a changed file comes whole (200), not spliced
        return headers

    def start(self, response: httpx.Response, out: BinaryIO) -> None:
        """Take an answer's headers: a 206 must continue where the file stops, a 200 is the
        whole file again (the part written so far is dropped)."""
        if response.status_code == 206:
            match = _CONTENT_RANGE.fullmatch(response.headers.get("content-range", ""))
            if match is None or int(match.group(1)) != self.written:
                raise DownloadFailed(
                    f"the server resumed job {self.job_id}'s download at "
                    f"{response.headers.get('content-range')!r}, not at byte {self.written}"
                )
            if match.group(3) != "*":
                self.total = int(match.group(3))
        else:
            out.seek(0)
            out.truncate()
            self.written = 0
            length = response.headers.get("content-length")
            self.total = int(length) if length is not None and length.isdigit() else None
        self.etag = response.headers.get("etag", self.etag)

    def write(self, out: BinaryIO, chunk: bytes) -> None:
        out.write(chunk)
        self.written += len(chunk)

    def complete(self) -> bool:
        return self.total is None or self.written >= self.total

    def dropped(self, resumes: int, cause: Exception | None) -> None:
        """Count a drop; raise :class:`DownloadFailed` past ``resumes`` of them."""
        self.drops += 1
        if self.drops > resumes:
            raise DownloadFailed(
                f"the download of job {self.job_id} dropped {self.drops} times "
                f"({self.written} of {self.total} bytes)"
            ) from cause
