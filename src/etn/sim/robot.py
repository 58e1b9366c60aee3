"""The Franka Panda arm: mounting, inverse kinematics and straight-line tool moves.

Mounting
--------
The Panda (``franka_panda/panda.urdf`` from pybullet_data, the only robot asset
available) stands on a procedural pedestal behind the workspace, its base at
``BASE_POSITION`` = (-0.10, 0, 0.05), loaded with ``globalScaling = 1.25``.

Why scaled: the tool must point straight down at tip heights 0..0.35 m (the
travel height is 0.32) everywhere in x 0.25..0.75, y -0.5..0.5. Two places
pull apart: the near edge (0.25, ~0) at mid heights needs the arm folded past
what joint 4 allows (its limit -3.14 rad binds), so the base must sit well
back, and the far corners (0.75, +-0.5) at the travel height then need more
reach than the arm has. A search with a limit-respecting IK (see
``kinematics.py``) over base x, height, scale and tool length found no mounting
that reaches the whole grid for scales up to 1.22; (-0.10, 0, 0.05) at 1.25 (and
(-0.10, 0, 0.07) at 1.27) reach every point of a 5 x 7 x 8-height x 3-wrist-angle
grid. (Ignoring joint limits, as ``calculateInverseKinematics`` does, ~1.1 looks
enough, which is misleading.) The base and pedestal end at x < 0, outside the
camera's view.

Frames and tool
---------------
IK (``kinematics.ArmKinematics``, on a private copy of the arm) targets the hand link (``panda_hand``) whose +z axis is the tool axis. The
tool tip sits ``tool_length`` m along it (set by the effector). "Top-down with
yaw theta" means hand orientation Rz(theta) * Rx(pi): tool axis = world -z and
the hand's x axis at world yaw theta. In the canonical top-down posture the
wrist joint is ``j7 = j1 + pi/4 - theta``, with j1 the base's heading to the
target; :meth:`Panda.wrist_angle` gives that estimate, which callers use to
keep j7 inside its +-2.97 rad limits.

Motion
------
:meth:`Panda.move_tip` interpolates a straight line in tool-tip space, one
waypoint per simulation step at a bounded speed, solves IK for each waypoint and
commands the joints with POSITION_CONTROL. Every move has a step budget, so it
always ends; it reports failure instead of raising.
"""

from __future__ import annotations

import math

import numpy as np

from etn.sim.kinematics import ArmKinematics
from etn.sim.objects import Box, make_body

URDF = "franka_panda/panda.urdf"
#: Base position of the (scaled) Panda on its pedestal, world metres.
BASE_POSITION = (-0.10, 0.0, 0.05)
#: URDF scale factor (see module docstring).
SCALE = 1.25
#: Arm joints (panda_joint1..7) and the IK link (panda_hand).
ARM_JOINTS = tuple(range(7))
HAND_LINK = 8
FINGER_LINKS = (9, 10)
#: Joint torque limits (N m): the URDF's (87, 12) times SCALE**2, since the scaled
#: links keep their masses but get longer levers (gravity and inertial torques grow).
FORCES = tuple(f * SCALE**2 for f in (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0))
#: Home: tool tip over the near middle of the workspace, high above the camera's near plane.
HOME_TIP = (0.35, 0.0, 0.45)
HOME_YAW = math.pi / 4  # j7 = 0 over the base's centre line
#: Default speeds: ~1 m/s transfers; descents are slower (set by callers).
SPEED = 1.0
ACCEL = 10.0  # m/s^2: smooth starts and stops keep the joint torques within limits
YAW_SPEED = 4.0  # rad/s
YAW_ACCEL = 30.0  # rad/s^2
#: A move has arrived when the tip is this close to the target (m) and yaw (rad).
ARRIVE_TOL = 0.002
ARRIVE_YAW_TOL = 0.02
#: IK seeds (j2, j4) for cold starts: from stretched to fully folded, elbow up.
SEEDS = ((0.3, -2.0), (-0.3, -2.9), (0.8, -1.2), (-0.8, -2.9), (0.0, -2.5))


