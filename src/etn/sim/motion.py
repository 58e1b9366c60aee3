"""Tool paths and their timing: polylines with rounded corners, time-optimal under limits.

A path runs through waypoints in a 4-d space ``(x, y, z, YAW_SCALE * yaw)`` (metres,
with the hand yaw weighted so that a radian counts as ``YAW_SCALE`` metres). Its
corners are rounded by circular arcs (in the plane of the two segments) of radius
at most ``blend``, so the tool can sweep from a lift into a transfer without
stopping; an arc starts and ends at most ``blend`` from its corner (so all of it
lies within ``blend`` of the corner), and never takes more than half of either
adjoining segment.

:func:`time_scale` times a sampled path as fast as the limits allow (a
forward-backward pass over the samples, "TOPP" with velocity and acceleration
bounds): linear speed and acceleration of the tip, yaw rate and acceleration,
centripetal acceleration on the arcs, per-sample caps (e.g. the slow contact
search) and per-joint speed limits (from the joint path's slope dq/ds). The
result is one sample per simulation step, starting and ending at rest.

Everything here is plain numpy and knows nothing of PyBullet.
"""

from __future__ import annotations

import math

import numpy as np

#: Metres per radian of hand yaw in the path metric.
YAW_SCALE = 0.5


class Path:
    """A sampled path through ``points`` (K, 4) with rounded corners.

    Attributes:
        s: (M,) arc length (path metric) of the samples, from 0 to ``length``.
        x: (M, 4) sample points.
        tangent: (M, 4) unit tangents; curvature: (M,) 1/m (0 on straight parts).
        segment: (M,) index of the polyline segment each sample belongs to (an arc
            counts to the segment it leaves).
        corner_s: (K,) path parameter of each waypoint (for an arc, its midpoint).
    """

    def __init__(self, points, blend: float = 0.0, ds: float = 0.001):
        pts = np.asarray(points, dtype=np.float64)
        # Drop repeated waypoints (zero-length segments).
        keep = [0] + [i for i in range(1, len(pts)) if np.linalg.norm(pts[i] - pts[i - 1]) > 1e-9]
        self.kept = np.asarray(keep)
        pts = pts[keep]
        self.points = pts
        n_seg = len(pts) - 1
        if n_seg < 1:
            self.s = np.zeros(1)
            self.x = pts[:1].copy()
            self.tangent = np.zeros((1, 4))
            self.curvature = np.zeros(1)
            self.segment = np.zeros(1, dtype=int)
            self.corner_s = np.zeros(len(keep))
            self.length = 0.0
            return
        seg = pts[1:] - pts[:-1]
        seg_len = np.linalg.norm(seg, axis=1)
        unit = seg / seg_len[:, None]
        # Corner k sits at pts[k] (1..K-2): its arc's tangent distance along each side.
        cut = np.zeros(len(pts))
        radius = np.zeros(len(pts))
        angle = np.zeros(len(pts))
        for k in range(1, n_seg):
            cos_phi = float(np.clip(unit[k - 1] @ unit[k], -1.0, 1.0))
            phi = math.acos(cos_phi)
            if phi < 1e-6 or blend <= 0.0:
                continue
            d = min(blend * math.tan(phi / 2), blend, 0.5 * seg_len[k - 1], 0.5 * seg_len[k])
            if phi > math.pi - 1e-6 or d < 1e-6:
                continue
            cut[k], radius[k], angle[k] = d, d / math.tan(phi / 2), phi
        xs, tans, curv, segs, corner_s = [pts[:1]], [unit[:1]], [np.zeros(1)], [np.zeros(1, dtype=int)], [0.0]
        s_list = [np.zeros(1)]
        s_now = 0.0
        for k in range(n_seg):
            # Straight part of segment k: from pts[k] + cut[k] to pts[k+1] - cut[k+1].
            a = pts[k] + unit[k] * cut[k]
            b = pts[k + 1] - unit[k] * cut[k + 1]
            length = float(np.linalg.norm(b - a))
            m = max(1, int(math.ceil(length / ds)))
            t = np.arange(1, m + 1) / m
            if length > 0:
                xs.append(a + t[:, None] * (b - a))
                tans.append(np.repeat(unit[k][None], m, 0))
                curv.append(np.zeros(m))
                segs.append(np.full(m, k))
                s_list.append(s_now + t * length)
                s_now += length
            if k + 1 < n_seg and cut[k + 1] > 0:
                # Arc around corner k+1, from b to pts[k+1] + unit[k+1] * cut[k+1].
                r, phi = radius[k + 1], angle[k + 1]
                u1, u2 = unit[k], unit[k + 1]
                normal = u2 - (u1 @ u2) * u1
                normal /= np.linalg.norm(normal)
                arc_len = r * phi
                m = max(2, int(math.ceil(arc_len / ds)))
                alpha = np.arange(1, m + 1) / m * phi
                xs.append(b + r * (np.sin(alpha)[:, None] * u1 + (1 - np.cos(alpha))[:, None] * normal))
                tans.append(np.cos(alpha)[:, None] * u1 + np.sin(alpha)[:, None] * normal)
                curv.append(np.full(m, 1.0 / r))
                segs.append(np.full(m, k + 1))
                s_list.append(s_now + alpha * r)
                corner_s.append(s_now + 0.5 * arc_len)
                s_now += arc_len
            elif k + 1 < n_seg:
                corner_s.append(s_now)
        corner_s.append(s_now)
        self.s = np.concatenate(s_list)
        self.x = np.concatenate(xs)
        self.tangent = np.concatenate(tans)
        self.curvature = np.concatenate(curv)
        self.segment = np.concatenate(segs)
        self.length = s_now
        # Corner parameters of all input waypoints (repeats share their neighbour's).
        cs = np.asarray(corner_s)
        self.corner_s = np.empty(len(np.asarray(points)))
        j = 0
        for i in range(len(self.corner_s)):
            if j + 1 < len(keep) and i >= keep[j + 1]:
                j += 1
            self.corner_s[i] = cs[j]

    def at(self, s) -> np.ndarray:
        """Points (N, 4) at path parameters ``s`` (N,), interpolated between samples."""
        s = np.asarray(s, dtype=np.float64)
        return np.stack([np.interp(s, self.s, self.x[:, d]) for d in range(self.x.shape[1])], axis=-1)


