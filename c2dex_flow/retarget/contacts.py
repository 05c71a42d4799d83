"""Per-finger contact targets for retargeting, from the stable contacts of the human hand.

A stable contact is a hand vertex with an object-side point per frame (`frame_targets` of
`c2dex_flow.contacts.stable`). Each vertex belongs to the finger of its dominant skinning
joint (none for the palm). A finger is active in a frame when any of its vertices has a
target there; its target is the mean of those targets. The robot finger's contact point is
the map's pad of the same name (`thumb`, `index`, …); a finger the robot lacks (a
four-finger hand's little finger) is never active.
"""

from __future__ import annotations

import numpy as np

from c2dex_flow.hand.layout import FINGER_JOINTS, FINGERS
from c2dex_flow.robot import RobotHand


def vertex_fingers(skinning_weights: np.ndarray) -> np.ndarray:
    """(V,) finger index (FINGERS order) of each vertex's dominant joint, −1 for the wrist."""
    dominant = np.asarray(skinning_weights).argmax(axis=1)
    lookup = np.full(16, -1, np.int64)
    for k, finger in enumerate(FINGERS):
        lookup[list(FINGER_JOINTS[finger])] = k
    return lookup[dominant]


def _group_means(frame: np.ndarray, group: np.ndarray, pts: np.ndarray, n_frames: int, n_groups: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(active (T, G) bool, mean (T, G, 3)) of points `pts` (N, 3) by frame and group (N,) each,
    groups < 0 left out; zeros where a (frame, group) has no point."""
    keep = group >= 0
    fr, g, p = np.asarray(frame, np.int64)[keep], group[keep], np.asarray(pts)[keep]
    total = np.zeros((n_frames, n_groups, 3))
    count = np.zeros((n_frames, n_groups))
    np.add.at(total, (fr, g), p)
    np.add.at(count, (fr, g), 1.0)
    active = count > 0
    return active, np.where(active[..., None], total / np.maximum(count, 1.0)[..., None], 0.0)


def finger_targets(frame: np.ndarray, vertex: np.ndarray, target_world: np.ndarray,
                   vertex_finger: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(active (T, 5) bool, target (T, 5, 3)): per frame and finger the mean target of the
    finger's stable contacts (zeros where inactive)."""
    finger = vertex_finger[np.asarray(vertex, np.int64)]
    return _group_means(frame, finger, target_world, n_frames, 5)


def palm_targets(frame: np.ndarray, vertex: np.ndarray, target_world: np.ndarray,
                 vertex_finger: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(active (T,) bool, target (T, 3)): per frame the mean target of the stable contacts of
    vertices that belong to no finger (the palm), zeros where there is none."""
    palm = np.where(vertex_finger[np.asarray(vertex, np.int64)] < 0, 0, -1)
    active, target = _group_means(frame, palm, target_world, n_frames, 1)
    return active[:, 0], target[:, 0]


def robot_pads(hand: RobotHand) -> np.ndarray:
    """(5,) index into `hand.pad_names` of each human finger's pad, −1 where there is none."""
    return np.array([hand.pad_names.index(f) if f in hand.pad_names else -1 for f in FINGERS])
