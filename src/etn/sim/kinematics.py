"""Inverse kinematics of the arm: a numpy model of PyBullet's kinematic chain.

Why not ``calculateInverseKinematics`` alone: its null-space solver treats the
joint limits as soft. Near the workspace's near edge it returns, e.g., j4 = -3.41
rad against a limit of -3.14; clipping that answer leaves the tool centimetres
off, and re-solving from the clipped state does not recover. The simulator then
stops the real joint at its limit. So we solve with damped least squares,
clamping to the limits after every iteration, with a weak pull towards a rest
posture in the null space.

Why numpy: the chain (joint frames and axes) is read once from a private PyBullet
copy of the arm, and forward kinematics and the geometric Jacobian are then
evaluated in numpy, for one posture or for a whole batch at once. A motion's
waypoints (one per simulation step) are solved together in a few vectorised
Newton iterations (:meth:`ArmKinematics.refine`) instead of one PyBullet
round-trip per iteration per step. The model matches PyBullet's own forward
kinematics to float precision (tests/sim/test_kinematics.py).

Frames: world metres; a target is the position (3,) of the IK link's origin and
its rotation matrix (3, 3) (columns = the link's axes in the world). Batched
calls take (N, 3) and (N, 3, 3).
"""

from __future__ import annotations

import numpy as np
import pybullet
import pybullet_data
from etn.sim._quiet import quiet_client

