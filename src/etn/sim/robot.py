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
IK (``kinematics.ArmKinematics``: damped least squares within the joint limits, on a
private copy of the arm and a numpy model of its chain) targets the hand link
(``panda_hand``) whose +z axis is the tool axis. The tool tip sits ``tool_length`` m along it (set by the effector). "Top-down with
yaw theta" means hand orientation Rz(theta) * Rx(pi): tool axis = world -z and
the hand's x axis at world yaw theta. In the canonical top-down posture the
wrist joint is ``j7 = j1 + pi/4 - theta``, with j1 the base's heading to the
target; :meth:`Panda.wrist_angle` gives that estimate, which callers use to
keep j7 inside its +-2.97 rad limits.

Motion
------
:meth:`Panda.move_path` moves the tool tip through waypoints (tip position and
hand yaw) along straight lines whose corners are rounded (``blend``), timed as
fast as the limits allow (``etn.sim.motion``): tip speed and acceleration
(``SPEED``, ``ACCEL``), yaw rate and acceleration (``YAW_SPEED``, ``YAW_ACCEL``),
optional slower segments (the contact search) and every joint's speed limit from
the URDF (times ``JOINT_SPEED_FRACTION``). The tip's limits are below those of a
real Panda's Cartesian controller (1.7 m/s, 13 m/s^2); the yaw's are loose, as
the wrist joint's speed limit (2.61 rad/s) is what bounds a turn. Outside
contacts the joint torques stay within ``FORCES`` (tests/sim/test_motion.py). Before
moving, the joint path is solved at once: IK at the waypoints (warm-started
from the current posture), then every simulation step's waypoint by a batched
Newton refinement of the joint-space interpolation (``kinematics.refine``), so
the straight lines are exact to 1 um. The arm is commanded with
POSITION_CONTROL targets and feed-forward joint velocities matched to PyBullet's
motor law (``FEED_FORWARD``), one waypoint per simulation step, which it follows
to ~0.05 mm. :meth:`Panda.move_tip` is a one-waypoint path.
Every move has a step budget, so it always ends; it reports failure instead of
raising.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet

