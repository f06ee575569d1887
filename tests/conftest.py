from pathlib import Path

import pytest

from tests._paths import SHARED


@pytest.fixture
def shared_dir() -> Path:
    """``../shared`` beside the checkout; tests that need it skip where it is absent."""
    if not SHARED.is_dir():
        pytest.skip("../shared is absent (real data and check_outputs.py live there)")
    return SHARED
