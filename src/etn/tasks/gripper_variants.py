"""Parallel-jaw gripper variants of five Ravens tasks (the paper's "Ravens-10 tasks modified
for the parallel jaw gripper"): the same scenes, goals and rewards, with the Panda's fingers
(``etn.sim.gripper``) and the grasp primitive (``etn.sim.grasp.grasp_place``).

Each variant is the suction task with :class:`GripperTask` in front. Its oracle keeps the
suction oracle's choice of object and target but grasps deterministically, so that the
object does not move during the pick: at a point and yaw from the object's shape
(:meth:`GripperTask.grasps`: across a block's or box's narrow width at its centre, across an
arm of the L block next to the corner, near the centre of mass), and with the fingers clear
of the neighbours at the pick and, where it matters, of what lies around the target. Pick
theta is the grasp's hand yaw, place theta the pick's plus the object's turn.

Changes to the scenes (the rest is the suction task's):

* align-box-corner-gripper: the box's y side is drawn from 5-8 cm instead of 5-15 cm, so
  that it fits between the fingers (they open to ~9.6 cm at most).
* palletizing-boxes-gripper: the 18 slots are spread out (3.5 cm gaps where the fingers go,
  2 cm along the boxes' long sides), so that the fingers fit between a box and its
  neighbours; the stack still lies inside the pallet's zone (the reward is the same zone
  metric).
"""

from __future__ import annotations

import math

import numpy as np

from etn import geometry
from etn.sim import shapes
from etn.sim.gripper import PAD_OFFSET
from etn.sim.grasp import FLOOR_CLEARANCE, grasp_place, plan_grasp, tool_floor
from etn.tasks.align_box_corner import AlignBoxCorner
from etn.tasks.base import compose, planar_pose, symmetric_yaw_error
from etn.tasks.block_insertion import BlockInsertion
from etn.tasks.palletizing_boxes import PALLET_POSE, PalletizingBoxes, stack_slots
from etn.tasks.place_red_in_green import PlaceRedInGreen
from etn.tasks.stack_block_pyramid import StackBlockPyramid

#: Widest side (m) the oracle grasps across (the fingers open to 2 x 4.9 cm, less margins).
MAX_GRASP_WIDTH = 0.08
#: Closing angles (object frame) and yaws are compared with this tolerance (rad).
_ANGLE_TOL = 1e-3


