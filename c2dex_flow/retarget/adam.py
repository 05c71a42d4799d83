"""Adam (Kingma & Ba 2015) on one flat parameter in numpy, with an exponential learning-rate
decay: the update of `torch.optim.Adam` (bias-corrected moments, ε outside the square root),
minus its per-step Python bookkeeping, which on the solve's ~1,500 numbers costs more than
the arithmetic."""

from __future__ import annotations

import numpy as np
import torch


class FlatAdam:
    """Adam steps on the leaf tensor `param` (CPU) from its `.grad`; the learning rate decays
    from `lr` by `gamma` per step (lr · gammaᵗ at step t, counting from 0)."""

    def __init__(self, param: torch.Tensor, lr: float, gamma: float = 1.0,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.param, self.lr, self.gamma, self.betas, self.eps = param, lr, gamma, betas, eps
        x = param.detach().numpy()
        self.m, self.v = np.zeros_like(x), np.zeros_like(x)
        self.t = 0

    def zero_grad(self) -> None:
        self.param.grad = None

    def step(self) -> None:
        b1, b2 = self.betas
        g = self.param.grad.numpy()
        lr = self.lr * self.gamma ** self.t
        self.t += 1
        self.m *= b1
        self.m += (1.0 - b1) * g
        self.v *= b2
        self.v += (1.0 - b2) * (g * g)
        denom = np.sqrt(self.v) / np.sqrt(1.0 - b2 ** self.t) + self.eps
        x = self.param.detach().numpy()  # shares the parameter's memory
        x -= (lr / (1.0 - b1 ** self.t)) * (self.m / denom)
