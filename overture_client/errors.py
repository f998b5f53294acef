"""The client's exceptions::

    OvertureError                 anything this client raises on purpose
    ├── ApiError                  the service refused a request: .problem (problem+json),
    │   │                         .status, .type, .slug, .detail, .field, .limit, .limit_value
    │   ├── BadRequestError       400
    │   ├── AuthenticationError   401: no key, or one the service does not know
    │   ├── ForbiddenError        403: a cross-origin request, a bad or expired signed link
    │   ├── NotFoundError         404
    │   ├── ConflictError         409: an output of a job that has not succeeded
    │   ├── GoneError             410: expired outputs
    │   ├── ValidationError       422: the spec or an image refused; a limit exceeded
    │   ├── RateLimitedError      429: retried first, raised when the retries are used up
    │   └── UnavailableError      503: retried first, raised when the retries are used up
    ├── ConnectionFailed          the service could not be reached (after the retries)
    ├── DownloadFailed            a download could not be completed after its resumes
    ├── JobError                  the job ended otherwise than succeeded: .job
    │   ├── JobFailed             failed: .error (its type and detail)
    │   └── JobCanceled           canceled
    ├── WaitTimeout               Job.wait's timeout passed (also a TimeoutError)
    └── WebhookVerificationError  a delivery whose signature or timestamp does not verify

Only :class:`ApiError` carries a problem: it is built from the answer's body, or from its
status alone when the body is not problem+json (a proxy's own error page).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from overture_client.models import Problem

if TYPE_CHECKING:
    from overture_client.models import JobErrorInfo, JobInfo


class OvertureError(Exception):
    """Base of every exception the client raises on purpose."""


class ApiError(OvertureError):
    """An answer of the service with a 4xx or 5xx status, with its problem+json."""

    def __init__(self, problem: Problem, *, retry_after: float | None = None) -> None:
        super().__init__(f"{problem.status} {problem.slug}: {problem.detail}")
        self.problem = problem
        self.retry_after = retry_after

    @property
    def status(self) -> int:
        return self.problem.status

    @property
    def type(self) -> str:
        return self.problem.type

    @property
    def slug(self) -> str:
        return self.problem.slug

    @property
    def detail(self) -> str:
        return self.problem.detail

    @property
    def field(self) -> str | None:
        return self.problem.field

    @property
    def limit(self) -> str | None:
        return self.problem.limit

    @property
    def limit_value(self) -> float | None:
        return self.problem.limit_value


class BadRequestError(ApiError):
    pass


class AuthenticationError(ApiError):
    pass


class ForbiddenError(ApiError):
    pass


class NotFoundError(ApiError):
    pass


class ConflictError(ApiError):
    pass


class GoneError(ApiError):
    pass


class ValidationError(ApiError):
    pass


class RateLimitedError(ApiError):
    pass


class UnavailableError(ApiError):
    pass


_BY_STATUS: dict[int, type[ApiError]] = {
    400: BadRequestError,
    401: AuthenticationError,
    403: ForbiddenError,
    404: NotFoundError,
    409: ConflictError,
    410: GoneError,
    422: ValidationError,
    429: RateLimitedError,
    503: UnavailableError,
}


def api_error(problem: Problem, *, retry_after: float | None = None) -> ApiError:
    """The exception of ``problem``'s status (:class:`ApiError` for one without its own)."""
    return _BY_STATUS.get(problem.status, ApiError)(problem, retry_after=retry_after)


def problem_of(status: int, body: Any, reason: str) -> Problem:
    """The problem of an answer: its body when that is a problem object, else one made of
    the status (``reason`` as the detail)."""
    if isinstance(body, dict):
        try:
            return Problem.model_validate(body)
        except ValueError:
            pass
    slug = "http-" + str(status)
    return Problem(
        type="about:blank#" + slug, title=reason or slug, status=status, detail=reason or slug
    )


class ConnectionFailed(OvertureError):
    """The service did not answer (refused, reset, timed out), after the retries."""


class DownloadFailed(OvertureError):
    """A download that could not be completed (the connection dropped more often than
    the resumes allowed, or the server answered a range that does not continue the file)."""


class JobError(OvertureError):
    """The job ended otherwise than succeeded."""

    def __init__(self, message: str, job: JobInfo) -> None:
        super().__init__(message)
        self.job = job


class JobFailed(JobError):
    """The job failed; ``error`` says why (``type`` a slug, ``detail`` a sentence)."""

    def __init__(self, job: JobInfo) -> None:
        error = job.error
        text = f"{error.type}: {error.detail}" if error is not None else "failed"
        super().__init__(f"job {job.id} failed: {text}", job)

    @property
    def error(self) -> JobErrorInfo | None:
        return self.job.error


class JobCanceled(JobError):
    def __init__(self, job: JobInfo) -> None:
        super().__init__(f"job {job.id} was canceled", job)


class WaitTimeout(OvertureError, TimeoutError):
    """``Job.wait`` gave up: the job was not final within the timeout."""


class WebhookVerificationError(OvertureError):
    """A webhook delivery that does not verify: headers missing, timestamp outside the
    tolerance, or no signature matching the secret."""
