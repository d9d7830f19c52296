"""Aligning per-query rows to query ids: which row of a table (ground truth, predictions) holds each
query id that a scene's queries.parquet asks for."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gi_bench.errors import UsageError


class MissingQueryIds(UsageError):
    """Some wanted query ids have no row; `missing` says how many."""

    def __init__(self, message: str, missing: int) -> None:
        super().__init__(message)
        self.missing = missing


def align_query_ids(source_ids: np.ndarray, wanted: np.ndarray,
                    message: str | Callable[[int], str] | None = None) -> np.ndarray:
    """The rows of `source_ids` (unique, any order) holding each of `wanted`, in `wanted`'s order:
    ``source_ids[rows] == wanted``.

    When some wanted id has no row, raises `MissingQueryIds` (a `UsageError`) with `message`: a string,
    or a function of the number of missing ids that returns one (default: a generic sentence).
    """
    source_ids, wanted = np.asarray(source_ids), np.asarray(wanted)
    order = np.argsort(source_ids, kind="stable")
    ids = source_ids[order]
    pos = np.minimum(np.searchsorted(ids, wanted), max(len(ids) - 1, 0))
    found = ids[pos] == wanted if len(ids) else np.zeros(len(wanted), bool)
    if not found.all():
        missing = int((~found).sum())
        if callable(message):
            text = message(missing)
        else:
            text = message or f"{missing} of {len(wanted)} query ids have no row"
        raise MissingQueryIds(text, missing)
    return order[pos]
