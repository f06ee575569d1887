"""The rendered views the stripe tests measure against (rendered once for the package)."""

from dataclasses import replace

import pytest

from lasercal.camera import Camera
from lasercal.frames import Mount, T_world_robot
from lasercal.scene import Box, Cylinder, Wall, World
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser


@pytest.fixture(scope="package")
def rendered():
    """The paper's rig (VGA) before three obstacles and a wall: views by speckle contrast."""
    cam = Camera.ideal(640, 480, f=600.0)
    world = World(boxes=(Box((0.8, 0.25), (0.2, 0.3, 0.4)),),
                  cylinders=(Cylinder((0.5, -0.15), 0.08), Cylinder((1.2, 0.3), 0.1)),
                  walls=(Wall((1.8, -3.0), (1.8, 3.0)),))
    T = T_world_robot(0.0, 0.0, 0.0) @ Mount(height_m=0.25).T_robot_cam
    views = {}
    for speckle in (0.0, DEFAULT_RENDER.speckle_contrast):
        r = Renderer(cam, config=replace(DEFAULT_RENDER, speckle_contrast=speckle))
        views[speckle] = r.world_view(paper_laser(), world, T, rng=3)
    return views
