"""Batched damped-least-squares pose IK inside joint boxes (numpy).

One iteration for each of B problems: the pose error e = [p* − p; w·log(R* Rᵀ)] (base frame;
w = `rot_weight` metres per radian), the geometric Jacobian J of the tip, the step
dq = Jᵀ(JJᵀ + λ²I)⁻¹e with λ² growing with the error (far targets take short, stable steps);
then, with lower priority, inside the null space that the pose leaves, optional extra rows
(collision push-outs: the pose is never traded for them, a contact the redundancy cannot
clear stays and is reported) and a pull towards the rest posture; then the box
[lo, hi]: joints whose step would leave it are set on the bound and the step is solved again
for the others (a small active set), so limits hold exactly and the free joints still track.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .chain import ChainPoses, KinematicChain

#: Extra rows for B problems at their current poses: (A (B, k, n), b (B, k)), solved as A dq ≈ b.
ExtraRows = Callable[[np.ndarray, ChainPoses], tuple[np.ndarray, np.ndarray] | None]


@dataclass(frozen=True)
class SolveConfig:
    """Iteration settings. Tolerances stop a problem early (m, rad); `damping` λ² = `damping` +
    `damping_gain`·|e|²; `max_step` (rad) caps the largest joint step of one iteration;
    `posture_gain` the null-space pull towards the rest posture per iteration; `push_damping`
    (λ² of the push-outs) and `max_push` (rad, the largest joint step of a push)."""

    max_iters: int = 60
    pos_tol: float = 1e-4
    rot_tol: float = 1e-3
    rot_weight: float = 0.2
    damping: float = 1e-5
    damping_gain: float = 0.05
    max_step: float = 0.25
    posture_gain: float = 0.1      # 0.02 let tracked arms straighten onto the elbow limit (docs/arm.md)
    push_damping: float = 1e-3
    max_push: float = 0.05


@dataclass(frozen=True)
class Solution:
    """q (B, n) rad; pos_err (B,) m; rot_err (B,) rad; iters (B,) iterations used."""

    q: np.ndarray
    pos_err: np.ndarray
    rot_err: np.ndarray
    iters: np.ndarray


def pose_error(target: np.ndarray, tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 4, 4) target and current poses → position error (B, 3) m and rotation vector (B, 3)
    rad of target · currentᵀ, both in the base frame."""
    dp = target[:, :3, 3] - tip[:, :3, 3]
    rel = target[:, :3, :3] @ np.swapaxes(tip[:, :3, :3], 1, 2)
    return dp, log_rotation(rel)


