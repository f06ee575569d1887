import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests._paths import SHARED


@pytest.fixture
def shared_dir() -> Path:
    """``../shared`` beside the checkout; tests that need it skip where it is absent."""
    if not SHARED.is_dir():
        pytest.skip("../shared is absent (real data and check_outputs.py live there)")
    return SHARED


@pytest.fixture
def python_sigint() -> Iterator[None]:
    """Python's own Ctrl-C handler during a test, whatever the runner was started with (a
    background job starts with SIGINT ignored)."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)
