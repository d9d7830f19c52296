"""Fixtures shared by several test folders; the helpers they share are in tests/helpers/."""

from __future__ import annotations

from pathlib import Path

import pytest

# the helpers assert too (e.g. assert_same_weights): give their failures pytest's detailed messages
pytest.register_assert_rewrite("helpers")


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory) -> Path:
    """The session's real tiny dataset (2 train, 1 val, 1 test scene, references and one 64x48 view each).
    Read-only. GI_BENCH_TEST_TINY_DATASET may name an existing one (e.g. /tmp/tiny) to skip generation."""
    from helpers.datasets import tiny_dataset

    return tiny_dataset(tmp_path_factory)