#: Convergence thresholds: position (m) and orientation (rad).
POS_TOL = 1e-4
ROT_TOL = 1e-3
#: Tighter thresholds of :meth:`ArmKinematics.refine` (path waypoints), m and rad.
REFINE_POS_TOL = 1e-6
REFINE_ROT_TOL = 1e-5
#: Damping of the least-squares step, and the gain of the rest-posture pull.
DAMPING = 0.05
REST_GAIN = 0.05


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (faster than np.cross for small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


class ArmKinematics:
    """FK/IK for the first ``n_arm`` joints of ``urdf`` fixed at ``base`` with ``scale``.

    Args:
        urdf: URDF path (resolved against pybullet_data).
        base: base position (3,), m; the base is not rotated.
        scale: ``globalScaling`` used for the simulated robot.
        link: index of the IK link.
        n_arm: number of leading revolute joints that IK may move.

    Attributes:
        lower, upper: (n_arm,) joint limits (rad); max_velocity: (n_arm,) the URDF's
        joint speed limits (rad/s).
    """

    def __init__(self, urdf: str, base, scale: float, link: int, n_arm: int = 7):
        self.p = quiet_client()
        self.p.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.body = self.p.loadURDF(urdf, list(base), useFixedBase=True, globalScaling=scale)
        self.link, self.n_arm = link, n_arm
        p, body = self.p, self.body
        info = [p.getJointInfo(body, j) for j in range(p.getNumJoints(body))]
        self.lower = np.array([i[8] for i in info[:n_arm]])
        self.upper = np.array([i[9] for i in info[:n_arm]])
        self.max_velocity = np.array([i[11] for i in info[:n_arm]])
        # The chain from the base to `link`: PyBullet gives each joint's frame relative
        # to its parent link's centre of mass; the child link's (URDF) frame is the
        # joint frame turned by the joint angle.
        chain = []
        j = link
        while j >= 0:
            chain.append(j)
            j = info[j][16]
        chain.reverse()
        revolute = [j for j in chain if info[j][2] == p.JOINT_REVOLUTE]
        if revolute != list(range(n_arm)) or any(info[j][2] not in (p.JOINT_REVOLUTE, p.JOINT_FIXED)
                                                 for j in chain):
            raise ValueError("expected a serial chain of revolute joints 0..n_arm-1 (and fixed ones)")
        pos, orn = p.getBasePositionAndOrientation(body)  # base centre of mass
        inertial = p.getDynamicsInfo(body, -1)[3:5]
        frame_pos, frame_orn = p.multiplyTransforms(pos, orn, *p.invertTransform(*inertial))
        #: Base URDF frame in the world, then per revolute joint the fixed transform
        #: (rotation (3, 3), offset (3,)) from the previous moving frame, and its axis.
        self._base_rot, self._base_pos = _quat_matrix(frame_orn), np.array(frame_pos)
        self._offsets: list[tuple[np.ndarray, np.ndarray]] = []
        self._axes: list[np.ndarray] = []
        acc_pos, acc_orn = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
        for j in chain:
            parent = info[j][16]
            com = p.getDynamicsInfo(body, parent)[3:5]
            # parent link frame -> parent COM -> joint frame. PyBullet reports the joint
            # frame's orientation inverted (the URDF's rpy -pi/2 comes back as +pi/2).
            joint_orn = p.invertTransform((0.0, 0.0, 0.0), info[j][15])[1]
            step_pos, step_orn = p.multiplyTransforms(com[0], com[1], info[j][14], joint_orn)
            acc_pos, acc_orn = p.multiplyTransforms(acc_pos, acc_orn, step_pos, step_orn)
            if info[j][2] == p.JOINT_REVOLUTE:
                self._offsets.append((_quat_matrix(acc_orn), np.array(acc_pos)))
                axis = np.array(info[j][13], dtype=np.float64)
                self._axes.append(axis / np.linalg.norm(axis))
                acc_pos, acc_orn = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
        self._tail = (_quat_matrix(acc_orn), np.array(acc_pos))  # last joint -> IK link
        # Rodrigues terms per axis: R(a, q) = I + sin q K + (1 - cos q) K^2.
        self._k = []
        for a in self._axes:
            k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            self._k.append((k, k @ k))
        self._z_axis = [bool(np.allclose(a, (0.0, 0.0, 1.0))) for a in self._axes]
        self.n_dof = sum(1 for i in info if i[2] != p.JOINT_FIXED)
        self._cid, self._arm = p._client, list(range(n_arm))
        self._pad, self._zeros = [0.0] * (self.n_dof - n_arm), [0.0] * self.n_dof

    # ----------------------------------------------------------------- model
    def fk_batch(self, q: np.ndarray, jacobian: bool = False):
        """IK-link pose for postures ``q`` (N, n_arm): position (N, 3), rotation (N, 3, 3),
        and with ``jacobian`` also the geometric Jacobian (N, 6, n_arm) (linear rows first)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, self.n_arm)
        n = q.shape[0]
        rot = np.broadcast_to(self._base_rot, (n, 3, 3))
        pos = np.broadcast_to(self._base_pos, (n, 3))
        sin, cos = np.sin(q), np.cos(q)
        origins = np.empty((n, self.n_arm, 3))
        axes = np.empty((n, self.n_arm, 3))
        for i, ((off_rot, off_pos), axis, (k, k2)) in enumerate(zip(self._offsets, self._axes, self._k)):
            pos = pos + rot @ off_pos
            rot = rot @ off_rot
            origins[:, i] = pos
            s, c = sin[:, i, None], cos[:, i, None]
            if self._z_axis[i]:
                # Turning about the local z axis mixes the first two columns only.
                x_col, y_col = rot[:, :, 0], rot[:, :, 1]
                new = np.empty((n, 3, 3))
                new[:, :, 0] = c * x_col + s * y_col
                new[:, :, 1] = c * y_col - s * x_col
                new[:, :, 2] = rot[:, :, 2]
                axes[:, i] = rot[:, :, 2]
                rot = new
            else:
                axes[:, i] = rot @ axis
                rot = rot @ (np.eye(3) + s[..., None] * k + (1.0 - c[..., None]) * k2)
        pos = pos + rot @ self._tail[1]
        rot = rot @ self._tail[0]
        if not jacobian:
            return pos, rot
        jac = np.empty((n, 6, self.n_arm))
        jac[:, :3, :] = _cross(axes, pos[:, None, :] - origins).transpose(0, 2, 1)
        jac[:, 3:, :] = axes.transpose(0, 2, 1)
        return pos, rot, jac

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and rotation (3, 3) of the IK link for arm joints ``q`` (n_arm,)."""
        pos, rot = self.fk_batch(np.asarray(q, dtype=np.float64)[None])
        return pos[0], rot[0]

    def fk_bullet(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The same pose computed by PyBullet on the private copy (for checks)."""
        for j, v in enumerate(q):
            self.p.resetJointState(self.body, j, float(v))
        state = self.p.getLinkState(self.body, self.link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(self.p.getMatrixFromQuaternion(state[5])).reshape(3, 3)

    @staticmethod
    def _errors(pos, rot, cur_pos, cur_rot) -> np.ndarray:
        """(N, 6) task-space errors: position, and 0.5 * sum_i (current axis_i x target axis_i)."""
        e_rot = 0.5 * _cross(cur_rot.transpose(0, 2, 1), rot.transpose(0, 2, 1)).sum(axis=1)
        return np.concatenate([pos - cur_pos, e_rot], axis=1)

    # ------------------------------------------------------------------- IK
    def _fk_jac(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose and Jacobian (6, n_arm) of one posture, by PyBullet on the private copy
        (cheaper than numpy for a single posture; the two agree to float precision)."""
        cid, body, qs = self._cid, self.body, q.tolist()
        pybullet.resetJointStatesMultiDof(body, self._arm, [[v] for v in qs], physicsClientId=cid)
        state = pybullet.getLinkState(body, self.link, computeForwardKinematics=True, physicsClientId=cid)
        jac_lin, jac_ang = pybullet.calculateJacobian(body, self.link, [0.0, 0.0, 0.0], qs + self._pad,
                                                      self._zeros, self._zeros, physicsClientId=cid)
        jac = np.empty((6, self.n_arm))
        jac[:3] = np.asarray(jac_lin)[:, :self.n_arm]
        jac[3:] = np.asarray(jac_ang)[:, :self.n_arm]
        return np.asarray(state[4]), _quat_matrix(state[5]), jac

    def solve(self, pos, rot, q0, rest=None, iterations: int = 100) -> tuple[bool, np.ndarray]:
        """Joints within limits that put the link at (pos, rot), starting from ``q0``.

        Returns (converged, q); q is the best effort even when not converged.
        """
        pos = np.asarray(pos, dtype=np.float64)
        rot_t = np.asarray(rot, dtype=np.float64).T
        q = np.clip(np.asarray(q0, dtype=np.float64), self.lower, self.upper)
        rest = None if rest is None else np.asarray(rest, dtype=np.float64)
        damp = DAMPING**2 * np.eye(6)
        eye = np.eye(self.n_arm)
        err = np.empty(6)
        for i in range(iterations + 1):
            cur_pos, cur_rot, jac = self._fk_jac(q)
            err[:3] = pos - cur_pos
            # Rotation error as a vector: 0.5 * sum_i (current axis_i x target axis_i).
            err[3:] = 0.5 * _cross(cur_rot.T, rot_t).sum(axis=0)
            if err[:3] @ err[:3] < POS_TOL**2 and err[3:] @ err[3:] < ROT_TOL**2:
                return True, q
            if i == iterations:
                break
            dq = jac.T @ np.linalg.solve(jac @ jac.T + damp, err)
            if rest is not None:
                # Exact null-space projector (the damped one would leak into the task).
                null = eye - np.linalg.pinv(jac, rcond=1e-3) @ jac
                dq += null @ (REST_GAIN * (rest - q))
            q = np.clip(q + dq, self.lower, self.upper)
        return False, q

    def refine(self, pos, rot, q0, iterations: int = 8, pos_tol: float = REFINE_POS_TOL,
               rot_tol: float = REFINE_ROT_TOL) -> tuple[np.ndarray, np.ndarray]:
        """Batched damped Newton from good starting postures ``q0`` (N, n_arm) to the
        targets (N, 3) / (N, 3, 3), within the joint limits (no rest pull: the start
        already sets the posture, and a minimal-norm correction keeps it).

        Returns (q (N, n_arm), converged (N,) bool).
        """
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
        rot = np.asarray(rot, dtype=np.float64).reshape(-1, 3, 3)
        q = np.clip(np.asarray(q0, dtype=np.float64).reshape(-1, self.n_arm), self.lower, self.upper)
        # Light damping: the starts are close, so steps are small and well conditioned.
        damp = (0.1 * DAMPING) ** 2 * np.eye(6)
        active = np.arange(len(q))
        for _ in range(iterations + 1):
            cur_pos, cur_rot, jac = self.fk_batch(q[active], jacobian=True)
            err = self._errors(pos[active], rot[active], cur_pos, cur_rot)
            ok = ((err[:, :3] ** 2).sum(1) < pos_tol**2) & ((err[:, 3:] ** 2).sum(1) < rot_tol**2)
            active = active[~ok]
            if len(active) == 0 or _ == iterations:
                break
            jac, err = jac[~ok], err[~ok]
            jjt = jac @ jac.transpose(0, 2, 1) + damp
            dq = (jac.transpose(0, 2, 1) @ np.linalg.solve(jjt, err[..., None]))[..., 0]
            q[active] = np.clip(q[active] + dq, self.lower, self.upper)
        converged = np.ones(len(q), dtype=bool)
        converged[active] = False
        return q, converged

    def close(self) -> None:
        try:
            self.p.disconnect()
        except pybullet.error:
            pass