class Panda:
    """A Franka Panda in ``world`` with a top-down tool.

    Attributes:
        body: PyBullet body id of the arm.
        pedestal: body id of the pedestal (not registered as an object).
        tool_length: m from the hand origin to the tool tip along the hand's +z.
        lower, upper: (7,) arm joint limits in rad.
        target_q: (7,) the joint targets last commanded.
        cmd_tip, cmd_yaw: the tool-tip waypoint (m) and hand yaw last commanded.
    """

    def __init__(self, world, tool_length: float = 0.0, kinematics: ArmKinematics | None = None):
        self.world = world
        p = self.p = world.p
        self.tool_length = float(tool_length)
        bx, by, bz = BASE_POSITION
        # The pedestal: a grey box under link0 (which spans x in [-0.30, 0.0]).
        self.pedestal = make_body(
            world, [Box((0.16, 0.14, bz / 2))], (bx - 0.05, by, bz / 2),
            color=(0.6, 0.6, 0.6, 1), fixed=True)
        world._kinds.pop(self.pedestal, None)  # robot infrastructure, not a scene object
        self.body = p.loadURDF(URDF, BASE_POSITION, useFixedBase=True, globalScaling=SCALE)
        # The IK copy lives in its own client; pass one in to reuse it across resets.
        self.kin = kinematics or ArmKinematics(URDF, BASE_POSITION, SCALE, HAND_LINK,
                                               n_arm=len(ARM_JOINTS))
        self.lower, self.upper = self.kin.lower, self.kin.upper
        # The suction cup replaces the fingers: close them and take them out of collisions.
        for link in FINGER_LINKS:
            p.resetJointState(self.body, link, 0.0)
            p.setCollisionFilterGroupMask(self.body, link, 0, 0)
        world.camera_hidden_ids.append(self.body)
        self.target_q = np.zeros(7)
        self.cmd_tip: np.ndarray | None = None
        self.cmd_yaw = 0.0

    # ------------------------------------------------------------ kinematics
    def base_heading(self, xy) -> float:
        """Heading (rad) from the base axis to world (x, y): the canonical j1."""
        return math.atan2(xy[1] - BASE_POSITION[1], xy[0] - BASE_POSITION[0])

    def wrist_angle(self, xy, yaw: float) -> float:
        """Estimated j7 (rad, unwrapped) for a top-down tool at (x, y) with hand yaw ``yaw``."""
        return self.base_heading(xy) + math.pi / 4 - yaw

    def hand_target(self, tip, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """Hand-link position (3,) and rotation (3, 3) putting the tool tip at ``tip``, pointing down."""
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])  # Rz(yaw) @ Rx(pi)
        pos = np.asarray(tip, dtype=np.float64) + np.array([0.0, 0.0, self.tool_length])
        return pos, rot

    def rest_pose(self, tip, yaw: float, seed=SEEDS[0]) -> np.ndarray:
        """A top-down posture facing ``tip``: j1 towards it, (j2, j4) from ``seed``, j6 keeping
        the hand vertical, j7 from the yaw. Used as IK start and null-space rest."""
        j2, j4 = seed
        j1 = self.base_heading(tip)
        j7 = _wrap(self.wrist_angle(tip, yaw))
        return np.clip(np.array([j1, j2, 0.0, j4, 0.0, j2 - j4, j7]), self.lower, self.upper)

    def solve_ik(self, tip, yaw: float) -> np.ndarray | None:
        """Joint angles (7,) within limits putting the tool at ``tip`` (m), pointing down with
        hand yaw ``yaw``, from cold starts; None if there are none (out of reach)."""
        pos, rot = self.hand_target(tip, yaw)
        for seed in SEEDS:
            rest = self.rest_pose(tip, yaw, seed)
            ok, q = self.kin.solve(pos, rot, rest, rest=rest, iterations=200)
            if ok:
                return q
        return None

    def reachable(self, tip, yaw: float) -> bool:
        """True if the tool can be at ``tip`` (m) pointing down with hand yaw ``yaw``."""
        return self.solve_ik(tip, yaw) is not None

    def joints(self) -> np.ndarray:
        """Current arm joint angles (7,), rad."""
        return np.array([s[0] for s in self.p.getJointStates(self.body, ARM_JOINTS)])

    def set_joints(self, q) -> None:
        """Teleport the arm to ``q`` (no dynamics) and hold it there."""
        for j, v in zip(ARM_JOINTS, q):
            self.p.resetJointState(self.body, j, float(v))
        self.command(q)

    def command(self, q, qd=None) -> None:
        """POSITION_CONTROL targets (7,) for the arm joints, with feed-forward velocities ``qd``.

        PyBullet's position motor drives the velocity towards ``qd`` (default 0), so
        without the path's own velocity a moving arm lags centimetres behind.
        """
        self.target_q = np.asarray(q, dtype=np.float64)
        qd = np.zeros(7) if qd is None else np.asarray(qd, dtype=np.float64)
        self.p.setJointMotorControlArray(
            self.body, ARM_JOINTS, self.p.POSITION_CONTROL, targetPositions=self.target_q.tolist(),
            targetVelocities=qd.tolist(), forces=FORCES, positionGains=[0.3] * 7,
            velocityGains=[1.0] * 7)

    def tip_pose(self) -> tuple[np.ndarray, float, float]:
        """Tool tip (xyz (3,) m), hand yaw (rad) and tool tilt from vertical (rad), from the arm's state."""
        state = self.p.getLinkState(self.body, HAND_LINK, computeForwardKinematics=True)
        rot = np.array(self.p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        tip = np.array(state[4]) + rot[:, 2] * self.tool_length
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        tilt = math.acos(float(np.clip(-rot[2, 2], -1.0, 1.0)))
        return tip, yaw, tilt

    def teleport_tip(self, tip, yaw: float) -> bool:
        """Put the tool instantly at (tip, yaw) (used on reset); False if out of reach."""
        q = self.solve_ik(tip, yaw)
        if q is None:
            return False
        self.set_joints(q)
        self.cmd_tip, self.cmd_yaw = np.asarray(tip, dtype=np.float64), float(yaw)
        return True

    def go_home(self) -> bool:
        """Teleport to the home pose (tool over the workspace, arm above the camera's near plane)."""
        return self.teleport_tip(HOME_TIP, HOME_YAW)

    # ---------------------------------------------------------------- motion
    def move_tip(self, target, yaw: float, speed: float = SPEED, yaw_speed: float = YAW_SPEED,
                 accel: float = ACCEL, max_steps: int = 2000, until=None,
                 tol: float = ARRIVE_TOL) -> tuple[bool, str]:
        """Move the tool tip along a straight line to ``target`` (m) with hand yaw ``yaw``.

        The line starts at the last commanded waypoint (or the actual tip if the
        arm is far from it); the yaw turns along it in proportion. One waypoint
        per simulation step, at most ``speed`` m/s and ``yaw_speed`` rad/s; each
        is solved by IK warm-started from the previous one. After the last
        waypoint the arm gets the rest of the budget to arrive within ``tol``.

        Args:
            until: optional ``() -> bool`` checked after every step; the move
                stops early, successfully, when it returns True (e.g. contact).
            max_steps: simulation-step budget of the whole move.
        Returns:
            (ok, reason): ok=True with reason "arrived" or "stopped"; ok=False
            with a reason when the target is unreachable or the budget ran out.
        """
        target = np.asarray(target, dtype=np.float64)
        start, start_yaw, _ = self.tip_pose()
        if self.cmd_tip is not None and np.linalg.norm(start - self.cmd_tip) < 0.01:
            # Continue from the last commanded waypoint, so the arm's small tracking
            # lag does not bend the new line (e.g. a descent after an approach).
            start, start_yaw = self.cmd_tip, self.cmd_yaw
        dyaw = self._yaw_change(start, start_yaw, target, yaw)
        # Path parameter u in [0, 1]: its speed and acceleration limits are the
        # tightest of the linear and the angular ones.
        dist = float(np.linalg.norm(target - start))
        u_speed = min(speed / max(dist, 1e-9), yaw_speed / max(abs(dyaw), 1e-9))
        u_accel = min(accel / max(dist, 1e-9), YAW_ACCEL / max(abs(dyaw), 1e-9))
        profile = trapezoid(u_speed, u_accel, 1.0 / self.world.hz)
        n = len(profile)
        if n > max_steps:
            return False, f"move of {n} steps exceeds the budget of {max_steps}"
        if not self.reachable(target, start_yaw + dyaw):
            return False, f"target {np.round(target, 3).tolist()} yaw {yaw:.2f} is out of reach"
        q = self.target_q
        for i in range(1, max_steps + 1):
            if i <= n:
                s = profile[i - 1]
                self.cmd_tip, self.cmd_yaw = start + s * (target - start), start_yaw + s * dyaw
                pos, rot = self.hand_target(self.cmd_tip, self.cmd_yaw)
                _, q_next = self.kin.solve(pos, rot, q, rest=self.rest_pose(self.cmd_tip, self.cmd_yaw),
                                           iterations=20)
                # Feed-forward velocity of the path; zero at the last waypoint (stop there).
                self.command(q_next, (q_next - q) * self.world.hz if i < n else None)
                q = q_next
            self.world.step()
            if until is not None and until():
                return True, "stopped"
            if i >= n:
                tip, tip_yaw, _ = self.tip_pose()
                if np.linalg.norm(tip - target) < tol and abs(_wrap(tip_yaw - yaw)) < ARRIVE_YAW_TOL:
                    return True, "arrived"
        tip, _, _ = self.tip_pose()
        return False, (f"move to {np.round(target, 3).tolist()} ran out of {max_steps} steps "
                       f"{np.linalg.norm(tip - target) * 1000:.1f} mm away")

    def _yaw_change(self, start, start_yaw: float, target, yaw: float) -> float:
        """Hand-yaw change from (start, start_yaw) to (target, yaw) along which the wrist j7
        turns directly to the angle the target needs (never through its +-pi limits).

        yaw = heading + pi/4 - j7, so the change is the heading change minus the
        j7 change, corrected by the (small) posture-dependent residual so that the
        end yaw is exactly ``yaw`` (mod 2 pi).
        """
        j7_end = _wrap(self.wrist_angle(target, yaw))
        j7_now = self.joints()[6]
        dyaw = (self.base_heading(target) - self.base_heading(start)) - (j7_end - j7_now)
        return dyaw + _wrap(yaw - start_yaw - dyaw)


def trapezoid(speed: float, accel: float, dt: float) -> np.ndarray:
    """Samples (n,) every ``dt`` of a 0 -> 1 motion with a trapezoidal (or triangular) velocity
    profile of peak ``speed`` and acceleration ``accel`` (per second); the last sample is 1."""
    t_acc = speed / accel
    if accel * t_acc**2 > 1.0:  # never reaches full speed: triangle
        t_acc = math.sqrt(1.0 / accel)
        speed = accel * t_acc
    t_total = 2 * t_acc + (1.0 - accel * t_acc**2) / speed
    t = np.minimum(np.arange(1, int(math.ceil(t_total / dt)) + 1) * dt, t_total)
    s = np.where(t < t_acc, 0.5 * accel * t**2,
                 np.where(t > t_total - t_acc, 1.0 - 0.5 * accel * (t_total - t) ** 2,
                          0.5 * accel * t_acc**2 + speed * (t - t_acc)))
    s[-1] = 1.0
    return np.clip(s, 0.0, 1.0)


def _wrap(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (float(a) + math.pi) % (2.0 * math.pi) - math.pi
