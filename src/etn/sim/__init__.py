"""Simulator core: PyBullet world, procedural objects, heightmap camera, robot and primitives."""

from etn.sim.camera import HeightmapCamera, render
from etn.sim.objects import Box, Cylinder, box, cylinder, make_body
from etn.sim.world import World

__all__ = ["World", "HeightmapCamera", "render", "Box", "Cylinder", "make_body", "box", "cylinder"]
