"""Loss terms of the solve as single autograd nodes with hand-written backwards, or as numpy
functions that return their gradients (the solve's iteration is dominated by per-operation
overhead, not arithmetic).

- `sphere_overlap`: Σ relu(r_ij − ‖c_i − c_j‖)² over sphere pairs; only overlapping pairs
  carry a gradient, −2 o (c_i − c_j)/‖c_i − c_j‖ to c_i and its negative to c_j.
- `penetration_np`: Σ relu(r − φ(c))² over the spheres near an object and its gradient
  (−2 relu(r − φ) ∇φ), querying the SDF only for those that moved farther than their
  clearance since a reference (`PenetrationRef`); a dozen array operations, one SDF query.
- `self_overlap_np`: the `sphere_overlap` value and gradient over candidate pairs, checking
  only those whose frame's spheres moved more than the pair's slack since a reference
  (`SelfPairsRef`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.autograd.function import once_differentiable


class _Overlap(torch.autograd.Function):
    @staticmethod
    def forward(ctx, centres, ij, reach):  # type: ignore[override]
        a, b = centres.index_select(0, ij).chunk(2)
        diff = a - b
        gap2 = diff.square().sum(-1)
        hit = torch.nonzero(gap2 < reach.square()).flatten()  # only these add (and have a gradient)
        n = len(reach)
        diff, gap = diff.index_select(0, hit), gap2.index_select(0, hit).clamp_min(1e-12).sqrt()
        overlap = reach.index_select(0, hit) - gap
        ctx.save_for_backward(torch.cat([ij.index_select(0, hit), ij.index_select(0, hit + n)]),
                              diff * (overlap / gap)[:, None])
        ctx.n_points = centres.shape[0]
        return overlap.square().sum()

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        index, push = ctx.saved_tensors  # push = o (c_i − c_j)/‖c_i − c_j‖ per overlapping pair
        step = push * (-2.0 * grad)
        out = torch.zeros(ctx.n_points, 3, dtype=push.dtype, device=push.device)
        return out.index_add_(0, index, torch.cat([step, -step])), None, None


def sphere_overlap(centres: torch.Tensor, ij: torch.Tensor, reach: torch.Tensor) -> torch.Tensor:
    """Σ relu(reach − ‖c_i − c_j‖)² for flat centres (N, 3) and pairs `ij` = cat(i, j) (2n,)
    with their reach (n,) (sum of radii)."""
    return _Overlap.apply(centres, ij, reach.detach())


class _Smoothness(torch.autograd.Function):
    @staticmethod
    def forward(ctx, q, rot, transl, scale):  # type: ignore[override]
        x = torch.cat([q, rot.reshape(len(rot), 9), transl / scale], dim=1)
        d = x[1:] - x[:-1]
        ctx.save_for_backward(d)
        ctx.sizes, ctx.scale = (q.shape[1], 9, 3), scale
        return d.square().sum()

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        (d,) = ctx.saved_tensors
        step = d * (2.0 * grad)
        g = torch.zeros(len(d) + 1, d.shape[1], dtype=d.dtype, device=d.device)
        g[1:] += step
        g[:-1] -= step
        gq, grot, gt = g.split(ctx.sizes, dim=1)
        return gq, grot.reshape(-1, 3, 3), gt / ctx.scale, None


def temporal_smoothness(q: torch.Tensor, rot: torch.Tensor, transl: torch.Tensor,
                        scale: float) -> torch.Tensor:
    """Σ_t ‖Δq‖² + ‖ΔR‖²_F + ‖Δt / scale‖² over consecutive frames (T ≥ 2)."""
    return _Smoothness.apply(q, rot, transl, float(scale))


PENE_SAFETY = 2.0  # the prefilter's allowance on the grid SDF's Lipschitz constant (1 if exact)


@dataclass(frozen=True)
class PenetrationRef:
    """The spheres near the object at a reference state: flat indices `near` (K,) into the
    (N, 3) centres, their reach r + margin (K,) and clearance (φ − reach) / `PENE_SAFETY` (K,).
    Since φ is 1-Lipschitz, a sphere can reach the surface only after moving farther than
    (φ − reach); the safety factor covers the grid's blend."""

    near: np.ndarray
    reach: np.ndarray
    clearance: np.ndarray
    grid: object  # geometry.sdf.SDFGrid (its `evaluate`)


