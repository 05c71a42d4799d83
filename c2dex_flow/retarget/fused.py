"""Two loss terms of the solve as single autograd nodes with hand-written backwards (the
solve's iteration is dominated by per-operation overhead, not arithmetic).

- `quadratic_form`: Σ_t e_tᵀ H_t e_t, e = x − ref, for symmetric H; the backward reuses H e
  (2 H e · g).
- `sphere_overlap`: Σ relu(r_ij − ‖c_i − c_j‖)² over sphere pairs; only overlapping pairs
  carry a gradient, −2 o (c_i − c_j)/‖c_i − c_j‖ to c_i and its negative to c_j.
- `penetration`: Σ relu(r − φ(c))² over the spheres near an object, querying the SDF only
  for those that moved farther than their clearance since a reference (`PenetrationRef`);
  the gradient is −2 relu(r − φ) ∇φ. In numpy: a dozen array operations, one SDF query.
- `link_points`: points rigidly attached to links, R_l o_p + t_l, as one dense product of the
  (3T, 4L) link transforms with a constant (4L, P) map, returned as two contiguous blocks.
- `self_overlap`: `sphere_overlap` over candidate pairs, checking only those whose frame's
  spheres moved more than the pair's slack since a reference (`SelfPairsRef`), in numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.autograd.function import once_differentiable


class _Quadratic(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, ref, h):  # type: ignore[override]
        e = x.detach().numpy() - ref  # numpy: the few small operations cost less than torch's
        he = np.matmul(h, e)
        ctx.he = he
        return torch.as_tensor(np.einsum("tmc,tmc->", e, he), dtype=x.dtype)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        return torch.from_numpy(ctx.he * (2.0 * float(grad))), None, None


def quadratic_form(x: torch.Tensor, h: torch.Tensor, ref: torch.Tensor | None = None) -> torch.Tensor:
    """Σ_t e_tᵀ H_t e_t summed over the last axis too, e = x − ref: x (T, M, C) (CPU), ref
    (T, M, C) or None (zero) and H (T, M, M) symmetric, both constant (no gradient to them)."""
    r = np.zeros((), x.detach().numpy().dtype) if ref is None else ref.detach().numpy()
    return _Quadratic.apply(x, r, h.detach().numpy())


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
    (N, 3) centres, their centres then (K, 3), their reach r + margin (K,) and clearance
    (φ − reach) / `PENE_SAFETY` (K,). Since φ is 1-Lipschitz, a sphere can reach the surface
    only after moving farther than (φ − reach); the safety factor covers the grid's blend."""

    near: np.ndarray
    centres: np.ndarray
    reach: np.ndarray
    clearance: np.ndarray
    grid: object  # geometry.sdf.SDFGrid (its `evaluate`)
    n_points: int


class _Penetration(torch.autograd.Function):
    @staticmethod
    def forward(ctx, centres, ref):  # type: ignore[override]
        pts = centres.detach().numpy()[ref.near]
        moved = np.sqrt(np.einsum("ki,ki->k", pts - ref.centres, pts - ref.centres))
        keep = np.flatnonzero(ref.clearance < moved)
        ctx.n_points, ctx.dtype = centres.shape[0], centres.dtype
        ctx.index = ctx.push = None
        if not len(keep):
            return centres.new_zeros(())
        phi, grad = ref.grid.evaluate(pts[keep])
        depth = ref.reach[keep] - phi
        hit = np.flatnonzero(depth > 0.0)
        depth = depth[hit]
        ctx.index = ref.near[keep[hit]]
        ctx.push = (-2.0 * depth)[:, None] * grad[hit]  # ∂/∂c of depth², per hit
        return torch.as_tensor(np.dot(depth, depth), dtype=centres.dtype)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        out = np.zeros((ctx.n_points, 3), np.dtype(str(ctx.dtype).removeprefix("torch.")))
        if ctx.index is not None:
            out[ctx.index] = ctx.push * float(grad)  # each sphere of each frame at most once
        return torch.from_numpy(out), None


def penetration(centres: torch.Tensor, ref: PenetrationRef) -> torch.Tensor:
    """Σ relu(reach − φ(c))² over `ref`'s near spheres among flat centres (N, 3), skipping
    those that cannot have reached the surface since `ref` (exact for a 1-Lipschitz φ)."""
    return _Penetration.apply(centres, ref)


