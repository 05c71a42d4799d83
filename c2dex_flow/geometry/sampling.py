"""Seeded, area-uniform surface samples of a triangle mesh with outward face normals."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import trimesh


class SurfaceSamples(NamedTuple):
    """Surface points (n,3) and the outward unit normals (n,3) of the faces they lie on."""

    points: np.ndarray
    normals: np.ndarray


def sample_surface(
    mesh: trimesh.Trimesh, count: int, seed: int = 0, *, return_faces: bool = False
) -> SurfaceSamples | tuple[SurfaceSamples, np.ndarray]:
    """Draw ``count`` points uniformly by area; the same ``seed`` gives the same samples.

    Uses ``numpy.random.default_rng(seed)`` only, so the result does not depend on global
    random state or on trimesh's sampler. With ``return_faces`` the face index of every sample
    is returned as well.
    """
    if count < 0:
        raise ValueError(f"sample count must be >= 0, got {count}")
    rng = np.random.default_rng(seed)
    triangles = np.asarray(mesh.triangles, dtype=np.float64)
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    if len(triangles) == 0 or area.sum() <= 0.0:
        raise ValueError("cannot sample a mesh with no surface area")
    cumulative = np.cumsum(area)
    faces = np.searchsorted(cumulative, rng.random(count) * cumulative[-1], side="right")
    faces = np.minimum(faces, len(area) - 1)
    u, v = rng.random(count), rng.random(count)
    root = np.sqrt(u)
    weights = np.stack([1.0 - root, root * (1.0 - v), root * v], axis=1)
    points = np.einsum("nk,nkd->nd", weights, triangles[faces])
    normals = np.asarray(mesh.face_normals, dtype=np.float64)[faces]
    samples = SurfaceSamples(points, normals)
    return (samples, faces) if return_faces else samples