def log_rotation(rot: np.ndarray) -> np.ndarray:
    """(B, 3, 3) rotations → (B, 3) rotation vectors (rad); scipy's, where the angle nears π."""
    vee = np.stack([rot[:, 2, 1] - rot[:, 1, 2], rot[:, 0, 2] - rot[:, 2, 0],
                    rot[:, 1, 0] - rot[:, 0, 1]], axis=1)
    cos = np.clip((np.trace(rot, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    sin = np.sin(angle)
    small = angle < 1e-6
    scale = np.where(small, 0.5, angle / (2 * np.where(small, 1.0, sin)))
    out = vee * scale[:, None]
    near_pi = angle > np.pi - 1e-3  # vee vanishes there: the axis is lost to rounding
    if near_pi.any():
        out[near_pi] = Rotation.from_matrix(rot[near_pi]).as_rotvec()
    return out


def _damped_step(a: np.ndarray, b: np.ndarray, lam2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dq = Aᵀ(AAᵀ + λ²I)⁻¹ b and the damped pseudo-inverse (B, n, m)."""
    m = a.shape[1]
    gram = a @ np.swapaxes(a, 1, 2) + lam2[:, None, None] * np.eye(m)
    pinv = np.swapaxes(a, 1, 2) @ np.linalg.inv(gram)
    return (pinv @ b[..., None])[..., 0], pinv


def solve(chain: KinematicChain, target: np.ndarray, q0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
          rest: np.ndarray | None = None, config: SolveConfig | None = None,
          extra: ExtraRows | None = None, max_iters: int | None = None) -> Solution:
    """Solve B pose problems: `target` (B, 4, 4) tip poses, `q0` (B, n) starts, bounds `lo`,
    `hi` (B, n) or (n,), `rest` (n,) the posture for the redundancy (None: no pull)."""
    cfg = SolveConfig() if config is None else config
    iters_max = cfg.max_iters if max_iters is None else max_iters
    target = np.asarray(target, dtype=np.float64)
    batch, n = q0.shape
    lo = np.broadcast_to(lo, (batch, n))
    hi = np.broadcast_to(hi, (batch, n))
    q = np.clip(np.asarray(q0, dtype=np.float64), lo, hi)
    w = np.array([1.0, 1.0, 1.0, cfg.rot_weight, cfg.rot_weight, cfg.rot_weight])
    active = np.ones(batch, dtype=bool)
    iters = np.zeros(batch, dtype=int)
    stalled = np.zeros(batch, dtype=bool)
    for _ in range(iters_max):
        poses = chain.poses(q)
        dp, dr = pose_error(target, poses.tip)
        converged = (np.linalg.norm(dp, axis=1) < cfg.pos_tol) & (np.linalg.norm(dr, axis=1) < cfg.rot_tol)
        rows = extra(q, poses) if extra is not None else None
        pending = np.zeros(batch, dtype=bool) if rows is None else (np.abs(rows[1]) > 0).any(axis=1)
        # done: tracked, and no contact left to push (or the push no longer moves anything)
        active &= ~(converged & (~pending | stalled))
        if not active.any():
            break
        iters += active
        a = chain.jacobian(poses) * w[None, :, None]
        b = np.concatenate([dp, dr], axis=1) * w
        lam2 = cfg.damping + cfg.damping_gain * np.sum(b * b, axis=1)
        free = np.ones((batch, n))
        fixed_step = np.zeros((batch, n))
        for _pass in range(3):
            af = a * free[:, None, :]
            dq, pinv = _damped_step(af, b - (a @ fixed_step[..., None])[..., 0], lam2)
            null = np.eye(n) - pinv @ af
            if rows is not None:
                # second priority: the push-outs, inside what the pose task leaves free
                ac = rows[0] * free[:, None, :]
                acn = ac @ null
                resid = rows[1] - (rows[0] @ (dq * free + fixed_step)[..., None])[..., 0]
                dq2, pinv2 = _damped_step(acn, resid, np.full(batch, cfg.push_damping))
                push = (null @ dq2[..., None])[..., 0]
                big = np.abs(push).max(axis=1, keepdims=True)  # short pushes: no jump into a new contact
                dq = dq + push * np.minimum(1.0, cfg.max_push / np.maximum(big, 1e-12))
                null = null @ (np.eye(n) - pinv2 @ acn)
            if rest is not None and cfg.posture_gain > 0:
                dq += (null @ (cfg.posture_gain * (rest - q))[..., None])[..., 0]
            dq = dq * free + fixed_step
            big = np.abs(dq).max(axis=1, keepdims=True)
            dq *= np.minimum(1.0, cfg.max_step / np.maximum(big, 1e-12))
            out = ((q + dq < lo) | (q + dq > hi)) & (free > 0)
            if not out.any():
                break
            free[out] = 0.0
            fixed_step[out] = (np.clip(q + dq, lo, hi) - q)[out]
        new_q = np.clip(q + dq, lo, hi)
        stalled = np.abs(new_q - q).max(axis=1) < 1e-6
        q = np.where(active[:, None], new_q, q)
    tip = chain.poses(q).tip
    dp, dr = pose_error(target, tip)
    return Solution(q=q, pos_err=np.linalg.norm(dp, axis=1), rot_err=np.linalg.norm(dr, axis=1), iters=iters)
