"""gi_bench.values: the plain-value checks configs and JSON readers share."""

import numpy as np

from gi_bench.values import is_int, is_integer, is_real, nested_get


def test_is_int_takes_python_integers_only():
    assert is_int(0) and is_int(-3) and is_int(2**70)
    for value in (True, False, 1.0, "1", None, np.int64(1), np.bool_(True)):
        assert not is_int(value), value


def test_is_integer_and_is_real_take_numpy_scalars_but_no_booleans():
    for value in (1, np.int64(3), np.uint32(2), np.int8(-1)):
        assert is_integer(value) and is_real(value), value
    for value in (1.5, np.float32(2.0), np.float64(-0.5)):
        assert is_real(value) and not is_integer(value), value
    for value in (True, np.bool_(False), "1", None, [1], complex(1, 0)):
        assert not is_integer(value) and not is_real(value), value


def test_nested_get_walks_dicts_and_stops_at_anything_else():
    doc = {"a": {"b": {"c": 3}}, "l": [1]}
    assert nested_get(doc, "a", "b", "c") == 3
    assert nested_get(doc, "a", "x", "c") is None
    assert nested_get(doc, "l", "0") is None
    assert nested_get(None, "a") is None
    assert nested_get(doc) is doc
