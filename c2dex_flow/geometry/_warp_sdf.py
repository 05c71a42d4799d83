"""Warp CPU kernel of the grid SDF query (the fast path of :mod:`c2dex_flow.geometry.sdf`).

Same arithmetic as ``sdf._evaluate_torch``: blend the eight corner Taylor estimates
``a + g . p`` with trilinear weights, differentiate the blend analytically, and continue
outside the grid box with the distance to it. One thread of C++ per call, float32 only.
"""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

from c2dex_flow.geometry._warp_runtime import quiet_warp

wp.set_module_options({"enable_backward": False})


@wp.func
def _corner_weight(t: float, upper: int) -> wp.vec2:
    """Trilinear weight of a corner along one axis and its derivative w.r.t. ``t``."""
    if upper == 1:
        return wp.vec2(t, 1.0)
    return wp.vec2(1.0 - t, -1.0)


@wp.kernel
def _grid_sdf(
    points: wp.array(dtype=wp.vec3),
    table: wp.array2d(dtype=float),
    origin: wp.vec3,
    bounds: wp.vec3,
    spacing: float,
    ny: int,
    nz: int,
    cell_max: wp.vec3i,
    need_grad: int,
    value: wp.array(dtype=float),
    grad: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    q = points[i] - origin
    inner = wp.vec3(
        wp.clamp(q[0], 0.0, bounds[0]),
        wp.clamp(q[1], 0.0, bounds[1]),
        wp.clamp(q[2], 0.0, bounds[2]),
    )
    outside = q - inner
    u = inner / spacing
    ix = wp.min(int(wp.floor(u[0])), cell_max[0])
    iy = wp.min(int(wp.floor(u[1])), cell_max[1])
    iz = wp.min(int(wp.floor(u[2])), cell_max[2])
    tx = u[0] - float(ix)
    ty = u[1] - float(iy)
    tz = u[2] - float(iz)
    total = wp.float32(0.0)
    slope = wp.vec3(0.0, 0.0, 0.0)
    for corner in range(8):
        dx = (corner >> 2) & 1
        dy = (corner >> 1) & 1
        dz = corner & 1
        row = ((ix + dx) * ny + (iy + dy)) * nz + (iz + dz)
        normal = wp.vec3(table[row, 1], table[row, 2], table[row, 3])
        estimate = table[row, 0] + wp.dot(normal, inner)
        wx = _corner_weight(tx, dx)
        wy = _corner_weight(ty, dy)
        wz = _corner_weight(tz, dz)
        weight = wx[0] * wy[0] * wz[0]
        total += weight * estimate
        if need_grad != 0:
            dweight = wp.vec3(wx[1] * wy[0] * wz[0], wx[0] * wy[1] * wz[0], wx[0] * wy[0] * wz[1])
            slope += weight * normal + dweight * (estimate / spacing)
    distance_out = wp.length(outside)
    value[i] = total + distance_out
    if need_grad != 0:
        for k in range(3):
            if outside[k] != 0.0:
                slope[k] = outside[k] / distance_out
        grad[i] = slope


def _arguments(points, table, origin, bounds, spacing, shape, need_grad, value, grad) -> dict:
    """The kernel's `inputs` and `outputs` over torch tensors (shared by both launches)."""
    return {
        "inputs": [
            wp.from_torch(points, dtype=wp.vec3),
            wp.from_torch(table),
            wp.vec3(*origin),
            wp.vec3(*bounds),
            float(spacing),
            int(shape[1]),
            int(shape[2]),
            wp.vec3i(shape[0] - 2, shape[1] - 2, shape[2] - 2),
            int(need_grad),
        ],
        "outputs": [wp.from_torch(value), wp.from_torch(grad, dtype=wp.vec3)],
    }


def evaluate(
    points: torch.Tensor,
    table: torch.Tensor,
    origin: tuple[float, float, float],
    bounds: tuple[float, float, float],
    spacing: float,
    shape: tuple[int, int, int],
    need_grad: bool,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Value (P,) and gradient (P,3) (or None) for contiguous float32 CPU points (P,3)."""
    count = points.shape[0]
    value = torch.empty(count, dtype=torch.float32)
    grad = torch.empty((count if need_grad else 1, 3), dtype=torch.float32)
    with quiet_warp():
        wp.launch(_grid_sdf, dim=count, device="cpu",
                  **_arguments(points, table, origin, bounds, spacing, shape, need_grad, value, grad))
    return value, (grad if need_grad else None)


class RecordedQuery:
    """The kernel launch recorded once over fixed buffers, for a grid queried many times (the
    retargeting solve, every iteration): a call copies the points in, sets the launch size
    and runs it, skipping the per-launch argument packing (about 0.2 ms of a 0.3 ms query of
    ~2,000 points). Values and gradients are returned as new arrays."""

    def __init__(self, table: torch.Tensor, origin, bounds, spacing: float, shape, capacity: int) -> None:
        self.capacity = capacity
        self.points = torch.zeros(capacity, 3, dtype=torch.float32)
        self.value = torch.zeros(capacity, dtype=torch.float32)
        self.grad = torch.zeros(capacity, 3, dtype=torch.float32)
        self._table = table  # the launch reads it: keep it alive
        with quiet_warp():
            self.launch = wp.launch(_grid_sdf, dim=capacity, device="cpu", record_cmd=True,
                                    **_arguments(self.points, table, origin, bounds, spacing, shape,
                                                 True, self.value, self.grad))
        self._np = (self.points.numpy(), self.value.numpy(), self.grad.numpy())

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values (P,) and gradients (P, 3) at (P, 3) float32 points, P ≤ capacity."""
        count = len(points)
        pts, value, grad = self._np
        pts[:count] = points
        self.launch.set_dim(count)
        self.launch.launch()
        return value[:count].copy(), grad[:count].copy()
