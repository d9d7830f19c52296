"""align_query_ids: rows of a table for the wanted query ids, or one clear error naming how many are missing."""

import numpy as np
import pytest

from gi_bench.dataset.align import MissingQueryIds, align_query_ids
from gi_bench.errors import UsageError


def test_rows_hold_the_wanted_ids_in_their_order():
    source = np.array([7, 3, 9, 0, 5], np.uint32)
    wanted = np.array([9, 0, 7, 5], np.uint32)
    rows = align_query_ids(source, wanted)
    np.testing.assert_array_equal(source[rows], wanted)
    np.testing.assert_array_equal(align_query_ids(source, wanted[:0]), np.zeros(0, np.int64))


@pytest.mark.parametrize("source", [np.array([1, 4, 2], np.uint32), np.array([], np.uint32)])
def test_missing_ids_raise_with_the_callers_message_and_count(source):
    wanted = np.array([4, 8, 1, 99], np.uint32)
    expected = 2 if len(source) else 4
    with pytest.raises(MissingQueryIds, match=f"^{expected} missing$") as info:
        align_query_ids(source, wanted, lambda n: f"{n} missing")
    assert isinstance(info.value, UsageError) and info.value.missing == expected
    with pytest.raises(UsageError, match="^scene x: no rows$"):
        align_query_ids(source, wanted, "scene x: no rows")
    with pytest.raises(UsageError, match=f"{expected} of 4 query ids"):
        align_query_ids(source, wanted)
