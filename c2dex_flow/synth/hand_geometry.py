"""The posed hand of a scripted motion: vertices, rest wrist, and its depth in object and table."""

from __future__ import annotations

import numpy as np
import torch
import trimesh

from ..geometry import ObjectModel
from ..hand.trajectory import pose_hand
from .motion import Motion


def rest_wrist(hand, shape: torch.Tensor) -> np.ndarray:
    """The rest wrist j0 of a shaped hand (MANO convention: rotations act about it)."""
    with torch.no_grad():
        return hand(torch.zeros(1, 15, 3), shape).keypoints[0, 0].numpy().astype(np.float64)


def hand_vertices(hand, shape: torch.Tensor, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World hand vertices (T, V, 3) and keypoints (T, 21, 3) of a motion."""
    out = pose_hand(hand, motion.hand_pose, shape.numpy(), motion.hand_rot, motion.hand_transl)
    return out.vertices.numpy().astype(np.float64), out.keypoints.numpy().astype(np.float64)


def penetration_fn(hand, shape: torch.Tensor, mesh: trimesh.Trimesh, model: ObjectModel):
    """depth(motion) → exact per-frame depth (m) of the hand in the object, and in the table, (T,) each."""

    def depth(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        verts, _ = hand_vertices(hand, shape, motion)
        poses = motion.object_poses
        local = np.einsum("tji,tvj->tvi", poses[:, :3, :3], verts - poses[:, None, :3, 3])
        with torch.no_grad():
            approx = model.sdf(torch.as_tensor(local, dtype=torch.float32)).numpy()
        table = np.maximum(0.0, -verts[..., 2].min(axis=1))
        obj = np.zeros(len(verts))
        near = approx < 0.008
        if near.any():
            inside = trimesh.proximity.signed_distance(mesh, local[near])  # positive inside
            np.maximum.at(obj, np.nonzero(near)[0], inside)
        return obj, table
    return depth