class GripperTask:
    """Mixin (put it first among the bases) turning a suction task into its gripper variant."""

    effector = "gripper"
    primitive = staticmethod(grasp_place)
    #: The fingers must clear what lies around the target by FLOOR_CLEARANCE. Where this
    #: is False (block-insertion, whose fixture walls stand as high as the block), the
    #: fingers stop over them and the object drops the rest of the way.
    place_clearance = True

    # ------------------------------------------------------------ what to grasp
    def grasps(self, world, body) -> list[tuple[float, float, float, float]]:
        """Grasps of ``body``, best first: (dx, dy, c, half_width) in the body frame, where
        (dx, dy) is the tool axis, c the angle of the closing direction and half_width the
        object's half extent along it (m). Default: a single box part, across its
        narrower side first, at its centre."""
        shape = world.p.getCollisionShapeData(body, -1)[0]
        sx, sy = shape[3][0], shape[3][1]
        out = [(0.0, 0.0, math.pi / 2, sy / 2), (0.0, 0.0, 0.0, sx / 2)]
        if sx < sy:
            out.reverse()
        return [g for g in out if 2 * g[3] <= MAX_GRASP_WIDTH]

    def place_closings(self, target) -> list[float] | None:
        """World closing directions (mod pi) allowed at ``target``, or None for any."""
        return None

    # ------------------------------------------------------------ oracle hooks
    def oracle(self, world, rng):
        """The suction task's oracle, passing over objects that no grasp can reach cleanly
        (a neighbour under the fingers or the palm) while others can; if none can, the
        best grasp of the usual object."""
        self._strict = True
        action = super().oracle(world, rng)
        if action is None and self.goals:
            self._strict = False
            action = super().oracle(world, rng)
        return action

    def _pick_clearances(self, world, body) -> list[float]:
        """Per grasp of ``body``: how far (m) the fingertips can go below their grasp height
        before the open fingers or the palm touch something (negative: they cannot reach it)."""
        obj = planar_pose(world, body)
        out = []
        for dx, dy, c, _ in self.grasps(world, body):
            pick = compose(obj, (dx, dy, c - math.pi / 2))
            plan = plan_grasp(world, pick[:2], pick[2])
            out.append(plan["depth_z"] - plan["floor"] - FLOOR_CLEARANCE)
        return out

    def segmentation(self, world) -> np.ndarray:
        from etn.sim.camera import render

        self._view = render(world)
        return self._view["segmentation"]

    def pick_pixels(self, world, body, mask):
        self._context = (world, int(body), mask)
        if getattr(self, "_strict", False) and mask.any() and max(self._pick_clearances(world, body),
                                                                 default=-1.0) < 0.0:
            return np.zeros((0, 2), dtype=np.int64)  # try another object first
        return super().pick_pixels(world, body, mask)

    def place_action(self, rng, pixels, obj, target, symmetry: float = 2 * math.pi, rotations: bool = True):
        """The grasp (see :meth:`grasps`) and place that land the object at ``obj`` on
        ``target``: among the grasps and the target's equivalent yaws (modulo ``symmetry``;
        any quarter turn when the yaw does not matter), the first (best grasp, least turn)
        whose fingers clear the neighbours at the pick and the target's surroundings at
        the place, else the one with the most clearance. ``pixels`` and ``rng`` are unused."""
        world, body, mask = self._context
        obj = np.asarray(obj, dtype=np.float64)
        if rotations and symmetry > 0:
            first = obj[2] + symmetric_yaw_error(obj[2], target[2], symmetry)
            n = max(1, int(round(2 * math.pi / symmetry)))
            finals = sorted((first + k * symmetry for k in range(n)),
                            key=lambda f: abs(geometry.wrap_angle(f - obj[2])))
        else:
            finals = [obj[2] + k * math.pi / 2 for k in (0, 1, -1, 2)]
        depth = np.where(mask, 0.0, self._view["depth"])  # the scene without the object
        bottom = world.p.getAABB(body)[0][2]
        # The object's visible cells, relative to its pose (for its landing surface).
        cells = np.argwhere(mask)
        cell_xy = np.stack([geometry.BOUNDS[0, 0] + (cells[:, 1] + 0.5) * geometry.PIXEL_SIZE,
                            geometry.BOUNDS[1, 0] + (cells[:, 0] + 0.5) * geometry.PIXEL_SIZE], axis=1)
        local = _to_frame(obj, cell_xy)
        best, best_score = None, -np.inf
        for dx, dy, c, half in self.grasps(world, body):
            pick = compose(obj, (dx, dy, c - math.pi / 2))
            plan = plan_grasp(world, pick[:2], pick[2])
            pick_clear = plan["depth_z"] - plan["floor"] - FLOOR_CLEARANCE
            hang = plan["tip_z"] - bottom
            for final in finals:
                goal = np.array([target[0], target[1], final])
                place = compose(goal, (dx, dy, c - math.pi / 2))
                allowed = self.place_closings(target)
                if allowed is not None and not any(
                        abs(geometry.wrap_angle(2 * (place[2] + math.pi / 2 - a))) < _ANGLE_TOL for a in allowed):
                    continue
                landing = _heights(depth, _from_frame(goal, local)).max(initial=0.0)
                floor = tool_floor(lambda pts: _heights(depth, pts), place[:2], place[2], half - PAD_OFFSET)
                place_clear = landing + hang - floor - FLOOR_CLEARANCE
                score = min(pick_clear, place_clear) if self.place_clearance else pick_clear
                if score >= 0.0:
                    return _action(pick, place)
                if score > best_score:
                    best, best_score = (pick, place), score
        if best is None:
            return super().place_action(rng, pixels, obj, target, symmetry, rotations)
        return _action(*best)


