"""Registering a reconstructed trajectory to the simulator's world by the object's initial pose.

The simulation starts the object at its ground-truth initial pose (the paper's protocol), but
a trajectory retargeted from a reconstruction lives in the reconstruction's world, where the
object sits at its *estimated* initial pose. A monocular tracker's depth offset (SynthHOI v2:
σ 20 mm along the ray, docs/synthetic.md) then puts the whole grasp beside the real object.
`initial_registration` is the rigid map that carries the estimated object at frame 0 onto the
true one, T = T_true(0) · T_est(0)⁻¹; applied to the robot wrist and to the object trajectory
the policy follows, it uses no ground truth beyond the initial pose the protocol already gives
the simulator, and it is applied identically to every method. Errors after frame 0 (tracker
drift, jumps, a wrong hand) remain.
"""

from __future__ import annotations

import numpy as np

from c2dex_flow.io.poses import invert_pose


def initial_registration(estimated0: np.ndarray, true0: np.ndarray) -> np.ndarray:
    """(4, 4) rigid map taking the estimated object pose of frame 0 onto the true one."""
    est, true = np.asarray(estimated0, np.float64), np.asarray(true0, np.float64)
    if est.shape != (4, 4) or true.shape != (4, 4):
        raise ValueError(f"registration: poses must be (4, 4), got {est.shape} and {true.shape}")
    if not (np.isfinite(est).all() and np.isfinite(true).all()):
        raise ValueError("registration: an initial object pose contains NaN or inf")
    return true @ invert_pose(est)


def register_poses(T: np.ndarray, rot: np.ndarray, transl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames (…, 3, 3), (…, 3) → world, mapped by the rigid `T` (4, 4)."""
    return T[:3, :3] @ rot, transl @ T[:3, :3].T + T[:3, 3]


__all__ = ["initial_registration", "register_poses"]
