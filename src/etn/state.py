"""The ground-truth state vector: the task's objects as poses and sizes instead of images.

The GT-State baselines (``gt-state-mlp``, ``gt-state-mlp-2step``; Zeng et al. 2020, Table 1
of the paper) see the simulator's object poses instead of heightmaps. Nothing here imports
PyBullet or torch, so a real robot (with its own pose estimator) can build the same array.

Layout
------
A state is a float32 array of shape (S, 8), one row per *slot*::

    x, y, cos(yaw), sin(yaw), sx, sy, sz, present

* x, y: the body's reported (centre-of-mass) frame in world metres (``etn.geometry``'s frame),
  yaw its rotation about +z (CCW, radians), the pose the task's goals are scored on;
* sx, sy, sz: the full extents (m) of the body's bounding box in its own frame;
* present: 1 for a body on the table (x, y inside the workspace), 0 for an empty slot or a
  body off the table (palletizing-boxes' boxes waiting out of sight, a block knocked off);
  the other seven entries of a row that is not present are 0.

Slots are grouped by *role* in the fixed order of the task's ``state_slots``
(``etn.tasks.base.Task``): by default the goal objects (in the order of the task's goals),
the fixed bodies (fixtures, targets, markers: what says where the objects go) and the other
movable bodies (distractors), each role padded with empty rows to its declared maximum,
so slot k always holds the same kind of body and S is the same for every episode of a task.
The environment reports the state as ``info["state"]``; a GT-state policy takes it as
``obs["state"]``.
"""

from __future__ import annotations

import math

import numpy as np

#: The columns of a state row.
FEATURES = ("x", "y", "cos_yaw", "sin_yaw", "sx", "sy", "sz", "present")
N_FEATURES = len(FEATURES)
#: Column indices.
X, Y, COS, SIN, SX, SY, SZ, PRESENT = range(N_FEATURES)


def state_row(x: float, y: float, yaw: float, size) -> np.ndarray:
    """One present row: (x, y, cos yaw, sin yaw, sx, sy, sz, 1), float32."""
    sx, sy, sz = (float(s) for s in size)
    return np.array([x, y, math.cos(yaw), math.sin(yaw), sx, sy, sz, 1.0], dtype=np.float32)


def empty_state(n_slots: int) -> np.ndarray:
    """A state of ``n_slots`` empty rows (all zero)."""
    return np.zeros((int(n_slots), N_FEATURES), dtype=np.float32)


def check_state(state, n_slots: int | None = None, what: str = "state") -> np.ndarray:
    """``state`` as a float32 (S, 8) array, else ``ValueError`` naming ``what`` and the problem.

    Checks the shape (S = ``n_slots`` when given), that every value is finite, that ``present``
    is 0 or 1, that absent rows are all zero and that (cos, sin) of present rows is a unit vector.
    """
    try:
        if state is None or isinstance(state, (str, bytes, dict)):
            raise TypeError
        s = np.asarray(state, dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (S, {N_FEATURES}) array of numbers ({', '.join(FEATURES)}), "
                         f"got {type(state).__name__}") from None
    if s.ndim != 2 or s.shape[1] != N_FEATURES:
        raise ValueError(f"{what} must have shape (S, {N_FEATURES}) (rows: {', '.join(FEATURES)}), got {s.shape}")
    if n_slots is not None and s.shape[0] != int(n_slots):
        raise ValueError(f"{what} has {s.shape[0]} slots, this policy's task layout has {int(n_slots)}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{what} has {int(np.sum(~np.isfinite(s)))} NaN or infinite values")
    present = s[:, PRESENT]
    if not np.all((present == 0) | (present == 1)):
        raise ValueError(f"{what}: the 'present' column must be 0 or 1, got {sorted(set(present.tolist()))[:5]}")
    absent = present == 0
    if np.any(s[absent]):
        raise ValueError(f"{what}: rows with present = 0 must be all zero (slots "
                         f"{np.flatnonzero(absent & np.any(s != 0, axis=1)).tolist()[:5]} are not)")
    norm = np.hypot(s[~absent, COS], s[~absent, SIN])
    if norm.size and np.max(np.abs(norm - 1.0)) > 1e-3:
        raise ValueError(f"{what}: (cos_yaw, sin_yaw) of present rows must be unit vectors "
                         f"(norms {norm.min():.3g}..{norm.max():.3g})")
    return s