@dataclass(frozen=True)
class SelfPairsRef:
    """Candidate self-collision pairs at a reference state: flat sphere indices `i`, `j` (n,),
    reach r_i + r_j (n,), each pair's frame (n,) and slack (gap − reach) / 2 (n,), and the flat
    centres then (N, 3) of `n_frames` frames. A pair can overlap only once a sphere of its
    frame moved farther than its slack."""

    i: np.ndarray
    j: np.ndarray
    reach: np.ndarray
    frame: np.ndarray
    slack: np.ndarray
    centres: np.ndarray
    n_frames: int


class _SelfOverlap(torch.autograd.Function):
    @staticmethod
    def forward(ctx, centres, ref):  # type: ignore[override]
        c = centres.detach().numpy()
        step = c - ref.centres
        moved = np.sqrt(np.einsum("ki,ki->k", step, step)).reshape(ref.n_frames, -1).max(1)
        keep = np.flatnonzero(ref.slack < moved[ref.frame])
        ctx.n_points, ctx.dtype, ctx.i = centres.shape[0], centres.dtype, None
        if len(keep):
            i, j, reach = ref.i[keep], ref.j[keep], ref.reach[keep]
            diff = c[i] - c[j]
            gap2 = np.einsum("ki,ki->k", diff, diff)
            hit = np.flatnonzero(gap2 < reach * reach)
            if len(hit):
                gap = np.sqrt(np.maximum(gap2[hit], 1e-12))
                overlap = reach[hit] - gap
                ctx.i, ctx.j = i[hit], j[hit]
                ctx.push = diff[hit] * (overlap / gap)[:, None]
                return torch.as_tensor(np.dot(overlap, overlap), dtype=centres.dtype)
        return centres.new_zeros(())

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        out = np.zeros((ctx.n_points, 3), np.dtype(str(ctx.dtype).removeprefix("torch.")))
        if ctx.i is not None:
            step = ctx.push * (-2.0 * float(grad))
            np.add.at(out, ctx.i, step)
            np.add.at(out, ctx.j, -step)
        return torch.from_numpy(out), None


def self_overlap(centres: torch.Tensor, ref: SelfPairsRef) -> torch.Tensor:
    """Σ relu(reach − ‖c_i − c_j‖)² over `ref`'s candidate pairs among flat centres (N, 3),
    checking only the pairs whose frame moved more than their slack (exact)."""
    return _SelfOverlap.apply(centres, ref)


class _LinkPoints(torch.autograd.Function):
    @staticmethod
    def forward(ctx, rot, transl, point_map, split):  # type: ignore[override]
        T, L = rot.shape[0], rot.shape[1]
        links = torch.cat([rot, transl[..., None]], dim=-1).transpose(1, 2).reshape(T * 3, 4 * L)
        posed = (links @ point_map).reshape(T, 3, -1).transpose(1, 2)
        ctx.save_for_backward(point_map)
        ctx.shape, ctx.split = (T, L), split
        return posed[:, :split].contiguous(), posed[:, split:].contiguous()

    @staticmethod
    @once_differentiable
    def backward(ctx, g_first, g_rest):  # type: ignore[override]
        (point_map,) = ctx.saved_tensors
        T, L = ctx.shape
        g = point_map.new_zeros(T, 3, point_map.shape[1])
        if g_first is not None:
            g[:, :, :ctx.split] = g_first.transpose(1, 2)
        if g_rest is not None:
            g[:, :, ctx.split:] = g_rest.transpose(1, 2)
        g_links = (g.reshape(T * 3, -1) @ point_map.T).reshape(T, 3, L, 4).transpose(1, 2)
        return g_links[..., :3], g_links[..., 3], None, None


def link_points(rot: torch.Tensor, transl: torch.Tensor, point_map: torch.Tensor,
                split: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Points (T, P, 3) of link frames rot (T, L, 3, 3), transl (T, L, 3) and a constant
    (4L, P) map whose column p holds point p's offset and a 1 in its link's four rows, as
    the blocks of points [:split] and [split:], each contiguous."""
    return _LinkPoints.apply(rot, transl, point_map, split)
