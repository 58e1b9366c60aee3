"""Inverse kinematics of the arm on a private kinematic copy.

Why not ``calculateInverseKinematics`` alone: its null-space solver treats the
joint limits as soft. Near the workspace's near edge it returns, e.g., j4 = -3.41
rad against a limit of -3.14; clipping that answer leaves the tool centimetres
off, and re-solving from the clipped state does not recover. The simulator then
stops the real joint at its limit. So we solve with damped least squares on
PyBullet's Jacobian, clamping to the limits after every iteration, with a weak
pull towards a rest posture in the null space.

The solver owns a second DIRECT client holding a copy of the arm, so setting
joint angles to evaluate a guess never disturbs the simulated robot.

Frames: world metres; a target is the position (3,) of the IK link's origin and
its rotation matrix (3, 3) (columns = the link's axes in the world).
"""

from __future__ import annotations

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils.bullet_client import BulletClient

#: Convergence thresholds: position (m) and orientation (rad).
POS_TOL = 1e-4
ROT_TOL = 1e-3
#: Damping of the least-squares step, and the gain of the rest-posture pull.
DAMPING = 0.05
REST_GAIN = 0.05


class ArmKinematics:
    """FK/IK for the first ``n_arm`` joints of ``urdf`` fixed at ``base`` with ``scale``.

    Args:
        urdf: URDF path (resolved against pybullet_data).
        base: base position (3,), m; the base is not rotated.
        scale: ``globalScaling`` used for the simulated robot.
        link: index of the IK link.
        n_arm: number of leading revolute joints that IK may move.
    """

    def __init__(self, urdf: str, base, scale: float, link: int, n_arm: int = 7):
        self.p = BulletClient(connection_mode=pybullet.DIRECT)
        self.p.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.body = self.p.loadURDF(urdf, list(base), useFixedBase=True, globalScaling=scale)
        self.link, self.n_arm = link, n_arm
        movable = [j for j in range(self.p.getNumJoints(self.body))
                   if self.p.getJointInfo(self.body, j)[2] != self.p.JOINT_FIXED]
        self.n_dof = len(movable)  # calculateJacobian wants every movable joint
        info = [self.p.getJointInfo(self.body, j) for j in range(n_arm)]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and rotation (3, 3) of the IK link for arm joints ``q`` (n_arm,)."""
        for j, v in enumerate(q):
            self.p.resetJointState(self.body, j, float(v))
        state = self.p.getLinkState(self.body, self.link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(self.p.getMatrixFromQuaternion(state[5])).reshape(3, 3)

    def solve(self, pos, rot, q0, rest=None, iterations: int = 100) -> tuple[bool, np.ndarray]:
        """Joints within limits that put the link at (pos, rot), starting from ``q0``.

        Returns (converged, q); q is the best effort even when not converged.
        """
        pos, rot = np.asarray(pos, dtype=np.float64), np.asarray(rot, dtype=np.float64)
        q = np.clip(np.asarray(q0, dtype=np.float64), self.lower, self.upper)
        zeros = [0.0] * self.n_dof
        for _ in range(iterations):
            cur_pos, cur_rot = self.fk(q)
            e_pos = pos - cur_pos
            # Rotation error as a vector: 0.5 * sum_i (current axis_i x target axis_i).
            e_rot = 0.5 * np.cross(cur_rot.T, rot.T).sum(axis=0)
            if np.linalg.norm(e_pos) < POS_TOL and np.linalg.norm(e_rot) < ROT_TOL:
                return True, q
            full_q = list(q) + [0.0] * (self.n_dof - self.n_arm)
            jac_lin, jac_ang = self.p.calculateJacobian(self.body, self.link, [0, 0, 0],
                                                        full_q, zeros, zeros)
            jac = np.vstack([np.array(jac_lin)[:, :self.n_arm], np.array(jac_ang)[:, :self.n_arm]])
            pinv = jac.T @ np.linalg.inv(jac @ jac.T + DAMPING**2 * np.eye(6))
            dq = pinv @ np.concatenate([e_pos, e_rot])
            if rest is not None:
                # Exact null-space projector (the damped one would leak into the task).
                null = np.eye(self.n_arm) - np.linalg.pinv(jac, rcond=1e-3) @ jac
                dq += null @ (REST_GAIN * (np.asarray(rest) - q))
            q = np.clip(q + dq, self.lower, self.upper)
        cur_pos, cur_rot = self.fk(q)
        e_rot = 0.5 * np.cross(cur_rot.T, rot.T).sum(axis=0)
        return bool(np.linalg.norm(pos - cur_pos) < POS_TOL and np.linalg.norm(e_rot) < ROT_TOL), q

    def close(self) -> None:
        try:
            self.p.disconnect()
        except pybullet.error:
            pass
