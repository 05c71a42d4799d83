"""A dense signed-distance grid of a closed mesh, queried differentiably in torch.

Each grid node stores the exact signed distance ``s`` (positive outside) and the unit gradient
``g`` of the distance field there (the direction from the closest surface point, or the face
normal on the surface). A query point ``p`` in a cell blends the eight corners' first-order
Taylor estimates ``s_c + g_c . (p - x_c)`` with trilinear weights. Unlike plain trilinear
interpolation of ``s`` (error up to 0.87 spacing next to sharp convex edges and corners), this
is exact on planes and outside convex edges and corners, and second-order on smooth surfaces;
the remaining error sits at the kinks of the field (the medial axis, concave edges), where it
stays a fraction of the spacing. Points outside the grid take the value at the nearest grid
point plus their distance to the grid box, so the sign is right everywhere.

The gradient is evaluated analytically in the forward pass (a custom autograd function); the
backward pass only scales it. float32 CPU queries run in a Warp kernel when Warp is installed
(``_warp_sdf``), everything else (float64, other devices) in torch (``_sdf_torch``); both give
the same numbers. Second derivatives are not provided.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
import trimesh
from torch.autograd.function import once_differentiable

from c2dex_flow.geometry import _sdf_torch
from c2dex_flow.geometry.mesh_distance import signed_closest_points, warp_available

if TYPE_CHECKING:  # imported lazily below (Warp is heavy); named here for code fingerprints
    from c2dex_flow.geometry import _warp_sdf  # noqa: F401

GRID_FORMAT_VERSION = 1
QUERY_BACKENDS = ("auto", "warp", "torch")
_CHUNK = 1 << 17  # query points per torch chunk, bounds temporary memory


@dataclass(frozen=True)
class SDFGridConfig:
    """How to build an :class:`SDFGrid`."""

    spacing: float = 0.002
    """Node spacing in metres (grown if the grid would exceed ``max_nodes``)."""
    padding: float = 0.03
    """Margin around the mesh bounding box in metres."""
    max_nodes: int = 4_000_000
    """Upper bound on the number of nodes (10 bytes a node stored, 16 more per queried dtype)."""
    exact_band: float | None = 0.025
    """Nodes within this distance of the surface get exact values; farther ones are blended
    from a coarse exact grid (``coarse_factor`` times the spacing). ``None``: all exact."""
    coarse_factor: int = 4
    backend: str = "auto"
    """Exact distance backend: ``"auto"``, ``"warp"`` or ``"trimesh"`` (see mesh_distance)."""
    sign: str = "auto"
    """Inside test of the warp backend: ``"auto"``, ``"parity"`` or ``"winding"``."""


@dataclass(eq=False)
class SDFGrid:
    """Signed distance (positive outside) and its gradient sampled on a regular grid."""

    origin: np.ndarray
    """(3,) position of node (0, 0, 0), metres."""
    spacing: float
    """Distance between neighbouring nodes, metres."""
    values: np.ndarray
    """(nx, ny, nz) float32 signed distance at the nodes."""
    gradients: np.ndarray
    """(nx, ny, nz, 3) float16 unit gradient of the distance at the nodes."""
    mesh_digest: str = ""
    """Digest of the mesh the grid was built from (empty when unknown)."""
    _tables: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        self.spacing = float(self.spacing)
        self.values = np.ascontiguousarray(self.values, dtype=np.float32)
        self.gradients = np.ascontiguousarray(self.gradients, dtype=np.float16)
        if self.values.ndim != 3 or min(self.values.shape) < 2:
            raise ValueError(
                f"SDF grid values must be (nx, ny, nz) with n >= 2, got {self.values.shape}"
            )
        if self.gradients.shape != (*self.values.shape, 3):
            raise ValueError("SDF grid gradients must have shape values.shape + (3,)")

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_tables"] = {}  # caches (and a recorded Warp launch) are rebuilt on use
        return state

    @property
    def shape(self) -> tuple[int, int, int]:
        """Number of nodes along x, y, z."""
        return tuple(int(n) for n in self.values.shape)

    @property
    def upper(self) -> np.ndarray:
        """(3,) position of the last node."""
        return self.origin + (np.asarray(self.shape) - 1) * self.spacing

    @classmethod
    def build(
        cls, mesh: trimesh.Trimesh, config: SDFGridConfig | None = None, mesh_digest: str = ""
    ) -> SDFGrid:
        """Sample the signed distance of a watertight ``mesh`` on a grid around it.

        Exact within ``config.exact_band`` of the surface; beyond it, the blend of a coarse
        exact grid (error a few millimetres there, sign exact).
        """
        config = config or SDFGridConfig()
        spacing, counts = grid_layout(mesh.bounds, config)
        centre = mesh.bounds.mean(axis=0)
        origin = centre - (counts - 1) * spacing / 2.0
        nodes = _grid_nodes(origin, spacing, counts)
        exact = signed_closest_points(
            mesh, nodes, backend=config.backend, sign=config.sign, max_distance=config.exact_band
        )
        values, gradients = _node_fields(mesh, nodes, exact, spacing)
        far = exact.face < 0
        if far.any():
            coarse = _coarse_grid(mesh, origin, spacing, counts, config)
            points = torch.as_tensor(nodes[far], dtype=torch.float32)
            value, grad = coarse._evaluate(points, _query_backend("auto", points), True)
            grad = grad.numpy().astype(np.float64)
            values[far] = value.numpy()
            gradients[far] = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
        return cls(
            origin=origin,
            spacing=spacing,
            values=values.reshape(*counts),
            gradients=gradients.reshape(*counts, 3),
            mesh_digest=mesh_digest,
        )

    def query(self, points: torch.Tensor, backend: str = "auto") -> torch.Tensor:
        """Signed distance of (..., 3) points; differentiable w.r.t. ``points``.

        ``backend`` is ``"auto"`` (Warp for float32 CPU points when installed, else torch),
        ``"warp"`` or ``"torch"``.
        """
        if not torch.is_tensor(points):
            points = torch.as_tensor(np.asarray(points), dtype=torch.float32)
        if points.shape[-1:] != (3,):
            raise ValueError(f"points must have shape (..., 3), got {tuple(points.shape)}")
        if not points.is_floating_point():
            points = points.to(torch.float32)
        return _GridSDF.apply(points, self, _query_backend(backend, points))

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (P,) and their gradients (P, 3) at (P, 3) points, outside autograd,
        for hand-written backwards that query the same grid many times (float32 points take
        Warp's kernel through a launch recorded once, when Warp is installed)."""
        points = np.asarray(points)
        if points.ndim != 2 or points.shape[-1] != 3:
            raise ValueError(f"points must have shape (P, 3), got {tuple(points.shape)}")
        if not len(points):
            return np.zeros(0, points.dtype), np.zeros((0, 3), points.dtype)
        if points.dtype == np.float32 and warp_available():
            recorded = self._tables.get("recorded")
            if recorded is None or recorded.capacity < len(points):
                from c2dex_flow.geometry._warp_sdf import RecordedQuery

                bounds = (np.asarray(self.shape) - 1) * self.spacing
                recorded = RecordedQuery(self._table(torch.device("cpu"), torch.float32),
                                         tuple(self.origin.tolist()), tuple(bounds.tolist()),
                                         self.spacing, self.shape, max(4096, 2 * len(points)))
                self._tables["recorded"] = recorded
            return recorded(points)
        value, grad = self._evaluate(torch.from_numpy(np.ascontiguousarray(points)), "torch", True)
        return value.numpy(), grad.numpy()

    def save(self, path: str | Path) -> None:
        """Write the grid to an ``.npz`` file."""
        with open(path, "wb") as handle:
            np.savez(
                handle,
                format_version=np.int64(GRID_FORMAT_VERSION),
                origin=self.origin,
                spacing=np.float64(self.spacing),
                values=self.values,
                gradients=self.gradients,
                mesh_digest=np.str_(self.mesh_digest),
            )

    @classmethod
    def load(cls, path: str | Path) -> SDFGrid:
        """Read a grid written by :meth:`save`; a one-line error names a bad file."""
        try:
            with np.load(path, allow_pickle=False) as data:
                version = int(data["format_version"])
                if version != GRID_FORMAT_VERSION:
                    raise ValueError(f"format version {version}, expected {GRID_FORMAT_VERSION}")
                return cls(
                    origin=data["origin"],
                    spacing=float(data["spacing"]),
                    values=data["values"],
                    gradients=data["gradients"],
                    mesh_digest=str(data["mesh_digest"]),
                )
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: no such SDF grid file") from None
        except (KeyError, ValueError, OSError) as exc:
            raise ValueError(f"{path}: not an SDF grid file: {exc}") from None

    def _table(self, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        """(N, 4) rows ``[a, g]`` per node with ``s + g.(p - x) = a + g.(p - origin)``, cached."""
        key = ("rows", str(device), dtype)
        if key not in self._tables:
            counts = np.asarray(self.shape)
            index = np.stack(np.meshgrid(*[np.arange(n) for n in counts], indexing="ij"), -1)
            grads = self.gradients.astype(np.float64)
            offset = self.values - (grads * (index * self.spacing)).sum(-1)
            table = np.concatenate([offset[..., None], grads], axis=-1).reshape(-1, 4)
            self._tables[key] = torch.as_tensor(table, dtype=dtype, device=device).contiguous()
        return self._tables[key]

    def _table_soa(self, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        """The table as (4, N), the layout of the torch evaluator, cached."""
        key = ("columns", str(device), dtype)
        if key not in self._tables:
            self._tables[key] = self._table(device, dtype).T.contiguous()
        return self._tables[key]

    def _evaluate(
        self, points: torch.Tensor, backend: str, need_grad: bool
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Value (P,) and gradient (P,3) or None for (P,3) points, outside autograd."""
        bounds = (np.asarray(self.shape) - 1) * self.spacing
        if backend == "warp":
            from c2dex_flow.geometry import _warp_sdf

            table = self._table(points.device, points.dtype)
            return _warp_sdf.evaluate(
                points.contiguous(),
                table,
                tuple(self.origin.tolist()),
                tuple(bounds.tolist()),
                self.spacing,
                self.shape,
                need_grad,
            )
        origin = torch.as_tensor(self.origin, dtype=points.dtype, device=points.device)
        upper = torch.as_tensor(bounds, dtype=points.dtype, device=points.device)
        table = self._table_soa(points.device, points.dtype)
        values, grads = [points.new_zeros(0)], [points.new_zeros(0, 3)]
        for start in range(0, points.shape[0], _CHUNK):
            local = points[start : start + _CHUNK] - origin
            value, grad = _sdf_torch.evaluate(
                local, table, upper, self.spacing, self.shape, need_grad
            )
            values.append(value)
            grads.append(grad)
        value = torch.cat(values) if len(values) > 2 else values[-1]
        if not need_grad:
            return value, None
        return value, torch.cat(grads) if len(grads) > 2 else grads[-1]


def _grid_nodes(origin: np.ndarray, spacing: float, counts: np.ndarray) -> np.ndarray:
    axes = [origin[i] + spacing * np.arange(counts[i]) for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _node_fields(mesh: trimesh.Trimesh, nodes: np.ndarray, exact, spacing: float):
    """Signed distances (N,) and unit gradients (N,3) at nodes from their closest points."""
    offset = nodes - exact.closest
    length = np.linalg.norm(offset, axis=1, keepdims=True)
    sign = np.where(exact.distance < 0.0, -1.0, 1.0)[:, None]
    on_surface = length < 1e-3 * spacing
    direction = sign * offset / np.where(on_surface, 1.0, length)
    face_normals = np.asarray(mesh.face_normals)[np.maximum(exact.face, 0)]
    return exact.distance.copy(), np.where(on_surface, face_normals, direction)


def _coarse_grid(
    mesh: trimesh.Trimesh,
    origin: np.ndarray,
    spacing: float,
    counts: np.ndarray,
    config: SDFGridConfig,
) -> SDFGrid:
    """An all-exact grid ``coarse_factor`` times coarser over (at least) the same box."""
    step = spacing * max(1, int(config.coarse_factor))
    coarse_counts = np.maximum(np.ceil((counts - 1) * spacing / step).astype(np.int64) + 1, 2)
    nodes = _grid_nodes(origin, step, coarse_counts)
    exact = signed_closest_points(mesh, nodes, backend=config.backend, sign=config.sign)
    values, gradients = _node_fields(mesh, nodes, exact, step)
    return SDFGrid(
        origin=origin,
        spacing=step,
        values=values.reshape(*coarse_counts),
        gradients=gradients.reshape(*coarse_counts, 3),
    )


def grid_layout(bounds: np.ndarray, config: SDFGridConfig) -> tuple[float, np.ndarray]:
    """Spacing and node counts (3,) covering ``bounds`` plus padding within ``max_nodes``."""
    if config.spacing <= 0 or config.padding <= 0:
        raise ValueError("SDF grid spacing and padding must be positive")
    size = np.asarray(bounds[1]) - np.asarray(bounds[0]) + 2.0 * config.padding
    spacing = float(config.spacing)
    while True:
        counts = np.ceil(size / spacing).astype(np.int64) + 1
        total = int(np.prod(counts))
        if total <= config.max_nodes:
            return spacing, counts
        spacing *= max(1.01, (total / config.max_nodes) ** (1.0 / 3.0))


def _query_backend(backend: str, points: torch.Tensor) -> str:
    if backend not in QUERY_BACKENDS:
        raise ValueError(f"unknown SDF query backend {backend!r}; use one of {QUERY_BACKENDS}")
    fits_warp = points.device.type == "cpu" and points.dtype == torch.float32
    if backend == "warp" and not fits_warp:
        raise ValueError("the warp SDF query takes float32 CPU points")
    if backend == "auto":
        return "warp" if fits_warp and warp_available() else "torch"
    return backend


class _GridSDF(torch.autograd.Function):
    """Grid SDF with the gradient computed in the forward pass."""

    @staticmethod
    def forward(ctx, points, grid, backend):  # type: ignore[override]
        need_grad = bool(ctx.needs_input_grad[0])
        value, grad = grid._evaluate(points.detach().reshape(-1, 3), backend, need_grad)
        if need_grad:
            ctx.save_for_backward(grad.reshape(points.shape))
        return value.reshape(points.shape[:-1])

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_output):  # type: ignore[override]
        (grad,) = ctx.saved_tensors
        return grad_output.unsqueeze(-1) * grad, None, None
