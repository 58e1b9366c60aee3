"""Simulator core: a PyBullet world, procedural objects, the heightmap camera, the Panda
with a suction cup, and the pick-and-place primitive.

Typical use::

    from etn.sim import World, box, render
    world = World()                                   # ground, Panda at home, suction cup
    block = box(world, (0.02, 0.02, 0.02), (0.4, 0.2), color=(1, 0, 0, 1))
    world.settle()
    obs = render(world)                               # color / depth / segmentation (320, 160)
    ok, reason = world.pick_place((0.4, 0.2, 0.0), (0.6, -0.3, 1.57))
"""

from etn.sim import _quiet  # noqa: F401  (first: silences pybullet's import banner)
from etn.sim.camera import HeightmapCamera, render
from etn.sim.effectors import Effector, Suction
from etn.sim.objects import Box, Cylinder, box, cylinder, make_body
from etn.sim.primitives import pick_place
from etn.sim.robot import Panda
from etn.sim.world import World

__all__ = ["World", "HeightmapCamera", "render", "Box", "Cylinder", "make_body", "box", "cylinder",
           "Panda", "Effector", "Suction", "pick_place"]