def time_scale(path: Path, dt: float, speed: float, accel: float, yaw_speed: float, yaw_accel: float,
               cap=None, joint_rate=None) -> np.ndarray:
    """Path parameters (n,) of a motion along ``path`` sampled every ``dt`` s, at rest at both ends.

    Args:
        speed, accel: limits of the tip's linear speed (m/s) and acceleration (m/s^2),
            also applied to the centripetal acceleration on arcs.
        yaw_speed, yaw_accel: limits of the hand's yaw rate (rad/s, rad/s^2).
        cap: optional (M,) extra path-speed limit per sample (path metric per s).
        joint_rate: optional (M,) largest ratio |dq_j/ds| / (joint j's speed limit) over
            the joints at each sample; the path speed is kept below its inverse.
    Returns:
        (n,) increasing path parameters, the last equal to ``path.length``; empty for
        a path of zero length.
    """
    if path.length <= 0.0:
        return np.zeros(0)
    lin = np.linalg.norm(path.tangent[:, :3], axis=1)
    ang = np.abs(path.tangent[:, 3]) / YAW_SCALE
    tiny = 1e-9
    v_cap = np.minimum(speed / np.maximum(lin, tiny), yaw_speed / np.maximum(ang, tiny))
    with np.errstate(divide="ignore"):
        v_cap = np.minimum(v_cap, np.sqrt(accel / np.maximum(path.curvature, tiny)))
    if cap is not None:
        v_cap = np.minimum(v_cap, cap)
    if joint_rate is not None:
        v_cap = np.minimum(v_cap, 1.0 / np.maximum(joint_rate, tiny))
    a_cap = np.minimum(accel / np.maximum(lin, tiny), yaw_accel / np.maximum(ang, tiny))
    ds = np.diff(path.s)
    m = len(path.s)
    v = v_cap.copy()
    v[0] = 0.0
    v[-1] = 0.0
    # Forward (acceleration) and backward (deceleration) passes; the interval's
    # acceleration limit is the tighter of its two samples'.
    a_int = np.minimum(a_cap[:-1], a_cap[1:])
    two_a_ds = 2.0 * a_int * ds
    for i in range(m - 1):
        lim = math.sqrt(v[i] * v[i] + two_a_ds[i])
        if v[i + 1] > lim:
            v[i + 1] = lim
    for i in range(m - 2, -1, -1):
        lim = math.sqrt(v[i + 1] * v[i + 1] + two_a_ds[i])
        if v[i] > lim:
            v[i] = lim
    # Constant acceleration within each interval: dt = 2 ds / (v0 + v1). An interval at
    # rest at both ends (a path shorter than one sample spacing) is instead crossed by
    # accelerating over its first half and braking over its second: dt = 2 sqrt(ds / a)
    # (2 ds / (v0 + v1) would be unbounded there, and so would the number of samples).
    v_sum = v[:-1] + v[1:]
    at_rest = v_sum <= tiny
    t_int = np.where(at_rest, 2.0 * np.sqrt(ds / np.maximum(a_int, tiny)), 2.0 * ds / np.maximum(v_sum, tiny))
    t = np.concatenate([[0.0], np.cumsum(t_int)])
    n = max(1, int(math.ceil(t[-1] / dt - 1e-9)))
    ts = np.minimum(np.arange(1, n + 1) * dt, t[-1])
    i = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, m - 2)
    tau = ts - t[i]
    acc = (v[i + 1] - v[i]) / np.maximum(t_int[i], tiny)
    s = path.s[i] + v[i] * tau + 0.5 * acc * tau * tau
    if at_rest.any():
        f = np.clip(tau / np.maximum(t_int[i], tiny), 0.0, 1.0)
        ramp = np.where(f < 0.5, 2.0 * f * f, 1.0 - 2.0 * (1.0 - f) ** 2)
        s = np.where(at_rest[i], path.s[i] + ds[i] * ramp, s)
    s = np.minimum(np.maximum.accumulate(np.minimum(s, path.s[i + 1])), path.length)
    s[-1] = path.length
    return s
