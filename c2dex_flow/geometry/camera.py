"""Pinhole cameras in the OpenCV convention (x right, y down, z forward; world → camera)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    K: np.ndarray  # (3, 3) intrinsics
    world_to_cam: np.ndarray  # (4, 4) extrinsics: x_cam = R x_world + t
    width: int
    height: int

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates."""
        R, t = self.world_to_cam[:3, :3], self.world_to_cam[:3, 3]
        return -R.T @ t

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        R, t = self.world_to_cam[:3, :3], self.world_to_cam[:3, 3]
        return np.asarray(points) @ R.T + t

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (…, 2) and depths (…) of world points."""
        cam = self.to_camera(points_world)
        z = cam[..., 2]
        uv = cam[..., :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[..., None]
        uv = uv @ self.K[:2, :2].T + self.K[:2, 2]
        return uv, z

    def rays(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins (the centre) and unit directions from the camera through world points."""
        origin = np.broadcast_to(self.center, np.shape(points_world))
        d = np.asarray(points_world) - origin
        return origin, d / np.linalg.norm(d, axis=-1, keepdims=True)


def camera_centres(world_to_cam: np.ndarray, n: int) -> np.ndarray:
    """(n, 3) camera centres in the world of a (4, 4) or (n, 4, 4) world → camera transform."""
    E = np.broadcast_to(np.asarray(world_to_cam, np.float64), (n, 4, 4))
    return -np.einsum("nji,nj->ni", E[:, :3, :3], E[:, :3, 3])


def intrinsics_from_fov(width: int, height: int, fov_x_deg: float) -> np.ndarray:
    f = 0.5 * width / np.tan(np.radians(fov_x_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]], np.float64)


def look_at(
    eye: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """World → camera (OpenCV axes) for a camera at `eye` looking at `target`."""
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: view direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in world coordinates
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = -R @ eye
    return out