def _action(pick, place) -> dict[str, np.ndarray]:
    pick, place = np.array(pick, dtype=np.float64), np.array(place, dtype=np.float64)
    pick[2], place[2] = geometry.wrap_angle(pick[2]), geometry.wrap_angle(place[2])
    lo, hi = geometry.BOUNDS[:2, 0], geometry.BOUNDS[:2, 1]
    pick[:2], place[:2] = np.clip(pick[:2], lo, hi), np.clip(place[:2], lo, hi)
    return {"pick": pick.astype(np.float32), "place": place.astype(np.float32)}


def _to_frame(pose, xy) -> np.ndarray:
    """World xy points (N, 2) in the frame of planar ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(xy) - np.asarray(pose[:2])
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def _from_frame(pose, xy) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    xy = np.asarray(xy)
    return np.stack([pose[0] + c * xy[:, 0] - s * xy[:, 1], pose[1] + s * xy[:, 0] + c * xy[:, 1]], axis=1)


def _heights(depth: np.ndarray, xy) -> np.ndarray:
    """Heightmap values at world points (N, 2); points off the map read 0 (the table)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    u = np.floor((xy[:, 1] - geometry.BOUNDS[1, 0]) / geometry.PIXEL_SIZE).astype(int)
    v = np.floor((xy[:, 0] - geometry.BOUNDS[0, 0]) / geometry.PIXEL_SIZE).astype(int)
    inside = (u >= 0) & (u < depth.shape[0]) & (v >= 0) & (v < depth.shape[1])
    out = np.zeros(len(xy))
    out[inside] = depth[u[inside], v[inside]]
    return out


# ---------------------------------------------------------------------- the five variants
class BlockInsertionGripper(GripperTask, BlockInsertion):
    name = "block-insertion-gripper"
    place_clearance = False  # the fingers stop over the fixture's walls; the block drops in

    def grasps(self, world, body):
        """Across an arm, next to the corner (near the centre of mass), the fingers clear
        of the other arm: the x arm (closing along y), then the y arm (closing along x)."""
        e, a = shapes.ELL_EXTENT, shapes.ELL_ARM
        cx, cy = shapes._ell_centroid(e, a)
        along = a + 0.0135 + 0.007  # past the other arm by the finger's half width and a margin
        return [(along - cx, a / 2 - cy, math.pi / 2, a / 2), (a / 2 - cx, along - cy, 0.0, a / 2)]


class PlaceRedInGreenGripper(GripperTask, PlaceRedInGreen):
    name = "place-red-in-green-gripper"


class AlignBoxCornerGripper(GripperTask, AlignBoxCorner):
    name = "align-box-corner-gripper"
    SIZE_HIGH = (0.15, 0.08, 0.06)  # the y side fits between the fingers


class StackBlockPyramidGripper(GripperTask, StackBlockPyramid):
    name = "stack-block-pyramid-gripper"

    def place_closings(self, target):
        """Across the stand (along its x axis): the fingers stay out of the neighbouring slots."""
        return [target[2]]


#: Gaps (m) between the boxes of a layer: between their long sides (where the fingers go)
#: and between their ends; the layout is palletizing-boxes', spread out.
PALLET_FINGER_GAP, PALLET_END_GAP = 0.035, 0.02


class PalletizingBoxesGripper(GripperTask, PalletizingBoxes):
    name = "palletizing-boxes-gripper"

    def reset(self, world, rng):
        super().reset(world, rng)
        origin = np.array([*PALLET_POSE[:2], 0.0, PALLET_POSE[2]])
        self.slots = [s + origin for s in stack_slots(PALLET_END_GAP, PALLET_FINGER_GAP)]
        self.goals[0].targets = np.array([(s[0], s[1], s[3]) for s in self.slots])

    def place_closings(self, target):
        """Across the boxes' short sides, where the gaps are wide."""
        return [target[2] + math.pi / 2]
