"""GeoRT's human training data without any sequence: fingertips of the human hand model posed
over its natural range of motion.

GeoRT (reference notes §3.3) trains its IK on a few thousand recorded frames of a person moving
their fingers through their range; here that recording is replaced by the anny hand posed with
finger joints drawn uniformly inside the natural-pose bounds (`synth.grasp.pose_bounds`: flexion,
abduction and the thumb's opposition, per joint) and hand shapes drawn from the model's size
slots. The model trained on it depends only on the robot hand (and these settings), so one
artifact serves every sequence of every dataset (docs/retarget.md).
"""

from __future__ import annotations

import numpy as np
import torch

from c2dex_flow.hand import load_human_hand
from c2dex_flow.runtime import torch_threads
from c2dex_flow.synth.grasp import pose_bounds

SHAPE_SLOTS = 4  # anny's local-change slots: hand size, finger length, thickness, spacing


def mirror_pose(pose: torch.Tensor) -> torch.Tensor:
    """Right-hand axis-angles (…, 3) → the left hand's: (a, b, c) → (a, −b, −c) (docs/hand.md)."""
    return pose * pose.new_tensor([1.0, -1.0, -1.0])


def sample_human_keypoints(side: str, n: int, seed: int, shape_std: float = 1.0,
                           shapes: int = 64) -> np.ndarray:
    """(n, 21, 3) keypoints of the anny hand (wrist at its rest place, no global rotation) in
    `n` poses uniform inside `pose_bounds`, over `shapes` hand shapes whose size slots are
    N(0, shape_std²) (clipped at ±2.5 σ). Deterministic for a seed."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = pose_bounds()
    out = []
    with torch_threads(1), torch.no_grad():
        human = load_human_hand("anny", side=side)
        counts = np.full(shapes, n // shapes)
        counts[: n % shapes] += 1
        for count in counts:
            if count == 0:
                continue
            shape = torch.zeros(1, 10)
            shape[0, :SHAPE_SLOTS] = (torch.randn(SHAPE_SLOTS, generator=g) * shape_std).clamp(
                -2.5 * shape_std, 2.5 * shape_std)
            pose = lo + (hi - lo) * torch.rand(int(count), 15, 3, generator=g)
            if side == "left":
                pose = mirror_pose(pose)
            out.append(human(pose, shape).keypoints.double().numpy())
    return np.concatenate(out)


def coverage(train_tips: np.ndarray, query_tips: np.ndarray) -> np.ndarray:
    """Per finger, the distance (m) from each query tip (Q, F, 3) to its nearest training tip
    (N, F, 3): (Q, F). Tells whether sequences' fingertips lie inside the training set."""
    from scipy.spatial import cKDTree

    return np.stack([cKDTree(train_tips[:, k]).query(query_tips[:, k])[0]
                     for k in range(train_tips.shape[1])], axis=1)
