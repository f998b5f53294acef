"""A job's spec, the one type submit, the worker and the API's schema share: the overture
(:class:`engine.spec.OvertureSpec`) and how it is written (:class:`engine.output_spec.OutputSpec`,
the fields of it a job may set: :data:`engine.output_spec.REQUEST_FIELDS`).

The job row stores :meth:`JobRequest.to_mapping`, one flat JSON object with every field
filled in, validated once at submit; the worker rebuilds the request from it with
:meth:`JobRequest.from_mapping`. The rules and the defaults are the engine's: the service
adds only that a job writes one file (:data:`engine.media.FILE_FORMATS`) and the configured
limits (:func:`service.submit.check_limits`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from engine.errors import SpecError
from engine.media.formats import FILE_FORMATS
from engine.output_spec import REQUEST_FIELDS, OutputSpec
from engine.spec import OvertureSpec, check_choice, check_integer

#: The overture's fields, then the output's a job may set, then the service's own (where the
#: result is announced, how long it is kept): every field of a job's spec.
RENDER_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(OvertureSpec))
SERVICE_FIELDS: tuple[str, ...] = ("webhook_url", "retention_seconds")
JOB_SPEC_FIELDS: tuple[str, ...] = (*RENDER_FIELDS, *REQUEST_FIELDS, *SERVICE_FIELDS)
# A URL longer than this is not one a receiver needs (browsers and CDNs stop near 8 KiB).
MAX_WEBHOOK_URL_LENGTH = 2048


@dataclass(frozen=True)
class JobRequest:
    """A job's validated spec: what to render and how to write it."""

    spec: OvertureSpec
    output: OutputSpec = field(default_factory=OutputSpec)
    webhook_url: str | None = None
    retention_seconds: int | None = None

    @classmethod
    def from_mapping(cls, data: dict[str, Any]) -> JobRequest:
        """Validate a flat mapping of :data:`JOB_SPEC_FIELDS` (None: the default);
        :class:`SpecError` names the first bad field, an unknown one included."""
        unknown = sorted(set(data) - set(JOB_SPEC_FIELDS))
        if unknown:
            raise SpecError(
                f"unknown spec field(s): {', '.join(unknown)}", field=unknown[0], value=unknown
            )
        spec = OvertureSpec.from_mapping({k: v for k, v in data.items() if k in RENDER_FIELDS})
        if data.get("format") is not None:
            check_choice("format", data["format"], FILE_FORMATS)
        output = OutputSpec.from_mapping({k: v for k, v in data.items() if k in REQUEST_FIELDS})
        webhook_url = data.get("webhook_url")
        if webhook_url is not None and (
            not isinstance(webhook_url, str) or not 0 < len(webhook_url) <= MAX_WEBHOOK_URL_LENGTH
        ):
            raise SpecError(
                f"webhook_url must be a URL of at most {MAX_WEBHOOK_URL_LENGTH} characters",
                field="webhook_url",
                value=webhook_url if isinstance(webhook_url, str) else repr(webhook_url),
            )
        retention = data.get("retention_seconds")
        if retention is not None:
            check_integer("retention_seconds", retention, minimum=1)
        return cls(spec=spec, output=output, webhook_url=webhook_url, retention_seconds=retention)

    def to_mapping(self) -> dict[str, Any]:
        """What the job row stores: the overture's mapping and the output's job fields."""
        output = self.output.to_mapping()
        return {
            **self.spec.to_mapping(),
            **{name: output[name] for name in REQUEST_FIELDS},
            "webhook_url": self.webhook_url,
            "retention_seconds": self.retention_seconds,
        }

    @property
    def format(self) -> str:
        return self.output.format

    @property
    def thumbnail_width(self) -> int:
        return self.output.thumbnail_width
