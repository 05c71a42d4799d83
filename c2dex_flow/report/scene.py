"""What a sequence report shows, gathered once in the world frame: `ReportScene`.

The overlay video, the pictures and the rerun recording all draw from one `ReportScene`, so
they agree: the solved human hand, the robot hand (the executed one when a simulation ran,
else the retargeted one), the object at its estimated pose, the executed and true object
trajectories, and the contact targets per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from c2dex_flow.geometry.camera import PinholeCamera
from c2dex_flow.io.hoi import CameraTrack
from c2dex_flow.robot.keypoints import FINGERS

#: Bones of the 21-keypoint hand (wrist, then four points per finger from the palm out).
HAND_BONES: tuple[tuple[int, int], ...] = tuple(
    pair for f in range(len(FINGERS)) for pair in ((0, 1 + 4 * f), (1 + 4 * f, 2 + 4 * f),
                                                   (2 + 4 * f, 3 + 4 * f), (3 + 4 * f, 4 + 4 * f)))


@dataclass
class RobotTrack:
    """A robot hand posed over time in the world: collision spheres and keypoints."""

    label: str                  # "rl" | "replay" | "retargeted"
    centres: np.ndarray         # (T, S, 3) sphere centres
    radii: np.ndarray           # (S,)
    keypoints: np.ndarray       # (T, 21, 3); rows outside `mask` are meaningless
    mask: np.ndarray            # (21,) bool: keypoints the hand has
    valid: np.ndarray           # (T,) bool: finite pose (a diverged simulation is not)


@dataclass
class ReportScene:
    seq: str
    variant: str
    fps: float
    camera: CameraTrack
    object_mesh: trimesh.Trimesh          # object frame
    object_poses: np.ndarray              # (T, 4, 4) estimated object → world
    hand_vertices: np.ndarray             # (T, V, 3) solved human hand
    hand_faces: np.ndarray                # (F, 3)
    hand_keypoints: np.ndarray            # (T, 21, 3)
    robot: RobotTrack
    contact_frame: np.ndarray             # (K,) frame of each contact target
    contact_point: np.ndarray             # (K, 3) world
    executed_poses: np.ndarray | None = None   # (T, 4, 4) simulated object (NaN after a divergence)
    executed_label: str = ""                   # "rl" | "replay"
    truth_poses: np.ndarray | None = None      # (T, 4, 4) true object
    truth_mesh: trimesh.Trimesh | None = None
    arm_chain: np.ndarray | None = None        # (T, k, 3) the robot arm, base → joints → hand base (world)

    @property
    def n_frames(self) -> int:
        return len(self.object_poses)

    def camera_at(self, t: int) -> PinholeCamera:
        c = self.camera
        return PinholeCamera(c.K, c.world_to_cam[t], c.width, c.height)

    def contacts_at(self, t: int) -> np.ndarray:
        """(k, 3) world contact targets active in frame `t`."""
        return self.contact_point[self.contact_frame == t]

    def contacts_canonical(self) -> np.ndarray:
        """(K, 3) the contact targets in the object frame (through the estimated pose of their frame)."""
        P = self.object_poses[self.contact_frame]
        return np.einsum("kji,kj->ki", P[:, :3, :3], self.contact_point - P[:, :3, 3])


def robot_track(hand, q: np.ndarray, wrist_rot: np.ndarray, wrist_transl: np.ndarray,
                label: str) -> RobotTrack:
    """Forward kinematics of a `RobotHand` along actuated joints `q` (T, n) (the hand's
    `joint_names` order) and its base → world pose; non-finite frames are kept but not valid."""
    q, wrist_rot, wrist_transl = (np.asarray(a, np.float64) for a in (q, wrist_rot, wrist_transl))
    valid = (np.isfinite(q).all(1) & np.isfinite(wrist_rot.reshape(len(q), -1)).all(1)
             & np.isfinite(wrist_transl).all(1))
    safe_q = np.where(valid[:, None], q, 0.0)
    with torch.no_grad():
        qt = torch.as_tensor(safe_q, dtype=hand.limits.dtype)
        spheres = hand.collision_spheres(qt)
        kp = hand.keypoints(qt)
        centres = spheres.centres.double().numpy()
        keypoints = kp.positions.double().numpy()
    R = np.where(valid[:, None, None], wrist_rot, np.eye(3))
    t = np.where(valid[:, None], wrist_transl, 0.0)

    def to_world(points: np.ndarray) -> np.ndarray:
        return np.einsum("tij,tkj->tki", R, points) + t[:, None]

    return RobotTrack(label, to_world(centres), spheres.radii.double().numpy(), to_world(keypoints),
                      kp.mask.numpy().astype(bool), valid)
