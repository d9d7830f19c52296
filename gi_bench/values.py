"""Checks of plain values read from configs, JSON documents and files (no numpy needed)."""

from __future__ import annotations

import numbers
from typing import Any


def is_int(value: Any) -> bool:
    """A Python ``int`` that is not a ``bool`` (what a JSON integer or a parsed option is)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    """An integer of Python or numpy, not a boolean of either."""
    return isinstance(value, numbers.Integral) and not _is_bool(value)


def is_real(value: Any) -> bool:
    """A real number of Python or numpy (integer or float), not a boolean of either."""
    return isinstance(value, numbers.Real) and not _is_bool(value)


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool) or type(value).__name__ == "bool_"  # numpy.bool_ without importing numpy


def nested_get(doc: Any, *keys: str) -> Any:
    """``doc[k1][k2]...``, or None where a level is missing or not a dict (for documents of unknown shape)."""
    for key in keys:
        if not isinstance(doc, dict):
            return None
        doc = doc.get(key)
    return doc
