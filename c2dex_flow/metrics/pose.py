"""Keypoint and rigid-pose errors (docs/metrics.md §Pose)."""

from __future__ import annotations

import numpy as np

from c2dex_flow.metrics.contact import to_object_frame


def mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean per-joint position error over frames and joints (same units as the input)."""
    return float(np.linalg.norm(np.asarray(pred) - np.asarray(gt), axis=-1).mean())


def root_relative_mpjpe(pred: np.ndarray, gt: np.ndarray, root: int = 0) -> float:
    """MPJPE after subtracting each frame's root joint (the wrist) from both."""
    pred, gt = np.asarray(pred), np.asarray(gt)
    return mpjpe(pred - pred[..., root:root + 1, :], gt - gt[..., root:root + 1, :])


def procrustes_align(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """`pred` (J, 3) after the similarity transform (scale, rotation, translation) best fitting `gt`."""
    mu_p, mu_g = pred.mean(0), gt.mean(0)
    a, b = pred - mu_p, gt - mu_g
    u, s, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt))
    D = np.diag([1.0, 1.0, d])
    R = u @ D @ vt
    scale = (s * np.diag(D)).sum() / max((a ** 2).sum(), 1e-12)
    return scale * a @ R + mu_g


def pa_mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    """Procrustes-aligned MPJPE: each frame aligned separately (similarity), then averaged."""
    pred, gt = np.asarray(pred, np.float64), np.asarray(gt, np.float64)
    if pred.ndim == 2:
        pred, gt = pred[None], gt[None]
    return float(np.mean([np.linalg.norm(procrustes_align(p, g) - g, axis=-1).mean()
                          for p, g in zip(pred, gt, strict=True)]))


def rotation_angle(R_pred: np.ndarray, R_gt: np.ndarray) -> np.ndarray:
    """Geodesic angle (rad) between rotations, arccos((tr(R_predᵀ R_gt) − 1) / 2), per frame."""
    rel = np.einsum("...ji,...jk->...ik", R_pred, R_gt)
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1) / 2
    return np.arccos(np.clip(cos, -1.0, 1.0))


def translation_error(t_pred: np.ndarray, t_gt: np.ndarray) -> np.ndarray:
    """‖t_pred − t_gt‖ per frame."""
    return np.linalg.norm(np.asarray(t_pred) - np.asarray(t_gt), axis=-1)


def object_relative_depth_error(kp: np.ndarray, object_poses: np.ndarray, true_kp: np.ndarray,
                                true_object_poses: np.ndarray, camera_centres: np.ndarray) -> float:
    """Mean over frames of |the along-ray part| of the hand's error relative to its object.

    kp, true_kp: (T, J, 3) world keypoints; object_poses, true_object_poses: (T, 4, 4) object →
    world; camera_centres: (T, 3). The keypoints are taken into their own object's frame and put
    back on the *true* object: the hand where the estimate has it relative to its object. Their
    mean offset from the true keypoints, projected on the camera ray through the true root
    (joint 0), is the hand's depth error relative to the object: the monocular ambiguity that
    contact consistency is meant to remove. A hand and object moved together along the ray
    score 0; the hand alone moved by d along the ray scores |d|; a lateral move scores ≈ 0.
    """
    P = np.asarray(true_object_poses, np.float64)
    rel = to_object_frame(np.asarray(kp, np.float64), np.asarray(object_poses, np.float64))
    on_true = np.einsum("tij,tkj->tki", P[:, :3, :3], rel) + P[:, None, :3, 3]
    true_kp = np.asarray(true_kp, np.float64)
    return along_ray_error(on_true.mean(axis=1), true_kp.mean(axis=1), true_kp[:, 0], camera_centres)


def along_ray_error(points: np.ndarray, true_points: np.ndarray, through: np.ndarray,
                    camera_centres: np.ndarray) -> float:
    """Mean over frames of |(p_t − p*_t)·u_t|: the along-ray part of a point's error (T, 3), u_t
    the unit camera ray from the centre (T, 3) through `through` (T, 3, usually the true point)."""
    ray = np.asarray(through, np.float64) - np.asarray(camera_centres, np.float64)
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    offset = np.asarray(points, np.float64) - np.asarray(true_points, np.float64)
    return float(np.abs(np.einsum("ti,ti->t", offset, ray)).mean())
