"""Where the tests find the checkout's data and the real data beside it."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CALIB_DATA = REPO / "calib_data"
SHARED = REPO.parent / "shared"
SHARED_DATA = SHARED / "data"
