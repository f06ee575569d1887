"""A quality-mode renderer of the small test camera, shared by the renderer's tests."""

import pytest
from tests.sim._render_helpers import small_camera

from lasercal.sim.render import Renderer


@pytest.fixture(scope="package")
def small_renderer() -> Renderer:
    """Quality mode, 320 x 240, f = 300 px, k1 = -0.1 (a Renderer keeps no per-view state)."""
    return Renderer(small_camera())