from etn.geometry import wrap_angle as _wrap
from etn.sim.kinematics import ArmKinematics
from etn.sim.motion import YAW_SCALE, Path, time_scale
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
#: Home: tool tip over the middle of the workspace at the travel height (0.32 m), the
#: whole robot above the camera's near plane (0.28 m), where every primitive ends too.
HOME_TIP = (0.5, 0.0, 0.32)
HOME_YAW = math.pi / 4  # j7 = 0 over the base's centre line
#: Motion limits of the tool (see "Motion" above): tip speed (m/s) and acceleration
#: (m/s^2), below a real Panda's Cartesian limits (1.7 m/s, 13 m/s^2); hand yaw rate
#: (rad/s) and acceleration (rad/s^2), which in practice the wrist's speed limit binds
#: first; joint speeds stay below this share of the URDF's limits.
SPEED = 1.5
ACCEL = 12.0
YAW_SPEED = 4.0
YAW_ACCEL = 30.0
JOINT_SPEED_FRACTION = 0.95
#: Path-metric spacing (m) of the IK knots that give the joint path's slope.
KNOT_SPACING = 0.01
#: Largest joint change (rad) between neighbouring knots of a continuous joint path.
MAX_KNOT_JUMP = 0.3
#: A move has arrived when the tip is this close to the target (m) and yaw (rad).
ARRIVE_TOL = 0.002
ARRIVE_YAW_TOL = 0.02
_ZEROS = [0.0] * 7
#: Gains of PyBullet's position motor. Per step it sets the joint velocity to
#: ``POSITION_GAIN * (target - q) / dt + target_velocity`` (velocity gain 1), so a path is
#: followed exactly when the target velocity is ``(1 - POSITION_GAIN)`` times the path's
#: own: the rest comes from the position term. (The full path velocity makes the arm lead
#: its waypoints by about a step, ~3 mm at 1.5 m/s, and overshoot where a move ends.)
POSITION_GAIN = 0.3
FEED_FORWARD = 1.0 - POSITION_GAIN
_POSITION_GAINS = [POSITION_GAIN] * 7
_VELOCITY_GAINS = [1.0] * 7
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
        self._cid = p._client  # direct pybullet calls skip the client wrapper's overhead
        self.tool_length = float(tool_length)
        bx, by, bz = BASE_POSITION
        # The pedestal: a grey box under link0 (which spans x in [-0.30, 0.0]).
        self.pedestal = make_body(
            world, [Box((0.16, 0.14, bz / 2))], (bx - 0.05, by, bz / 2),
            color=(0.6, 0.6, 0.6, 1), fixed=True)
        world.forget_body(self.pedestal)  # robot infrastructure, not a scene object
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
        self._home_q: np.ndarray | None = None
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

    def solve_ik(self, tip, yaw: float, near=None) -> np.ndarray | None:
        """Joint angles (7,) within limits putting the tool at ``tip`` (m), pointing down with
        hand yaw ``yaw``, from cold starts; None if there are none (out of reach).

        Without ``near`` the first cold start that converges wins; with a posture ``near``
        (7,), all are tried and the solution closest to it is returned."""
        pos, rot = self.hand_target(tip, yaw)
        best = None
        for seed in SEEDS:
            rest = self.rest_pose(tip, yaw, seed)
            ok, q = self.kin.solve(pos, rot, rest, rest=rest, iterations=200)
            if ok:
                if near is None:
                    return q
                if best is None or np.abs(q - near).sum() < np.abs(best - near).sum():
                    best = q
        return best

    def reachable(self, tip, yaw: float) -> bool:
        """True if the tool can be at ``tip`` (m) pointing down with hand yaw ``yaw``."""
        return self.solve_ik(tip, yaw) is not None

    def joints(self) -> np.ndarray:
        """Current arm joint angles (7,), rad."""
        states = pybullet.getJointStates(self.body, ARM_JOINTS, physicsClientId=self._cid)
        return np.array([st[0] for st in states])

    def set_joints(self, q) -> None:
        """Teleport the arm to ``q`` (no dynamics, zero velocity) and hold it there."""
        pybullet.resetJointStatesMultiDof(self.body, ARM_JOINTS, [[float(v)] for v in q],
                                          targetVelocities=[[0.0]] * len(ARM_JOINTS),
                                          physicsClientId=self._cid)
        self.command(q)

    def command(self, q, qd=None) -> None:
        """POSITION_CONTROL targets (7,) for the arm joints, with feed-forward velocities ``qd``.

        PyBullet's position motor drives the velocity towards ``qd`` (default 0) plus the
        position term (see ``FEED_FORWARD``), so without a feed-forward a moving arm lags
        centimetres behind.
        """
        self.target_q = np.asarray(q, dtype=np.float64)
        self._command(self.target_q.tolist(), _ZEROS if qd is None else np.asarray(qd, dtype=np.float64).tolist())

    def _command(self, q: list, qd: list) -> None:
        pybullet.setJointMotorControlArray(
            self.body, ARM_JOINTS, pybullet.POSITION_CONTROL, targetPositions=q, targetVelocities=qd,
            forces=FORCES, positionGains=_POSITION_GAINS, velocityGains=_VELOCITY_GAINS,
            physicsClientId=self._cid)

    def tip_pose(self) -> tuple[np.ndarray, float, float]:
        """Tool tip (xyz (3,) m), hand yaw (rad) and tool tilt from vertical (rad), from the arm's state."""
        state = pybullet.getLinkState(self.body, HAND_LINK, computeForwardKinematics=True,
                                      physicsClientId=self._cid)
        rot = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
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
        """Teleport to the home pose (tool over the workspace, arm above the camera's near plane).

        The home posture is solved once and then reused (every reset starts identically)."""
        if self._home_q is None:
            if not self.teleport_tip(HOME_TIP, HOME_YAW):
                return False
            self._home_q = self.target_q.copy()
            return True
        self.set_joints(self._home_q)
        self.cmd_tip, self.cmd_yaw = np.asarray(HOME_TIP, dtype=np.float64), float(HOME_YAW)
        return True

    # ---------------------------------------------------------------- motion
    def move_tip(self, target, yaw: float, speed: float = SPEED, yaw_speed: float = YAW_SPEED,
                 accel: float = ACCEL, max_steps: int = 2000, until=None,
                 tol: float = ARRIVE_TOL) -> tuple[bool, str]:
        """Move the tool tip along a straight line to ``target`` (m) with hand yaw ``yaw``.

        A one-waypoint :meth:`move_path`; the yaw turns along the line in proportion.
        """
        return self.move_path([target], [yaw], speed=speed, yaw_speed=yaw_speed, accel=accel,
                              max_steps=max_steps, until=until, tol=tol)

    def move_path(self, targets, yaws, speed: float = SPEED, accel: float = ACCEL,
                  yaw_speed: float = YAW_SPEED, yaw_accel: float = YAW_ACCEL, blend: float = 0.0,
                  segment_speeds=None, max_steps: int = 2000, until=None, until_after: int = 0,
                  tol: float = ARRIVE_TOL) -> tuple[bool, str]:
        """Move the tool tip through ``targets`` (K, 3) (m) with hand yaws ``yaws`` (K,) (rad).

        The path starts at the last commanded waypoint (or the actual tip if the
        arm is far from it) and runs straight between the waypoints, its corners
        rounded by arcs of radius up to ``blend`` (m); the yaw turns along each
        segment in proportion, the wrist (j7) directly to the angle each waypoint
        needs (never through its +-pi limits). It is timed by
        :func:`etn.sim.motion.time_scale`: at most ``speed`` (m/s), ``accel``
        (m/s^2), ``yaw_speed`` (rad/s), ``yaw_accel`` (rad/s^2), the joints' speed
        limits, and ``segment_speeds[k]`` (m/s, or None) on the segment that ends at
        ``targets[k]``, from rest to rest. After the last waypoint the arm gets the
        rest of the budget to arrive within ``tol``.

        Args:
            until: optional ``() -> bool`` checked after every step; the move
                stops early, successfully, when it returns True (e.g. contact).
            until_after: ``until`` is only checked once the path has passed waypoint
                ``until_after`` (0: the start; k: ``targets[k-1]``, an arc's midpoint).
            max_steps: simulation-step budget of the whole move.
        Returns:
            (ok, reason): ok=True with reason "arrived" or "stopped"; ok=False
            with a reason when a waypoint is unreachable or the budget ran out.
        """
        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
        yaws = [float(y) for y in np.ravel(yaws)]
        start, start_yaw, q_start = self.path_start()
        psi, j7_plan = self._plan_wrist(start, start_yaw, q_start, targets, yaws)
        points = np.vstack([start, targets])
        path = Path(np.c_[points, YAW_SCALE * np.asarray(psi)], blend=blend)
        dt = 1.0 / self.world.hz
        cap = None
        if segment_speeds is not None:
            seg_cap = np.array([np.inf if v is None else float(v) for v in segment_speeds])
            cap = seg_cap[path.kept[1:] - 1][path.segment] if len(path.kept) > 1 else None
            if cap is not None:
                cap = cap / np.maximum(np.linalg.norm(path.tangent[:, :3], axis=1), 1e-9)
                cap[:-1] = np.minimum(cap[:-1], cap[1:])  # a boundary sample obeys both sides
        # A lower bound on the duration first: a move far over budget fails before any IK.
        seg = np.diff(path.points, axis=0)
        t_min = max(np.linalg.norm(seg[:, :3], axis=1).sum() / speed,
                    np.abs(seg[:, 3]).sum() / YAW_SCALE / yaw_speed)
        n_min = int(t_min * self.world.hz)
        if n_min > max_steps:
            return False, f"move of {n_min} steps exceeds the budget of {max_steps}"
        # Joint path: IK at the waypoints, then at knots along the path.
        # Each waypoint is solved from the previous one with the wrist already turned as
        # planned: the rotation error then stays small, so the solver cannot turn the
        # wrist the short way round into its limit when the plan turns it the long way.
        q_way = [np.asarray(q_start, dtype=np.float64)]
        for k, (tgt, y) in enumerate(zip(targets, psi[1:])):
            pos, rot = self.hand_target(tgt, y)
            rest = self.rest_pose(tgt, y)
            prev = start if k == 0 else targets[k - 1]
            seed = q_way[-1].copy()
            seed[0] += self.base_heading(tgt) - self.base_heading(prev)  # face the target
            seed[6] += j7_plan[k + 1] - j7_plan[k]
            ok, q = self.kin.solve(pos, rot, seed, rest=rest, iterations=200)
            if not ok:
                q = self.solve_ik(tgt, y, near=seed)
                if q is None:
                    return False, f"target {np.round(tgt, 3).tolist()} yaw {_wrap(y):.2f} is out of reach"
            q_way.append(q)
        q_way = np.asarray(q_way)
        if path.length > 0:
            n_knots = max(2, int(math.ceil(path.length / KNOT_SPACING)) + 1)
            s_knots = np.unique(np.concatenate([np.linspace(0.0, path.length, n_knots), path.corner_s]))
            q_knots = self._solve_along(path, s_knots, path.corner_s, q_way)
            if q_knots is None:
                return False, (f"no continuous joint path to {np.round(targets[-1], 3).tolist()} "
                               f"yaw {yaws[-1]:.2f}")
            # Joint-speed caps from the joint path's slope between knots.
            slope = np.abs(np.diff(q_knots, axis=0)) / np.maximum(np.diff(s_knots), 1e-12)[:, None]
            rate = (slope / (JOINT_SPEED_FRACTION * self.kin.max_velocity)).max(axis=1)
            k = np.clip(np.searchsorted(s_knots, path.s, side="right") - 1, 0, len(rate) - 1)
            joint_rate = rate[k]
            joint_rate[1:] = np.maximum(joint_rate[1:], rate[np.clip(k[1:] - 1, 0, len(rate) - 1)])
            s_steps = time_scale(path, dt, speed, accel, yaw_speed, yaw_accel, cap=cap,
                                 joint_rate=joint_rate)
        else:
            s_steps = np.zeros(0)
        n = len(s_steps)
        if n > max_steps:
            return False, f"move of {n} steps exceeds the budget of {max_steps}"
        if n:
            x = path.at(s_steps)
            q_steps = self._solve_along(path, s_steps, s_knots, q_knots, targets=x, check=False)
            if q_steps is None:
                return False, f"no joint path to {np.round(targets[-1], 3).tolist()}"
        # Execute: one waypoint per simulation step, with the path's joint velocity.
        cid, world, hz = self._cid, self.world, self.world.hz
        q_prev = np.asarray(self.target_q, dtype=np.float64)
        qd_steps = np.diff(np.vstack([q_prev, q_steps]), axis=0) * (hz * FEED_FORWARD) if n else None
        q_list = q_steps.tolist() if n else []
        qd_list = qd_steps.tolist() if n else []
        first_check = int(np.searchsorted(s_steps, path.corner_s[until_after] - 1e-9)) if n else 0
        for i in range(n):
            self._command(q_list[i], qd_list[i])
            pybullet.stepSimulation(physicsClientId=cid)
            world.steps += 1
            if until is not None and i >= first_check and until():
                self.target_q = q_steps[i]
                self.cmd_tip, self.cmd_yaw = x[i, :3].copy(), float(x[i, 3] / YAW_SCALE)
                return True, "stopped"
        self.cmd_tip, self.cmd_yaw = targets[-1].copy(), float(psi[-1])
        self.command(q_steps[-1] if n else q_way[-1])
        target, yaw = targets[-1], yaws[-1]
        for i in range(max_steps - n + 1):
            if i > 0:
                pybullet.stepSimulation(physicsClientId=cid)
                world.steps += 1
                if until is not None and until():
                    return True, "stopped"
            tip, tip_yaw, _ = self.tip_pose()
            if np.linalg.norm(tip - target) < tol and abs(_wrap(tip_yaw - yaw)) < ARRIVE_YAW_TOL:
                return True, "arrived"
        tip, _, _ = self.tip_pose()
        return False, (f"move to {np.round(target, 3).tolist()} ran out of {max_steps} steps "
                       f"{np.linalg.norm(tip - target) * 1000:.1f} mm away")

    def path_start(self) -> tuple[np.ndarray, float, np.ndarray]:
        """Where the next move starts: the last commanded waypoint (tip (3,), yaw, joint targets
        (7,)) if the arm is within 1 cm of it, else the arm's actual tip, yaw and joints.

        Continuing from the commanded waypoint keeps the arm's small tracking lag from
        bending the new line (e.g. a retreat after a descent)."""
        tip, yaw, _ = self.tip_pose()
        if self.cmd_tip is not None and np.linalg.norm(tip - self.cmd_tip) < 0.01:
            return self.cmd_tip, self.cmd_yaw, self.target_q
        return tip, yaw, self.joints()

    def plan_yaws(self, start, start_yaw: float, q_start, targets, yaws) -> list[float]:
        """Unwrapped hand yaws [start_yaw, ...] of a path through ``targets`` with yaws ``yaws``:
        each step turns the wrist (j7) directly to the angle the next waypoint needs (never
        through its +-pi limits), correcting by the posture-dependent residual so that each
        yaw is exactly the one asked for (mod 2 pi). yaw = heading + pi/4 - j7."""
        return self._plan_wrist(start, start_yaw, q_start, targets, yaws)[0]

    def _plan_wrist(self, start, start_yaw: float, q_start, targets, yaws):
        """:meth:`plan_yaws` and the planned wrist angles [j7 at the start, at each waypoint]."""
        psi, j7, prev = [float(start_yaw)], [float(q_start[6])], np.asarray(start, dtype=np.float64)
        for tgt, yaw in zip(np.asarray(targets, dtype=np.float64).reshape(-1, 3), yaws):
            j7_end = _wrap(self.wrist_angle(tgt, yaw))
            d = (self.base_heading(tgt) - self.base_heading(prev)) - (j7_end - j7[-1])
            psi.append(psi[-1] + d + _wrap(yaw - psi[-1] - d))
            j7.append(j7_end)
            prev = tgt
        return psi, j7

    def _solve_along(self, path: Path, s, s_ref, q_ref, targets=None, check: bool = True):
        """Joint postures (N, 7) at path parameters ``s`` (N,): the joint-space interpolation of
        the postures ``q_ref`` known at ``s_ref``, refined onto the path in one batch. Points
        the batch misses are solved one by one from their neighbour. None if some point
        is unreachable or (with ``check``) the joint path jumps (another IK branch)."""
        s = np.asarray(s, dtype=np.float64)
        x = path.at(s) if targets is None else targets
        q0 = np.stack([np.interp(s, s_ref, q_ref[:, j]) for j in range(q_ref.shape[1])], axis=1)
        pos, rot = self.hand_targets(x[:, :3], x[:, 3] / YAW_SCALE)
        q, ok = self.kin.refine(pos, rot, q0)
        for i in np.flatnonzero(~ok):
            seed = q[i - 1] if i > 0 else q0[i]
            good, q[i] = self.kin.solve(pos[i], rot[i], seed, iterations=100)
            if not good:
                return None
        if check and len(q) > 1 and np.abs(np.diff(q, axis=0)).max() > MAX_KNOT_JUMP:
            return None
        return q

    def hand_targets(self, tips, yaws) -> tuple[np.ndarray, np.ndarray]:
        """Batched :meth:`hand_target`: positions (N, 3) and rotations (N, 3, 3)."""
        tips = np.asarray(tips, dtype=np.float64).reshape(-1, 3)
        c, s = np.cos(yaws), np.sin(yaws)
        rot = np.zeros((len(tips), 3, 3))
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, s, s, -c
        rot[:, 2, 2] = -1.0
        pos = tips.copy()
        pos[:, 2] += self.tool_length
        return pos, rot

