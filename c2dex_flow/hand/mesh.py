"""Mesh helpers: area-weighted vertex normals and outward face orientation.

Per-frame vertex arrays are planar, (3, V, B): one contiguous (V, B) plane per axis, so that
gathering face corners and scattering back to vertices move whole rows and the arithmetic
runs on contiguous memory.
"""

from __future__ import annotations

import warnings

import torch


def cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Cross product of planar (3, ...) arrays."""
    return torch.stack(
        (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    )


def face_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(3, V, ...) vertices, (F, 3) faces -> (3, F, ...) normals scaled by twice the area."""
    a, b, c = (vertices.index_select(1, faces[:, k]) for k in range(3))
    return cross(b - a, c - a)


class VertexNormals:
    """Area-weighted unit vertex normals of a fixed triangle list, for planar (3, V, B) vertices.

    Edge differences and the sums over each vertex's faces are products with sparse incidence
    matrices, built once per dtype and device; the backward is hand-written (differentiable
    once).
    """

    def __init__(self, faces: torch.Tensor, num_vertices: int, eps: float = 1e-12) -> None:
        self.faces = faces.detach().to("cpu", torch.int64)
        self.num_vertices = num_vertices
        self.eps = eps
        self._cache: dict[tuple, tuple[torch.Tensor, ...]] = {}

    def __call__(self, vertices: torch.Tensor) -> torch.Tensor:
        return _VertexNormals.apply(
            vertices, self.matrices(vertices.dtype, vertices.device), self.eps
        )

    def matrices(self, dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, ...]:
        """Sparse CSR (edge1, edge2, face_sum, vertex_sum, edge1^T, edge2^T); edge_k (F, V) maps
        vertices to the face's corner k minus corner 0, face_sum (F, V) sums a face's corners,
        vertex_sum (V, F) sums a vertex's faces."""
        key = (dtype, device)
        if key not in self._cache:
            f, v = self.faces, self.num_vertices
            rows = torch.arange(len(f))
            ones = torch.ones(len(f), dtype=dtype)

            def csr(r, c, values, shape):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # "sparse CSR support is in beta"
                    m = torch.sparse_coo_tensor(torch.stack((r, c)), values, shape).coalesce()
                    return m.to_sparse_csr().to(device)

            two = torch.cat((rows, rows))
            edge1 = csr(two, torch.cat((f[:, 1], f[:, 0])), torch.cat((ones, -ones)), (len(f), v))
            edge2 = csr(two, torch.cat((f[:, 2], f[:, 0])), torch.cat((ones, -ones)), (len(f), v))
            three = torch.cat((rows, rows, rows))
            corner = f.T.reshape(-1)
            face_sum = csr(three, corner, torch.cat((ones, ones, ones)), (len(f), v))
            vertex_sum = csr(corner, three, torch.cat((ones, ones, ones)), (v, len(f)))
            edge1_t = csr(torch.cat((f[:, 1], f[:, 0])), two, torch.cat((ones, -ones)), (v, len(f)))
            edge2_t = csr(torch.cat((f[:, 2], f[:, 0])), two, torch.cat((ones, -ones)), (v, len(f)))
            self._cache[key] = (edge1, edge2, face_sum, vertex_sum, edge1_t, edge2_t)
        return self._cache[key]


def _cross_planes(a, b) -> list[torch.Tensor]:
    """Cross product of two triples of coordinate planes, as a list of three planes."""
    out = []
    for i, j in ((1, 2), (2, 0), (0, 1)):
        c = a[i] * b[j]
        out.append(c.addcmul_(a[j], b[i], value=-1.0))
    return out


class _VertexNormals(torch.autograd.Function):
    @staticmethod
    def forward(ctx, vertices: torch.Tensor, matrices: tuple, eps: float) -> torch.Tensor:
        edge1, edge2, _, vertex_sum, _, _ = matrices
        e1 = [edge1 @ plane for plane in vertices]
        e2 = [edge2 @ plane for plane in vertices]
        summed = [vertex_sum @ plane for plane in _cross_planes(e1, e2)]
        norm = sum(plane * plane for plane in summed).sqrt_().clamp_min_(eps)
        normals = torch.empty_like(vertices)
        for k in range(3):
            torch.div(summed[k], norm, out=normals[k])
        ctx.matrices = matrices
        ctx.save_for_backward(*e1, *e2, normals, norm)
        return normals

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad: torch.Tensor):
        saved = ctx.saved_tensors
        e1, e2, normals, norm = saved[:3], saved[3:6], saved[6], saved[7]
        _, _, face_sum, _, edge1_t, edge2_t = ctx.matrices
        along = sum(n * g for n, g in zip(normals, grad, strict=True))
        g_face = [face_sum @ ((g - n * along) / norm) for n, g in zip(normals, grad, strict=True)]
        # g . (e1 x e2) has gradient e2 x g along e1 and g x e1 along e2
        g_e1, g_e2 = _cross_planes(e2, g_face), _cross_planes(g_face, e1)
        g_vertices = torch.empty_like(grad)
        for k in range(3):
            torch.add(edge1_t @ g_e1[k], edge2_t @ g_e2[k], out=g_vertices[k])
        return g_vertices, None, None


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(3, V, B) planar vertices -> (3, V, B) unit normals (builds the operator each call)."""
    return VertexNormals(faces, vertices.shape[1])(vertices)


def outward_faces(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """``faces`` with its winding reversed if its normals point mostly inward ((V, 3) vertices).

    The test is the sign of the summed flux of face normals through the mesh's centroid, which
    is the signed volume for a closed mesh and stays reliable for a mesh with a small opening
    such as the wrist cut of a hand.
    """
    planar = vertices.T
    fn = face_normals(planar, faces)
    centres = planar[:, faces].mean(dim=-1)
    flux = ((centres - planar.mean(dim=1, keepdim=True)) * fn).sum()
    return faces if flux >= 0 else faces[:, [0, 2, 1]]
