"""Two loss terms of the solve as single autograd nodes with hand-written backwards (the
solve's iteration is dominated by per-operation overhead, not arithmetic).

- `quadratic_form`: Σ_t e_tᵀ H_t e_t for symmetric H; the backward reuses H e (2 H e · g).
- `sphere_overlap`: Σ relu(r_ij − ‖c_i − c_j‖)² over sphere pairs; only overlapping pairs
  carry a gradient, −2 o (c_i − c_j)/‖c_i − c_j‖ to c_i and its negative to c_j.
"""

from __future__ import annotations

import torch
from torch.autograd.function import once_differentiable


class _Quadratic(torch.autograd.Function):
    @staticmethod
    def forward(ctx, e, h):  # type: ignore[override]
        he = h @ e
        ctx.save_for_backward(he)
        return (e * he).sum()

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        (he,) = ctx.saved_tensors
        return he * (2.0 * grad), None


def quadratic_form(e: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """Σ_t e_tᵀ H_t e_t summed over the last axis too: e (T, M, C), H (T, M, M) symmetric and
    constant (no gradient to it)."""
    return _Quadratic.apply(e, h.detach())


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
