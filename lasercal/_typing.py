"""Type aliases shared by the package's signatures."""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["FloatLike"]

# a float in, a float out; an array in, an array out
FloatLike = TypeVar("FloatLike", float, NDArray[np.float64])
