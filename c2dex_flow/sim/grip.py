"""Grip: servo targets that squeeze where a trajectory touches the object (issue 10; an option,
off by default — on the dev set it did not raise success, docs/sim.md).

A retargeted trajectory puts the finger pads *on* the object's surface. Replayed through
position servos, such a pose holds no force: the servo is at its target when the pad touches,
so nothing presses the object. Position-controlled hands grip by commanding a pose slightly
inside the object ("virtual penetration"); the servo's error then becomes the grip force
(≈ kp · Δq at the joint, bounded by the actuator's force range).

`squeeze_targets` does that for any hand, the same way for every retargeting method:

- a tip pad (`RobotHand.pads` of each finger) *grips* in frame t when it lies within `gate` of
  the surface of the object the trajectory was retargeted to (the reconstructed object at its
  estimated pose: no ground truth) — a property of the commanded poses, not of what a method
  claims, so baselines and C2Dex are treated alike;
- its target is the pad moved into the object along −∇φ of the object's SDF, onto the surface
  and `depth` beyond it (a retargeted pad may hover millimetres off, and the real object is not
  exactly where it was reconstructed);
- the joint offsets Δq solve, per frame, a damped least-squares problem over the actuated
  joints, every non-gripping tip pad asked to stay where it is; the targets are clamped into
  the joint limits; the reference pose itself (what a reset starts from) is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class GripConfig:
    """How the servo targets squeeze (module docstring)."""

    depth: float = 0.02      # m: pad target past the surface, into the object (−∇φ)
    gate: float = 0.02       # m: a pad within this distance of the object surface grips
    damping: float = 1e-4    # m²: Levenberg damping of the per-frame least squares
    enabled: bool = False    # off by default: it did not help on the dev set (docs/sim.md)


def _pads(hand, q: torch.Tensor, fingers: list[int]) -> torch.Tensor:
    return hand.pads(q).positions[..., fingers, :]


@dataclass
class PadContact:
    """Where each tip pad is against the object, per frame (F = the hand's fingers)."""

    phi: np.ndarray        # (T, F) signed distance to the object surface, m (< 0 inside)
    inward: np.ndarray     # (T, F, 3) unit direction into the object (−∇φ), in the hand's base frame


def pad_contact(hand, q: np.ndarray, wrist_rot: np.ndarray, wrist_transl: np.ndarray, sdf,
                obj_poses: np.ndarray, step: float = 1e-3) -> PadContact:
    """Each tip pad's distance to the object and the direction into it.

    `q` (T, n) actuated joints, `wrist_*` hand base → world, `sdf(points (N, 3) object frame)
    → (N,)` signed distance (m), `obj_poses` (T, 4, 4) object → world. The direction is the
    central-difference gradient of the SDF (`step` m), so it needs no pad normals."""
    fingers = [hand.pad_names.index(f) for f in hand.fingers]
    with torch.no_grad():
        pos = _pads(hand, torch.as_tensor(q, dtype=torch.float64), fingers).numpy()
    world = np.einsum("tij,tfj->tfi", wrist_rot, pos) + wrist_transl[:, None]
    local = np.einsum("tji,tfj->tfi", obj_poses[:, :3, :3], world - obj_poses[:, None, :3, 3])
    T, F = local.shape[:2]
    offsets = np.concatenate([np.zeros((1, 3)), step * np.eye(3), -step * np.eye(3)])   # (7, 3)
    values = np.asarray(sdf((local[:, :, None] + offsets).reshape(-1, 3)), np.float64).reshape(T, F, 7)
    grad = (values[..., 1:4] - values[..., 4:7]) / (2 * step)                             # object frame
    grad_world = np.einsum("tij,tfj->tfi", obj_poses[:, :3, :3], grad)
    grad_base = np.einsum("tji,tfj->tfi", wrist_rot, grad_world)
    norm = np.linalg.norm(grad_base, axis=-1, keepdims=True)
    inward = -np.divide(grad_base, norm, out=np.zeros_like(grad_base), where=norm > 1e-9)
    return PadContact(values[..., 0], inward)


def squeeze_targets(hand, q: np.ndarray, contact: PadContact, cfg: GripConfig) -> np.ndarray:
    """Servo targets (T, n) for actuated joints `q` (T, n): every tip pad closer to the object
    than `cfg.gate` moved onto its surface and `cfg.depth` beyond, the other tip pads kept."""
    q = np.asarray(q, np.float64)
    grips = contact.phi < cfg.gate
    if not cfg.enabled or not grips.any():
        return q.copy()
    fingers = [hand.pad_names.index(f) for f in hand.fingers]
    qt = torch.as_tensor(q, dtype=torch.float64)
    with torch.no_grad():
        p0 = _pads(hand, qt, fingers)                          # (T, F, 3) base frame
        eps = 1e-5
        cols = []
        for j in range(q.shape[1]):
            dq = torch.zeros_like(qt)
            dq[:, j] = eps
            cols.append((_pads(hand, qt + dq, fingers) - p0) / eps)
    J = torch.stack(cols, dim=-1).numpy()                     # (T, F, 3, n)
    push = np.maximum(contact.phi, 0.0) + cfg.depth           # m, along the inward direction
    target = np.where(grips[..., None], push[..., None] * contact.inward, 0.0)   # (T, F, 3)
    T, F = grips.shape
    A = J.reshape(T, F * 3, -1)
    b = target.reshape(T, F * 3)
    AtA = np.einsum("tki,tkj->tij", A, A) + cfg.damping * np.eye(A.shape[-1])
    Atb = np.einsum("tki,tk->ti", A, b)
    dq = np.linalg.solve(AtA, Atb[..., None])[..., 0]
    dq[~grips.any(axis=1)] = 0.0
    lim = hand.limits.numpy()
    return np.clip(q + dq, lim[:, 0], lim[:, 1])


def grip_targets(hand, traj, ctrl_joints: list[str], obj, obj_poses: np.ndarray, cfg: GripConfig
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(servo targets (T, nu) in `ctrl_joints` order, (T,) whether any pad grips) for a
    RobotTrajectory `traj` against the object model `obj` (an `ObjectModel`) at `obj_poses`."""
    cols = [traj.full_joint_names.index(n) for n in hand.joint_names]
    q = traj.q_full[:, cols]

    def sdf(points: np.ndarray) -> np.ndarray:
        return obj.sdf(torch.as_tensor(points, dtype=torch.float64)).numpy()

    contact = pad_contact(hand, q, traj.wrist_rot, traj.wrist_transl, sdf, obj_poses)
    targets = squeeze_targets(hand, q, contact, cfg)
    order = [hand.joint_names.index(n) for n in ctrl_joints]
    return targets[:, order], (contact.phi < cfg.gate).any(axis=1) & cfg.enabled


__all__ = ["GripConfig", "PadContact", "grip_targets", "pad_contact", "squeeze_targets"]
