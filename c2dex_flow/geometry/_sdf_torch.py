"""Torch evaluator of the grid SDF query (any device and float dtype; see ``sdf``)."""

from __future__ import annotations

import torch


def evaluate(
    local: torch.Tensor,
    table: torch.Tensor,
    bounds: torch.Tensor,
    spacing: float,
    shape: tuple[int, int, int],
    need_grad: bool,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Value (P,) and gradient (P,3) (or None) at (P,3) points relative to the grid origin.

    ``table`` is (4, N): per node ``[a, g]`` with the corner estimate ``a + g . p``. The eight
    corners are gathered corner-major as (4, 2, 2, 2, P) so that every blend step works on long
    contiguous rows. With ``h = [1, p]`` the value is the trilinear blend of the rows dotted with
    ``h``; the derivative adds the blend of the rows' axis differences dotted with ``h``.
    """
    count = local.shape[0]
    inner = torch.minimum(torch.clamp(local, min=0.0), bounds)
    outside = local - inner
    cells = inner / spacing
    cell_max = torch.tensor([n - 2 for n in shape], dtype=local.dtype, device=local.device)
    start = torch.minimum(cells.floor(), cell_max)
    frac = (cells - start).T.contiguous()  # (3, P)
    start = start.long()
    ny, nz = shape[1], shape[2]
    base = (start[:, 0] * ny + start[:, 1]) * nz + start[:, 2]
    corners = torch.tensor(
        [(dx * ny + dy) * nz + dz for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)],
        device=local.device,
    )
    index = (corners[:, None] + base[None, :]).reshape(-1)
    cell = torch.index_select(table, 1, index).view(4, 2, 2, 2, count).permute(1, 2, 3, 0, 4)
    tx, ty, tz = frac[0], frac[1], frac[2]
    along_z = torch.lerp(cell[:, :, 0], cell[:, :, 1], tz)  # (2, 2, 4, P)
    along_y = torch.lerp(along_z[:, 0], along_z[:, 1], ty)  # (2, 4, P)
    blended = torch.lerp(along_y[0], along_y[1], tx)  # (4, P)
    point = inner.T
    distance_out = outside.square().sum(-1).sqrt()
    value = blended[0] + (blended[1:] * point).sum(0) + distance_out
    if not need_grad:
        return value, None
    step_z = cell[:, :, 1] - cell[:, :, 0]
    step_z = torch.lerp(step_z[:, 0], step_z[:, 1], ty)
    steps = torch.stack(
        [
            along_y[1] - along_y[0],
            torch.lerp(along_z[0, 1] - along_z[0, 0], along_z[1, 1] - along_z[1, 0], tx),
            torch.lerp(step_z[0], step_z[1], tx),
        ]
    )  # (3, 4, P)
    slope = steps[:, 0] + (steps[:, 1:] * point[None]).sum(1)  # (3, P)
    grad = (blended[1:] + slope / spacing).T
    grad = torch.where(outside != 0.0, outside / distance_out.clamp_min(1e-30)[:, None], grad)
    return value, grad
