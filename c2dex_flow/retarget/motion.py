"""The solve's motion in each frame's object frame, with its smoothness, as one autograd node.

From the flat parameter x = [u | ω | δ] of `MotionParams` it gives, per frame,

- joints q = lo + (hi − lo) σ(u) (q = u for a joint without finite limits);
- the wrist pose seen from the object, R_oᵀ R_ref exp([ω]×) and R_oᵀ (t_ref + s δ − t_o),
  with the constant products R_oᵀ R_ref and R_oᵀ (t_ref − t_o) formed once;
- L_smooth = Σ_t ‖Δq‖² + ‖ΔR‖²_F + ‖Δt / s‖² on the *world* wrist pose (as `smoothness`).

The solve evaluates this every iteration; in torch it is some forty small operations and
their backwards, in numpy (T ≈ 100) a fraction of that time. The backward is written out.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.autograd.function import once_differentiable

from .expmap import exp_np, omega_grad_np
from .params import MotionParams


class ObjectFrameMotion:
    """`MotionParams` → (q (T, n), wrist rot (T, 3, 3) and transl (T, 3) in each frame's object
    frame, L_smooth ()) for object poses (rot (T, 3, 3), transl (T, 3)), object → world."""

    def __init__(self, params: MotionParams, obj_rot: torch.Tensor, obj_transl: torch.Tensor) -> None:
        self.params = params
        dt = params.x.dtype  # MotionParams keeps its buffers in this dtype
        r_o = obj_rot.detach().to(dt).numpy()
        t_o = obj_transl.detach().to(dt).numpy()
        ref = params.rot_ref.detach().numpy()
        t_ref = params.transl_ref.detach().numpy()
        self.const = {
            "n": params.n_joints, "scale": float(params.transl_scale),
            "lo": params.lo.numpy(), "span": params.span.numpy(),
            "finite": params.finite.numpy(), "ref": ref, "ref_t": ref.transpose(0, 2, 1).copy(),
            "t_ref": t_ref, "r_o": r_o,
            "c_rot": np.matmul(r_o.transpose(0, 2, 1), ref),
            "c_transl": np.einsum("tji,tj->ti", r_o, t_ref - t_o),
        }
        self.const["c_rot_t"] = self.const["c_rot"].transpose(0, 2, 1).copy()

    def __call__(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        return _Motion.apply(self.params.x, self.const)


def _forward(x: np.ndarray, c: dict) -> tuple[tuple[np.ndarray, ...], tuple]:
    n, s = c["n"], c["scale"]
    u, w, d = x[:, :n], x[:, n:n + 3], x[:, n + 3:]
    with np.errstate(over="ignore"):  # σ(u) for large |u| saturates at 0 or 1, as intended
        sig = 1.0 / (1.0 + np.exp(-u))
    q = np.where(c["finite"], c["lo"] + c["span"] * sig, u).astype(x.dtype, copy=False)
    exp, *saved = exp_np(np.ascontiguousarray(w))
    rot_w = np.matmul(c["ref"], exp)
    rot_o = np.matmul(c["c_rot"], exp)
    transl_w = c["t_ref"] + s * d
    transl_o = c["c_transl"] + s * np.einsum("tji,tj->ti", c["r_o"], d)
    T = len(x)
    if T >= 2:
        series = np.concatenate([q, rot_w.reshape(T, 9), transl_w / s], axis=1)
        diff = series[1:] - series[:-1]
        smooth = np.asarray(np.einsum("ij,ij->", diff, diff), x.dtype)
    else:
        diff, smooth = None, np.zeros((), x.dtype)
    return (q, rot_o, transl_o.astype(x.dtype, copy=False), smooth), (sig, w, exp, saved, diff)


def _backward(x: np.ndarray, c: dict, saved: tuple, g_q, g_rot, g_transl, g_smooth) -> np.ndarray:
    n, s, T = c["n"], c["scale"], len(x)
    sig, w, _, exp_saved, diff = saved
    g_series = np.zeros((T, n + 12), x.dtype)
    if diff is not None and g_smooth != 0.0:
        step = diff * (2.0 * g_smooth)
        g_series[1:] += step
        g_series[:-1] -= step
    g_q = g_series[:, :n] + g_q
    g_exp = np.matmul(c["ref_t"], g_series[:, n:n + 9].reshape(T, 3, 3)) + np.matmul(c["c_rot_t"], g_rot)
    g_u = np.where(c["finite"], g_q * c["span"] * sig * (1.0 - sig), g_q)
    g_w = omega_grad_np(w, g_exp, *exp_saved)
    g_d = g_series[:, n + 9:] + s * np.einsum("tij,tj->ti", c["r_o"], g_transl)
    return np.concatenate([g_u, g_w, g_d], axis=1).astype(x.dtype, copy=False)


class _Motion(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, const):  # type: ignore[override]
        xn = x.detach().contiguous().numpy()
        out, saved = _forward(xn, const)
        ctx.numpy = (xn, const, saved)
        return tuple(torch.from_numpy(np.ascontiguousarray(o)) for o in out)

    @staticmethod
    @once_differentiable
    def backward(ctx, g_q, g_rot, g_transl, g_smooth):  # type: ignore[override]
        xn, const, saved = ctx.numpy
        T, n = len(xn), const["n"]
        zeros = {"q": (T, n), "rot": (T, 3, 3), "transl": (T, 3)}
        grads = [np.zeros(zeros[k], xn.dtype) if g is None else g.contiguous().numpy()
                 for k, g in zip(("q", "rot", "transl"), (g_q, g_rot, g_transl), strict=True)]
        gs = 0.0 if g_smooth is None else float(g_smooth)
        return torch.from_numpy(_backward(xn, const, saved, *grads, gs)), None
