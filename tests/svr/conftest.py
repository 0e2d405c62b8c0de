"""The SVR tests' shared sphere set (tests/svr/sphere_set.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.svr.sphere_set import (
    write_sphere_dataset,
)


@pytest.fixture(scope="module")
def sphere_set(tmp_path_factory) -> Path:
    return write_sphere_dataset(tmp_path_factory.mktemp("sphere"), count=60, radius=2.0)
