"""Grip: servo targets that squeeze where a trajectory touches the object (issue 10).

A retargeted trajectory puts the finger pads *on* the object's surface. Replayed through
position servos, such a pose holds no force: the servo is at its target when the pad touches,
so nothing presses the object and it slides out of the hand. Position-controlled hands grip by
commanding a pose slightly inside the object ("virtual penetration"); the servo's error then
becomes the grip force (≈ kp · Δq at the joint).

`squeeze_targets` does that for any hand, the same way for every retargeting method:

- a pad (`RobotHand.pads`, each finger's tip pad) *grips* in frame t when it lies within
  `gate` of the surface of the object the trajectory was retargeted to (the reconstructed
  object at its estimated pose: no ground truth) — a property of the commanded poses, not of
  what a method claims, so baselines and C2Dex are treated alike;
- its target is the pad moved `depth` along its outward normal (into the object); the joint
  offsets Δq solve, per frame, a damped least-squares problem over the actuated joints, with
  every non-gripping tip pad asked to stay where it is;
- the targets are clamped into the joint limits; the reference pose itself (the state a reset
  starts from) is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class GripConfig:
    """How the servo targets squeeze (module docstring)."""

    depth: float = 0.01      # m: pad target past the surface, along the pad's outward normal
    gate: float = 0.01       # m: a pad within this distance of the object surface grips
    damping: float = 1e-4    # m²: Levenberg damping of the per-frame least squares
    enabled: bool = True


def _pads(hand, q: torch.Tensor, fingers: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
    pads = hand.pads(q)
    return pads.positions[..., fingers, :], pads.normals[..., fingers, :]


def grip_mask(hand, q: np.ndarray, wrist_rot: np.ndarray, wrist_transl: np.ndarray, sdf,
              obj_poses: np.ndarray, gate: float) -> np.ndarray:
    """(T, F) whether each tip pad (the hand's `fingers` order) is within `gate` of the object.

    `q` (T, n) actuated joints, `wrist_*` hand base → world, `sdf(points (N, 3) object frame)
    → (N,)` signed distance (m), `obj_poses` (T, 4, 4) object → world."""
    fingers = [hand.pad_names.index(f) for f in hand.fingers]
    with torch.no_grad():
        pos, _ = _pads(hand, torch.as_tensor(q, dtype=torch.float64), fingers)
    world = np.einsum("tij,tfj->tfi", wrist_rot, pos.numpy()) + wrist_transl[:, None]
    local = np.einsum("tji,tfj->tfi", obj_poses[:, :3, :3], world - obj_poses[:, None, :3, 3])
    phi = np.asarray(sdf(local.reshape(-1, 3)), np.float64).reshape(local.shape[:2])
    return phi < gate


def squeeze_targets(hand, q: np.ndarray, grips: np.ndarray, cfg: GripConfig) -> np.ndarray:
    """Servo targets (T, n) for actuated joints `q` (T, n) with the pads of `grips` (T, F)
    pressed `cfg.depth` into the object (module docstring)."""
    q = np.asarray(q, np.float64)
    grips = np.asarray(grips, bool)
    if not cfg.enabled or cfg.depth == 0 or not grips.any():
        return q.copy()
    fingers = [hand.pad_names.index(f) for f in hand.fingers]
    qt = torch.as_tensor(q, dtype=torch.float64)
    with torch.no_grad():
        p0, n0 = _pads(hand, qt, fingers)                      # (T, F, 3) base frame
        eps = 1e-5
        cols = []
        for j in range(q.shape[1]):
            dq = torch.zeros_like(qt)
            dq[:, j] = eps
            cols.append((_pads(hand, qt + dq, fingers)[0] - p0) / eps)
    J = torch.stack(cols, dim=-1).numpy()                     # (T, F, 3, n)
    target = np.where(grips[..., None], cfg.depth * n0.numpy(), 0.0)   # (T, F, 3)
    T, F = grips.shape
    A = J.reshape(T, F * 3, -1)
    b = target.reshape(T, F * 3)
    AtA = np.einsum("tki,tkj->tij", A, A) + cfg.damping * np.eye(A.shape[-1])
    Atb = np.einsum("tki,tk->ti", A, b)
    dq = np.linalg.solve(AtA, Atb[..., None])[..., 0]
    dq[~grips.any(axis=1)] = 0.0
    lim = hand.limits.numpy()
    return np.clip(q + dq, lim[:, 0], lim[:, 1])


__all__ = ["GripConfig", "grip_mask", "squeeze_targets"]
