"""The optimised quantities of a robot motion: joints inside their limits by construction,
and the wrist pose as an offset from a reference pose."""

from __future__ import annotations

import numpy as np
import torch

from .expmap import ref_exp

EPS = 1e-4  # how close to a limit a joint may start (sigmoid saturation)


class MotionParams(torch.nn.Module):
    """q = lo + (hi − lo) · sigmoid(u) per joint with finite limits (q = u otherwise), so no
    step ever leaves the limits; wrist rot = R_ref · exp(ω), transl = t_ref + s · δ."""

    def __init__(self, limits: torch.Tensor, q0: torch.Tensor, rot_ref: torch.Tensor,
                 transl_ref: torch.Tensor, transl_scale: float = 0.05) -> None:
        super().__init__()
        dt = rot_ref.dtype
        lo, hi = limits[:, 0].to(dt), limits[:, 1].to(dt)
        finite = torch.isfinite(lo) & torch.isfinite(hi) & (hi > lo)
        self.register_buffer("finite", finite)
        self.all_finite = bool(finite.all())
        self.register_buffer("lo", torch.where(finite, lo, torch.zeros_like(lo)))
        self.register_buffer("span", torch.where(finite, hi - lo, torch.ones_like(lo)))
        self.register_buffer("rot_ref", rot_ref)
        self.register_buffer("transl_ref", transl_ref)
        self.transl_scale = transl_scale
        u = self.inverse(q0.to(dt)).expand(rot_ref.shape[0], -1)
        self.n_joints = u.shape[1]
        # one parameter (T, n + 6) = [u | ω | δ]: the optimiser steps one tensor, not three
        self.x = torch.nn.Parameter(torch.cat([u, u.new_zeros(len(u), 6)], dim=1))

    @property
    def u(self) -> torch.Tensor:
        """Joint parameters (T, n), a view of `x`."""
        return self.x[:, :self.n_joints]

    @property
    def omega(self) -> torch.Tensor:
        """Wrist rotation offsets ω (T, 3), a view of `x`."""
        return self.x[:, self.n_joints:self.n_joints + 3]

    @property
    def delta(self) -> torch.Tensor:
        """Wrist translation parameters δ (T, 3), a view of `x`."""
        return self.x[:, self.n_joints + 3:]

    def inverse(self, q: torch.Tensor) -> torch.Tensor:
        """The parameter u of joint values q (clamped EPS inside the limits)."""
        s = ((q - self.lo) / self.span).clamp(EPS, 1 - EPS)
        return torch.where(self.finite, torch.logit(s), q)

    def joints(self) -> torch.Tensor:
        q = torch.addcmul(self.lo, self.span, torch.sigmoid(self.u))
        return q if self.all_finite else torch.where(self.finite, q, self.u)

    def wrist(self) -> tuple[torch.Tensor, torch.Tensor]:
        """R_ref · exp(ω) (one autograd node, `expmap.ref_exp`) and t_ref + s · δ."""
        return ref_exp(self.rot_ref, self.omega), torch.add(self.transl_ref, self.delta,
                                                              alpha=self.transl_scale)

    def forward(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(q (T, n), wrist rot (T, 3, 3), wrist transl (T, 3))."""
        return (self.joints(), *self.wrist())


def interpolate_frames(values: np.ndarray, frames: np.ndarray, n_frames: int) -> np.ndarray:
    """Linear interpolation of per-keyframe values (K, …) at `frames` (K,) to all frames."""
    flat = values.reshape(len(frames), -1)
    t = np.arange(n_frames)
    out = np.stack([np.interp(t, frames, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    return out.reshape(n_frames, *values.shape[1:])
