"""Scripted task motions: approach, close, lift, move/rotate, place, release, retreat.

The object rests on the table (z = 0) until the hand has closed on it, moves rigidly with
the hand while held, and rests again from the moment it is placed. Hand poses use the
MANO convention: vertices = R (v − j0) + j0 + transl, with j0 the rest wrist.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .grasp import Grasp, curl_template

PHASES = ("approach", "close", "lift", "move", "place", "release")


@dataclass
class Motion:
    fps: float
    object_poses: np.ndarray     # (T, 4, 4) object → world
    hand_pose: np.ndarray        # (T, 15, 3)
    hand_rot: np.ndarray         # (T, 3, 3)
    hand_transl: np.ndarray      # (T, 3)
    held: np.ndarray             # (T,) bool: the hand holds the object (it may move)
    phases: dict[str, tuple[int, int]]  # name → [start, end) frames

    @property
    def n_frames(self) -> int:
        return len(self.object_poses)


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _split(n: int, rng: np.random.Generator) -> dict[str, tuple[int, int]]:
    weights = np.array([rng.uniform(0.22, 0.3), rng.uniform(0.08, 0.12), rng.uniform(0.12, 0.16),
                        rng.uniform(0.15, 0.22), rng.uniform(0.12, 0.16), rng.uniform(0.12, 0.16)])
    counts = np.maximum(4, np.floor(weights / weights.sum() * n)).astype(int)
    counts[0] += n - counts.sum()
    bounds = np.concatenate([[0], np.cumsum(counts)])
    return {name: (int(bounds[i]), int(bounds[i + 1])) for i, name in enumerate(PHASES)}


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R, t
    return out


def _object_keyframes(rest: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Rest, lifted, moved (and rotated), placed: four object → world poses."""
    lift = rng.uniform(0.08, 0.15)
    lifted = rest.copy()
    lifted[2, 3] += lift
    angle = rng.uniform(0.05, 0.12) * rng.choice([-1, 1])
    move = rng.uniform(0.06, 0.15) * np.array([np.cos(angle * 10), np.sin(angle * 10), 0.0])
    yaw = rng.uniform(-0.7, 0.7)
    tilt = Rotation.from_rotvec(rng.normal(scale=0.12, size=3) * np.array([1, 1, 0]))
    R_move = Rotation.from_rotvec([0, 0, yaw]) * tilt
    moved = _pose((R_move * Rotation.from_matrix(rest[:3, :3])).as_matrix(), lifted[:3, 3] + move)
    placed = _pose((Rotation.from_rotvec([0, 0, yaw]) * Rotation.from_matrix(rest[:3, :3])).as_matrix(),
                   np.array([moved[0, 3], moved[1, 3], rest[2, 3]]))
    return [rest, lifted, moved, placed]


def _interp_pose(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([a[:3, :3], b[:3, :3]])))
    out = np.tile(np.eye(4), (len(s), 1, 1))
    out[:, :3, :3] = slerp(s).as_matrix()
    out[:, :3, 3] = a[:3, 3] + (b[:3, 3] - a[:3, 3]) * s[:, None]
    return out


def hand_in_world(obj_pose: np.ndarray, rot: np.ndarray, transl: np.ndarray,
                  wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A hand pose given in an object's frame, expressed in the world."""
    R_o, t_o = obj_pose[..., :3, :3], obj_pose[..., :3, 3]
    R = R_o @ rot
    t = np.einsum("...ij,...j->...i", R_o, wrist + transl) + t_o - wrist
    return R, t


def script_motion(grasp: Grasp, wrist: np.ndarray, rest: np.ndarray, n_frames: int, fps: float,
                  rng: np.random.Generator) -> Motion:
    """Object and hand trajectories for one grasp-and-move sequence of `n_frames`."""
    phases = _split(n_frames, rng)
    keys = _object_keyframes(rest, rng)
    T = n_frames
    obj = np.tile(rest, (T, 1, 1))
    for (a, b), (k0, k1) in zip([phases[p] for p in ("lift", "move", "place")],
                                [(0, 1), (1, 2), (2, 3)], strict=True):
        s = smoothstep((np.arange(a, b) - a + 1) / (b - a))
        obj[a:b] = _interp_pose(keys[k0], keys[k1], s)
    obj[phases["place"][1]:] = keys[3]
    held = np.zeros(T, bool)
    held[phases["close"][1] - 1:phases["release"][0]] = True  # from the frame the fingers close

    grasp_pose = grasp.pose
    open_pose = curl_template(0.12).numpy().astype(np.float64)
    pose = np.empty((T, 15, 3))
    rot = np.empty((T, 3, 3))
    transl = np.empty((T, 3))
    # hand in the object's frame over time: away → at the grasp → (held) → away again
    retreat = -grasp.approach * rng.uniform(0.12, 0.18) + np.array([0, 0, rng.uniform(0.04, 0.08)])
    start_rot = Rotation.from_rotvec(rng.normal(scale=0.25, size=3)) * Rotation.from_matrix(grasp.rot)
    a0, a1 = phases["approach"]
    s = smoothstep((np.arange(a0, a1) - a0) / max(1, a1 - a0 - 1))
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([start_rot, Rotation.from_matrix(grasp.rot)]))
    rel_rot = np.empty((T, 3, 3))
    rel_t = np.empty((T, 3))
    rel_rot[a0:a1] = slerp(s).as_matrix()
    rel_t[a0:a1] = grasp.transl + retreat * (1 - s)[:, None]
    pose[a0:a1] = open_pose
    c0, c1 = phases["close"]
    s_close = smoothstep((np.arange(c0, c1) - c0 + 1) / (c1 - c0))
    pose[c0:c1] = open_pose + (grasp_pose - open_pose) * s_close[:, None, None]
    rel_rot[c0:] = grasp.rot
    rel_t[c0:] = grasp.transl
    pose[c1:] = grasp_pose
    r0, r1 = phases["release"]
    s_rel = smoothstep((np.arange(r0, r1) - r0 + 1) / (r1 - r0))
    opening = np.clip(s_rel * 2, 0, 1)  # fingers open first, then the hand retreats
    leaving = smoothstep(np.clip(s_rel * 2 - 1, 0, 1))
    pose[r0:r1] = grasp_pose + (open_pose - grasp_pose) * opening[:, None, None]
    rel_t[r0:r1] = grasp.transl + retreat * leaving[:, None]
    # the hand follows the object while held; before and after, the object rests
    for t in range(T):
        anchor = obj[t]
        rot[t], transl[t] = hand_in_world(anchor, rel_rot[t], rel_t[t], wrist)
    return Motion(fps, obj, pose, rot, transl, held, phases)
