"""Frames of an export: the world frame's name, the wrist mounting offset, ROS quaternions.

The pipeline's world frame is the camera frame of the sequence (docs/ARCHITECTURE.md); every
pose is exported in it, under the name `world_frame`. The wrist pose is that of the Inspire's
`base` frame (x out of the palm, z wrist → fingers, docs/robots.md), or, with a mounting offset,
that of the arm's wrist link that carries the hand: pose(wrist link) = pose(base) · mount⁻¹,
where `mount` is the fixed transform wrist link → hand `base`.

`G1_RIGHT_MOUNT`: unitree_ros `robots/g1_description/inspire_hand/DFQ_right_hand.urdf` puts
`R_hand_base_link` (the Inspire CAD frame) at xyz (0.0415, 0, 0), rpy (π, 0, −π/2) in
`right_wrist_yaw_link` (`../shared/reference/hands.md` §1.2); composed with our `base` →
`hand_base_link` (inspire.BASE_RPY) the fingers point along the wrist link's +x and the palm
normal along its +y, as hands.md derives. No left-hand number is documented, so the G1 left
mount is not built in: pass it as a custom offset.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from c2dex_flow.io.poses import matrix_to_quat_xyzw
from c2dex_flow.robot.inspire import BASE_RPY
from c2dex_flow.robot.transforms import invert, xyz_rpy

from .trajectory import ExportError

#: right_wrist_yaw_link → R_hand_base_link (unitree_ros DFQ_right_hand.urdf, hands.md §1.2).
G1_RIGHT_WRIST_TO_HAND_BASE_LINK = xyz_rpy((0.0415, 0.0, 0.0), (math.pi, 0.0, -math.pi / 2))
#: right_wrist_yaw_link → the Inspire `base` frame.
G1_RIGHT_MOUNT = G1_RIGHT_WRIST_TO_HAND_BASE_LINK @ invert(xyz_rpy((0.0, 0.0, 0.0), BASE_RPY))
MOUNTS = ("none", "g1")


def mount_transform(mount: str | Sequence[float] | np.ndarray, side: str, hand: str) -> np.ndarray | None:
    """The 4×4 wrist link → hand `base` transform: None for "none"; "g1" (the right Inspire on
    the G1, see module); 6 numbers (x y z in m, roll pitch yaw in rad, URDF convention) or a
    4×4 matrix for a custom mount."""
    if isinstance(mount, str):
        if mount == "none":
            return None
        if mount != "g1":
            raise ExportError(f"mount {mount!r}: expected none, g1 or six numbers 'x y z roll pitch yaw'")
        if not hand.startswith("inspire"):
            raise ExportError(f"mount g1: the G1 wrist offset is documented for the Inspire hand only "
                              f"(this trajectory's hand is {hand}); pass a custom offset")
        if side != "right":
            raise ExportError("mount g1: only the right G1 wrist → Inspire offset is documented "
                              "(hands.md §1.2); pass the left one as a custom offset 'x y z roll pitch yaw'")
        return G1_RIGHT_MOUNT.copy()
    arr = np.asarray(mount, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise ExportError(f"mount: every number must be finite, got {arr.ravel().tolist()}")
    if arr.shape == (6,):
        return xyz_rpy(arr[:3], arr[3:])
    if arr.shape == (4, 4) and np.allclose(arr[3], [0, 0, 0, 1]):
        return arr.copy()
    raise ExportError(f"mount: expected six numbers 'x y z roll pitch yaw' or a 4×4 transform, got shape "
                      f"{arr.shape}")


def wrist_link_name(mount: str | Sequence[float] | np.ndarray, side: str) -> str:
    """What the exported wrist pose is the pose of."""
    if isinstance(mount, str) and mount == "none":
        return "base"
    return f"{side}_wrist_yaw_link" if isinstance(mount, str) else f"{side}_wrist_link"


def mounted_wrist(rot: np.ndarray, transl: np.ndarray,
                  mount: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3, 3), (T, 3) hand base → world ↦ the wrist link → world (unchanged without a mount)."""
    if mount is None:
        return rot, transl
    inv = invert(mount)
    return rot @ inv[:3, :3], np.einsum("tij,j->ti", rot, inv[:3, 3]) + transl


def ros_quaternions(rot: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations → (T, 4) unit quaternions in ROS order (x, y, z, w), w ≥ 0. The one
    place an export turns rotations into quaternions (io.poses does the maths)."""
    return matrix_to_quat_xyzw(np.asarray(rot, dtype=np.float64))
