"""Triangle rasterisation with OpenCV: silhouettes, and flat-shaded colour images.

Silhouettes are the union of projected triangles (one `cv2.fillPoly` call). Colour images
use the painter's algorithm (triangles sorted far to near, back faces culled) at a
supersampled resolution, then area-downsampled for anti-aliasing. This needs no GPU or
OpenGL, and the pictures are bit-identical across machines (deterministic synthetic data).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .camera import PinholeCamera

NEAR = 1e-3  # metres: triangles with a vertex closer than this are dropped
_SHIFT = 4  # sub-pixel bits for cv2 polygon filling


@dataclass
class ShadedMesh:
    vertices: np.ndarray  # (V, 3) world
    faces: np.ndarray  # (F, 3)
    color: tuple[float, float, float]  # BGR in [0, 1]
    cull_back_faces: bool = True


def _projected_triangles(
    cam: PinholeCamera, vertices: np.ndarray, faces: np.ndarray, scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    uv, z = cam.project(vertices)
    tri_uv = uv[faces] * scale
    tri_z = z[faces]
    keep = (tri_z > NEAR).all(axis=1)
    return tri_uv, tri_z, keep


def silhouette(
    cam: PinholeCamera, vertices: np.ndarray, faces: np.ndarray, supersample: int = 4
) -> np.ndarray:
    """(H, W) bool mask of the pixels whose centre a closed mesh covers.

    OpenCV fills every pixel a polygon touches (about half a pixel too wide); filling at
    `supersample`× and keeping pixels more than half covered removes most of that bias.
    """
    s = supersample
    mask = np.zeros((cam.height * s, cam.width * s), np.uint8)
    tri_uv, _, keep = _projected_triangles(
        cam, np.asarray(vertices, np.float64), np.asarray(faces), s
    )
    # the front faces of a closed mesh cover its silhouette; one fill per triangle, because a
    # single fillPoly over many contours applies the even-odd rule and overlaps would cancel
    e1, e2 = tri_uv[:, 1] - tri_uv[:, 0], tri_uv[:, 2] - tri_uv[:, 0]
    signed_area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    keep &= signed_area > 0  # counter-clockwise in the world = clockwise on screen (y down)
    for tri in np.round((tri_uv[keep] + (s - 1) / 2) * (1 << _SHIFT)).astype(np.int32):
        cv2.fillConvexPoly(mask, tri, 1, cv2.LINE_8, _SHIFT)
    if s > 1:
        return mask.reshape(cam.height, s, cam.width, s).mean(axis=(1, 3)) > 0.5
    return mask.astype(bool)


def render(
    cam: PinholeCamera,
    meshes: list[ShadedMesh],
    light_dir: np.ndarray | None = None,
    background: tuple[int, int, int] = (235, 230, 225),
    supersample: int = 2,
    ambient: float = 0.35,
) -> np.ndarray:
    """(H, W, 3) BGR uint8 image of flat-shaded meshes.

    Lambert + ambient; `light_dir` is the direction the light travels, in the camera frame
    (default: from above and behind the camera).
    """
    s = supersample
    image = np.empty((cam.height * s, cam.width * s, 3), np.uint8)
    image[:] = background
    light = np.array([-0.3, 0.6, 0.75]) if light_dir is None else np.asarray(light_dir, float)
    light = light / np.linalg.norm(light)
    polys, colors, depths = [], [], []
    for mesh in meshes:
        v = np.asarray(mesh.vertices, np.float64)
        f = np.asarray(mesh.faces)
        cam_v = cam.to_camera(v)
        tri = cam_v[f]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        centroid = tri.mean(axis=1)
        facing = np.einsum("ij,ij->i", normal, -centroid) > 0  # towards the camera
        tri_uv, tri_z, keep = _projected_triangles(cam, v, f, s)
        if mesh.cull_back_faces:
            keep &= facing
        else:
            normal = np.where(facing[:, None], normal, -normal)
        shade = ambient + (1 - ambient) * np.clip(np.einsum("ij,j->i", normal, -light), 0, 1)
        col = np.clip(np.asarray(mesh.color)[None] * shade[:, None] * 255, 0, 255)
        polys.append(np.round((tri_uv[keep] + (s - 1) / 2) * (1 << _SHIFT)).astype(np.int32))
        colors.append(col[keep])
        depths.append(tri_z[keep].mean(axis=1))
    if polys:
        polys_all = np.concatenate(polys)
        colors_all = np.concatenate(colors)
        order = np.argsort(-np.concatenate(depths), kind="stable")
        for i in order:
            cv2.fillConvexPoly(image, polys_all[i], colors_all[i].tolist(), cv2.LINE_8, _SHIFT)
    if s > 1:
        image = cv2.resize(image, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
    return image
