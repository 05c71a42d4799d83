"""Small numpy helpers for rigid transforms (robot descriptions are built in numpy)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) → 3×3 rotation."""
    return Rotation.from_euler("xyz", np.asarray(rpy, dtype=float)).as_matrix()


def matrix_rpy(rot: np.ndarray) -> np.ndarray:
    """3×3 rotation → URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)); at gimbal lock
    (pitch = ±π/2) the yaw is set to zero."""
    r = np.asarray(rot, dtype=float)
    cos_pitch = float(np.hypot(r[0, 0], r[1, 0]))
    pitch = float(np.arctan2(-r[2, 0], cos_pitch))
    if cos_pitch > 1e-9:
        return np.array([np.arctan2(r[2, 1], r[2, 2]), pitch, np.arctan2(r[1, 0], r[0, 0])])
    return np.array([np.arctan2(-r[1, 2], r[1, 1]), pitch, 0.0])


def quat_wxyz_matrix(quat: Sequence[float]) -> np.ndarray:
    """Quaternion in (w, x, y, z) order → 3×3 rotation."""
    w, x, y, z = (float(v) for v in quat)
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def matrix_quat_wxyz(rot: np.ndarray) -> np.ndarray:
    """3×3 rotation → quaternion in (w, x, y, z) order, w ≥ 0."""
    x, y, z, w = Rotation.from_matrix(np.asarray(rot, dtype=float)).as_quat()
    q = np.array([w, x, y, z])
    return q if w >= 0 else -q


def make_transform(
    xyz: Sequence[float] = (0.0, 0.0, 0.0), rot: np.ndarray | None = None
) -> np.ndarray:
    """4×4 homogeneous transform from a translation and a 3×3 rotation."""
    out = np.eye(4)
    if rot is not None:
        out[:3, :3] = rot
    out[:3, 3] = np.asarray(xyz, dtype=float)
    return out


def xyz_rpy(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """4×4 transform from URDF-style xyz and rpy."""
    return make_transform(xyz, rpy_matrix(rpy))


def invert(tf: np.ndarray) -> np.ndarray:
    """Inverse of a 4×4 rigid transform."""
    out = np.eye(4)
    out[:3, :3] = tf[:3, :3].T
    out[:3, 3] = -tf[:3, :3].T @ tf[:3, 3]
    return out


def axis_angle_matrix(axis: Sequence[float], angle: float) -> np.ndarray:
    """3×3 rotation about a (not necessarily unit) axis."""
    a = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(a / np.linalg.norm(a) * angle).as_matrix()
