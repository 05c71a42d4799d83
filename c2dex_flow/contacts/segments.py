"""Stable temporal segments (paper Sec. III-A, step 2).

Adjacent frames t, t+1 are linked when the finger articulation barely changes,
‖θ_{t+1} − θ_t‖ < ε_θ (the norm over all 15×3 axis-angle values), and the hand's pose in the
object frame barely changes: translation step < ε_trans and rotation angle of
R_t^T R_{t+1} < ε_rot. Segments are the maximal runs of linked frames, as [start, end)
pairs covering the valid frames in order; a frame linked to neither neighbour is a
segment of length 1.
"""

from __future__ import annotations

import numpy as np

from c2dex_flow.contacts.observe import check_finite

# Defaults (see docs in the report): the frame-to-frame noise of a Dyn-HaMR/FoundationPose-like
# estimate at 30 fps sits below these, the articulation of a closing or opening hand and the
# approach/retreat of the wrist relative to the object above.
EPS_THETA = 0.5  # rad, norm over the 45 finger axis-angle values
EPS_TRANS = 0.01  # m per frame, wrist translation in the object frame
EPS_ROT = 0.1  # rad per frame, wrist rotation in the object frame


def wrist_in_object(hand_rot: np.ndarray, wrist_world: np.ndarray, object_poses: np.ndarray) -> np.ndarray:
    """(T, 4, 4) wrist → object poses from the hand's global rotation (T, 3, 3), its wrist
    position (T, 3) in the world (e.g. `HandOutput.joints[:, 0]`) and object → world poses."""
    R = np.asarray(hand_rot, np.float64)
    p = np.asarray(wrist_world, np.float64)
    P = np.asarray(object_poses, np.float64)
    wrist = np.tile(np.eye(4), (len(R), 1, 1))
    wrist[:, :3, :3], wrist[:, :3, 3] = R, p
    return np.linalg.inv(P) @ wrist


def frame_steps(pose: np.ndarray, hand_to_object: np.ndarray) -> dict[str, np.ndarray]:
    """(T−1,) changes between adjacent frames: articulation (rad), translation (m), rotation (rad)."""
    theta = np.asarray(pose, np.float64).reshape(len(pose), -1)
    H = np.asarray(hand_to_object, np.float64)
    rel = np.einsum("tji,tjk->tik", H[:-1, :3, :3], H[1:, :3, :3])  # R_t^T R_{t+1}
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    return {"theta": np.linalg.norm(np.diff(theta, axis=0), axis=1),
            "trans": np.linalg.norm(np.diff(H[:, :3, 3], axis=0), axis=1),
            "rot": np.arccos(cos)}


def stable_segments(
    pose: np.ndarray,
    hand_to_object: np.ndarray,
    eps_theta: float = EPS_THETA,
    eps_trans: float = EPS_TRANS,
    eps_rot: float = EPS_ROT,
    *,
    valid: np.ndarray | None = None,
) -> list[tuple[int, int]]:
    """Maximal [start, end) runs of frames whose neighbours differ by less than the thresholds.

    pose: (T, 15, 3) or (T, 45) finger axis-angles; hand_to_object: (T, 4, 4) wrist pose in the
    object frame (`wrist_in_object`). valid: (T,) frames to use; an invalid frame belongs to
    no segment and splits the run it falls in (it may hold NaN). Segments are in frame order.
    """
    theta = np.asarray(pose, np.float64)
    H = np.asarray(hand_to_object, np.float64)
    T = len(theta)
    if theta.reshape(T, -1).shape[1] != 45:
        raise ValueError(f"pose needs shape (T, 15, 3) or (T, 45), got {theta.shape}")
    if H.shape != (T, 4, 4):
        raise ValueError(f"hand_to_object needs shape ({T}, 4, 4), got {H.shape}")
    ok = np.ones(T, bool) if valid is None else np.asarray(valid, bool).reshape(-1)
    if ok.shape != (T,):
        raise ValueError(f"valid needs shape ({T},), got {ok.shape}")
    check_finite("pose", theta, ok)
    check_finite("hand_to_object", H, ok)
    if T == 0:
        return []
    theta, H = np.where(ok[:, None, None] if theta.ndim == 3 else ok[:, None], theta, 0.0), \
        np.where(ok[:, None, None], H, np.eye(4))
    steps = frame_steps(theta, H)
    linked = ((steps["theta"] < eps_theta) & (steps["trans"] < eps_trans) & (steps["rot"] < eps_rot)
              & ok[:-1] & ok[1:])
    # a segment starts at every valid frame not linked to its predecessor
    starts = np.flatnonzero(ok & ~np.concatenate([[False], linked]))
    segments = []
    for s in starts:
        e = s + 1
        while e < T and linked[e - 1]:
            e += 1
        segments.append((int(s), int(e)))
    return segments
