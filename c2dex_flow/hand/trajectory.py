"""Run a hand model on a trajectory given as arrays (MANO layout)."""

from __future__ import annotations

import numpy as np
import torch

from .base import HandOutput


def pose_hand(model, pose: np.ndarray, betas: np.ndarray, rot: np.ndarray, transl: np.ndarray) -> HandOutput:
    """The posed hand for (T,15,3) pose, (10,) betas, (T,3,3) rotations and (T,3) translations (no grad)."""
    f32 = torch.float32
    with torch.no_grad():
        return model(torch.as_tensor(pose, dtype=f32), torch.as_tensor(betas, dtype=f32),
                     torch.as_tensor(rot, dtype=f32), torch.as_tensor(transl, dtype=f32))


def trajectory_keypoints(model, traj) -> np.ndarray:
    """(T, 21, 3) keypoints of a `HandTrajectory`."""
    return pose_hand(model, traj.pose, traj.betas, traj.rot, traj.transl).keypoints.numpy().astype(np.float64)


def trajectory_vertices(model, traj) -> np.ndarray:
    """(T, V, 3) vertices of a `HandTrajectory`."""
    return pose_hand(model, traj.pose, traj.betas, traj.rot, traj.transl).vertices.numpy().astype(np.float64)