def squared_motion(c: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """‖c − reference‖² per row (N,) of flat centres (N, 3): what both prefilters compare."""
    step = c - reference
    return np.einsum("ki,ki->k", step, step)


def penetration_np(c: np.ndarray, ref: PenetrationRef, moved2: np.ndarray
                   ) -> tuple[float, np.ndarray, np.ndarray]:
    """Σ relu(reach − φ)² at flat centres c (N, 3) and its gradient: (value, flat indices (H,)
    of the penetrating spheres, each one's gradient (H, 3), each index at most once).
    `moved2` (N,): every centre's squared motion since the reference (`squared_motion`)."""
    near_moved2 = moved2[ref.near]
    # clearance < ‖motion‖, without a square root: a negative clearance always passes
    keep = np.flatnonzero((ref.clearance < 0) | (ref.clearance * ref.clearance < near_moved2))
    if not len(keep):
        return 0.0, keep, np.zeros((0, 3), c.dtype)
    idx = ref.near[keep]
    phi, grad = ref.grid.evaluate(np.take(c, idx, axis=0))  # (np.take: row fancy indexing is slower)
    depth = ref.reach[keep] - phi
    hit = np.flatnonzero(depth > 0.0)
    depth = depth[hit]
    return (float(np.dot(depth, depth)), idx[hit],
            (-2.0 * depth)[:, None] * np.take(grad, hit, axis=0))  # ∂/∂c of depth²


@dataclass(frozen=True)
class SelfPairsRef:
    """Candidate self-collision pairs at a reference state: flat sphere indices `i`, `j` (n,),
    reach r_i + r_j (n,), each pair's frame (n,) and slack (gap − reach) / 2 (n,), among the
    spheres of `n_frames` frames. A pair can overlap only once a sphere of its frame moved
    farther than its slack."""

    i: np.ndarray
    j: np.ndarray
    reach: np.ndarray
    frame: np.ndarray
    slack: np.ndarray
    n_frames: int


def self_overlap_np(c: np.ndarray, ref: SelfPairsRef, moved2: np.ndarray
                    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """`sphere_overlap` over `ref`'s candidate pairs at flat centres c (N, 3), and its gradient:
    (value, first and second sphere indices (H,) of the overlapping pairs, the gradient (H, 3)
    to each first sphere; the second's is its negative). `moved2` as in `penetration_np`."""
    frame_moved2 = moved2.reshape(ref.n_frames, -1).max(1)[ref.frame]
    keep = np.flatnonzero((ref.slack < 0) | (ref.slack * ref.slack < frame_moved2))
    i, j, reach = ref.i[keep], ref.j[keep], ref.reach[keep]
    diff = np.take(c, i, axis=0) - np.take(c, j, axis=0)
    gap2 = np.einsum("ki,ki->k", diff, diff)
    hit = np.flatnonzero(gap2 < reach * reach)
    gap = np.sqrt(np.maximum(gap2[hit], 1e-12))
    overlap = reach[hit] - gap
    push = np.take(diff, hit, axis=0) * (overlap / gap)[:, None]
    return float(np.dot(overlap, overlap)), i[hit], j[hit], -2.0 * push


def add_pairs(out: np.ndarray, i: np.ndarray, j: np.ndarray, grad_i: np.ndarray) -> None:
    """Accumulate a pair term's gradient into out (N, 3): grad_i to rows i, −grad_i to rows j."""
    if len(i):
        np.add.at(out, i, grad_i)
        np.add.at(out, j, -grad_i)


