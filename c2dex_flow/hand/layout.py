"""The hand layout shared by every backend: MANO's 16 joints and the 21-keypoint order."""

from __future__ import annotations

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

# MANO's internal joint order (the order of the 15 pose triplets after the wrist).
MANO_JOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "little1", "little2", "little3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
)  # fmt: skip
MANO_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
NUM_JOINTS = 16
NUM_POSE_JOINTS = 15  # finger joints driven by the pose vector (the wrist takes global_rot)
NUM_SHAPE = 10

# The three MANO joints of each finger, proximal to distal, in FINGERS order.
FINGER_JOINTS: dict[str, tuple[int, int, int]] = {
    "thumb": (13, 14, 15),
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "ring": (10, 11, 12),
    "little": (7, 8, 9),
}

# 21 keypoints (OpenPose / MediaPipe / dex-retargeting order): wrist, then per finger
# (thumb, index, middle, ring, little) its three joints and its tip.
KEYPOINT_NAMES: tuple[str, ...] = ("wrist",) + tuple(
    f"{finger}{k}" for finger in FINGERS for k in ("1", "2", "3", "_tip")
)
# Index into cat(16 MANO-ordered joints, 5 tips in FINGERS order) giving KEYPOINT_NAMES.
KEYPOINT_FROM_JOINTS_AND_TIPS: tuple[int, ...] = (
    0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20,
)  # fmt: skip
TIP_KEYPOINTS: tuple[int, ...] = (4, 8, 12, 16, 20)

SIDES: tuple[str, ...] = ("right", "left")


def check_side(side: str) -> str:
    """Return ``side`` if it is 'right' or 'left', else raise a one-line ValueError."""
    if side not in SIDES:
        raise ValueError(f"hand side must be 'right' or 'left', got {side!r}")
    return side
