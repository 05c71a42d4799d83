"""R_ref · exp([ω]×) for a batch of wrist offsets, with a hand-written backward.

The same Rodrigues formula as `hand.rotation.axis_angle_to_matrix` (R = I + a K + b K²,
a = sin θ/θ, b = (1 − cos θ)/θ², Taylor series below θ² = 1e-6), in one autograd node instead
of about forty: the solve evaluates it every iteration. With G = R_refᵀ ∂L/∂R and s = θ²,

    ∂L/∂ω = 2ω (a'(s)⟨G, K⟩ + b'(s)⟨G, K²⟩) + a·vee(G − Gᵀ) + b ((G + Gᵀ) ω − 2 tr(G) ω)

(K² = ωωᵀ − θ² I; vee(M) = (M₃₂, M₁₃, M₂₁)).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.autograd.function import once_differentiable

SMALL = 1e-6  # θ² below which a, b and their derivatives use Taylor series


def _series(theta2: torch.Tensor) -> tuple[torch.Tensor, ...]:
    return (1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0, 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0,
            -1.0 / 6.0 + theta2 / 60.0, -1.0 / 24.0 + theta2 / 360.0)


def _closed(theta2: torch.Tensor) -> tuple[torch.Tensor, ...]:
    t = theta2.sqrt()
    sin, cos = t.sin(), t.cos()
    one_cos = 1.0 - cos
    return (sin / t, one_cos / theta2, (t * cos - sin) / (2.0 * theta2 * t),
            (t * sin - 2.0 * one_cos) / (2.0 * theta2 * theta2))


def _coefficients(theta2: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """a, b, da/ds, db/ds at s = θ² (…,); one branch when every angle is on the same side."""
    small = theta2 < SMALL
    n_small = int(small.sum())
    if n_small == 0:
        return _closed(theta2)
    if n_small == small.numel():
        return _series(theta2)
    closed = _closed(torch.where(small, torch.ones_like(theta2), theta2))
    return tuple(torch.where(small, x, y) for x, y in zip(_series(theta2), closed, strict=True))


def _skew(v: torch.Tensor) -> torch.Tensor:
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack((zero, -z, y, z, zero, -x, -y, x, zero), dim=-1).reshape(*v.shape[:-1], 3, 3)


def exp_np(w: np.ndarray) -> tuple[np.ndarray, ...]:
    """exp([ω]×) (T, 3, 3) of ω (T, 3) and what its backward (`omega_grad_np`) needs, in
    numpy (a few dozen tiny operations: numpy's per-call cost is a fraction of torch's)."""
    theta2 = np.einsum("ti,ti->t", w, w)
    small = theta2 < SMALL
    s = np.where(small, 1.0, theta2).astype(w.dtype)
    t = np.sqrt(s)
    sin, cos = np.sin(t), np.cos(t)
    one_cos = 1.0 - cos
    a = np.where(small, 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0, sin / t)
    b = np.where(small, 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0, one_cos / s)
    da = np.where(small, -1.0 / 6.0 + theta2 / 60.0, (t * cos - sin) / (2.0 * s * t))
    db = np.where(small, -1.0 / 24.0 + theta2 / 360.0, (t * sin - 2.0 * one_cos) / (2.0 * s * s))
    k = np.zeros((len(w), 3, 3), w.dtype)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    k2 = w[:, :, None] * w[:, None, :]
    k2[:, [0, 1, 2], [0, 1, 2]] -= theta2[:, None]
    exp = a[:, None, None] * k + b[:, None, None] * k2
    exp[:, [0, 1, 2], [0, 1, 2]] += 1.0
    return exp.astype(w.dtype, copy=False), k, k2, a, b, da, db


def omega_grad_np(w: np.ndarray, g: np.ndarray, k, k2, a, b, da, db) -> np.ndarray:
    """∂L/∂ω (T, 3) from g = ∂L/∂exp([ω]×) (T, 3, 3) and `exp_np`'s saved values."""
    gk = np.einsum("tij,tij->t", g, k)
    gk2 = np.einsum("tij,tij->t", g, k2)
    vee = np.stack((g[:, 2, 1] - g[:, 1, 2], g[:, 0, 2] - g[:, 2, 0], g[:, 1, 0] - g[:, 0, 1]), -1)
    sym_w = np.einsum("tij,tj->ti", g + g.transpose(0, 2, 1), w)
    trace = np.einsum("tii->t", g)
    out = (2.0 * (da * gk + db * gk2))[:, None] * w + a[:, None] * vee \
        + b[:, None] * (sym_w - 2.0 * trace[:, None] * w)
    return out.astype(w.dtype, copy=False)


class _RefExp(torch.autograd.Function):
    @staticmethod
    def forward(ctx, rot_ref, omega):  # type: ignore[override]
        if omega.device.type == "cpu" and omega.dim() == 2:
            ref, w = rot_ref.contiguous().numpy(), omega.detach().contiguous().numpy()
            exp, *saved = exp_np(w)
            ctx.numpy = (ref, w, *saved)
            return torch.from_numpy(np.matmul(ref, exp))
        theta2 = (omega * omega).sum(-1)
        a, b, da, db = _coefficients(theta2)
        k = _skew(omega)
        k2 = k @ k
        eye = torch.eye(3, dtype=omega.dtype, device=omega.device)
        exp = torch.addcmul(torch.addcmul(eye, a[..., None, None], k), b[..., None, None], k2)
        ctx.numpy = None
        ctx.save_for_backward(rot_ref, omega, k, k2, a, b, da, db)
        return rot_ref @ exp

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        if ctx.numpy is not None:
            ref, w, *saved = ctx.numpy
            g = np.matmul(ref.transpose(0, 2, 1), grad.contiguous().numpy())
            return None, torch.from_numpy(omega_grad_np(w, g, *saved))
        rot_ref, omega, k, k2, a, b, da, db = ctx.saved_tensors
        g = rot_ref.transpose(-1, -2) @ grad  # ∂L/∂exp
        gk = (g * k).sum((-1, -2))
        gk2 = (g * k2).sum((-1, -2))
        anti = g - g.transpose(-1, -2)
        vee = torch.stack((anti[..., 2, 1], anti[..., 0, 2], anti[..., 1, 0]), dim=-1)
        sym_w = ((g + g.transpose(-1, -2)) @ omega[..., None])[..., 0]
        trace = g.diagonal(dim1=-2, dim2=-1).sum(-1)
        d_omega = (2.0 * (da * gk + db * gk2))[..., None] * omega + a[..., None] * vee \
            + b[..., None] * (sym_w - 2.0 * trace[..., None] * omega)
        return None, d_omega


def ref_exp(rot_ref: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """R_ref (…, 3, 3) · exp([ω]×) for ω (…, 3); the gradient flows to ω only (R_ref is a
    constant reference)."""
    return _RefExp.apply(rot_ref.detach(), omega)
