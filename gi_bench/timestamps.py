"""UTC timestamps in the one text form gi-bench writes (ISO 8601 with a trailing ``Z``)."""

from __future__ import annotations

from datetime import UTC, datetime


def utc_now(precise: bool = True) -> str:
    """The current UTC time as ``YYYY-MM-DDTHH:MM:SS.ffffffZ`` (``precise``) or to the second."""
    fmt = "%Y-%m-%dT%H:%M:%S.%fZ" if precise else "%Y-%m-%dT%H:%M:%SZ"
    return datetime.now(UTC).strftime(fmt)
