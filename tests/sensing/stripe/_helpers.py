"""Helpers of the stripe tests: errors against the rendered truth, real data when present."""

from pathlib import Path

import numpy as np
import pytest

from lasercal.sensing.stripe import StripeDetection


def column_errors(det: StripeDetection, truth_uv: np.ndarray) -> np.ndarray:
    """Each centre minus the nearest true centre of its column (inf where the column has none)."""
    err = np.full(len(det), np.inf)
    for j, (u, v) in enumerate(zip(det.scanline, det.centre, strict=True)):
        cand = truth_uv[np.round(truth_uv[:, 0]) == u, 1]
        if cand.size:
            err[j] = (v - cand)[np.argmin(np.abs(v - cand))]
    return err


def need(path: Path) -> Path:
    """``path``, or skip the test where it is absent (real data beside the checkout)."""
    if not path.exists():
        pytest.skip(f"{path} is absent")
    return path
