"""Simulated upstream outputs: what Dyn-HaMR, SAM 3D Objects and a 6D tracker would report.

Each error model is described, with its calibration source, in docs/synthetic.md.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from ..geometry.camera import PinholeCamera
from .config import HandNoise, MeshNoise, ObjectPoseNoise


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Temporally smoothed noise with its per-frame standard deviation kept."""
    if sigma <= 0 or len(x) < 3:
        return x
    y = gaussian_filter1d(x, sigma, axis=0, mode="nearest")
    scale = x.std() / max(y.std(), 1e-12)
    return y * scale


def _drift(n: int, dims: int, amplitude: float, rng: np.random.Generator) -> np.ndarray:
    """A slow random walk whose largest excursion over the sequence is `amplitude`."""
    walk = np.cumsum(rng.normal(size=(n, dims)), axis=0)
    walk = gaussian_filter1d(walk, max(2.0, n / 10), axis=0, mode="nearest")
    walk -= walk[0]
    peak = np.abs(walk).max()
    return walk * (amplitude / peak if peak > 0 else 0.0)


def occluded_fraction(cam: PinholeCamera, hand_vertices: np.ndarray,
                      object_mesh_world: list[trimesh.Trimesh], stride: int = 8) -> np.ndarray:
    """(T,) share of (sub-sampled) hand vertices hidden behind the object from the camera."""
    out = np.zeros(len(hand_vertices))
    c = cam.center
    for t, (verts, mesh) in enumerate(zip(hand_vertices, object_mesh_world, strict=True)):
        pts = verts[::stride]
        d = pts - c
        dist = np.linalg.norm(d, axis=1)
        locations, ray_idx, _ = mesh.ray.intersects_location(np.broadcast_to(c, pts.shape), d / dist[:, None],
                                                             multiple_hits=False)
        hidden = np.zeros(len(pts), bool)
        if len(ray_idx):
            hit = np.linalg.norm(locations - c, axis=1)
            hidden[ray_idx[hit < dist[ray_idx] - 1e-3]] = True
        out[t] = hidden.mean()
    return out


def observe_hand(rot_cam: np.ndarray, wrist_cam: np.ndarray, pose: np.ndarray, betas: np.ndarray,
                 occluded: np.ndarray, noise: HandNoise,
                 rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Noisy camera-frame hand trajectory: root rotation (T,3,3), wrist position (T,3), pose, betas.

    Inputs are the ground truth in the camera frame (the world frame of a static-camera
    Dyn-HaMR run). Errors: per-joint pose noise and a per-sequence bias, root-orientation
    jitter, depth/scale error along the camera ray (constant + slow), translation jitter and
    drift, more noise on occluded frames, and occasional outlier frames.
    """
    T = len(pose)
    gain = 1.0 + noise.occlusion_gain * occluded
    joint = _smooth(rng.normal(scale=noise.joint_sigma, size=(T, 15, 3)), noise.smooth_frames)
    pose_obs = pose + rng.normal(scale=noise.joint_bias, size=(1, 15, 3)) + joint * gain[:, None, None]
    root = _smooth(rng.normal(scale=noise.root_sigma, size=(T, 3)), noise.smooth_frames) * gain[:, None]
    rot_obs = Rotation.from_rotvec(root).as_matrix() @ rot_cam
    depth = (1.0 + rng.normal(scale=noise.depth_scale_sigma)
             + _drift(T, 1, noise.depth_scale_sigma / 2, rng)[:, 0])
    wrist_obs = wrist_cam * depth[:, None]
    wrist_obs = wrist_obs + _smooth(rng.normal(scale=noise.trans_jitter, size=(T, 3)), noise.smooth_frames) \
        * gain[:, None] + _drift(T, 3, noise.drift, rng)
    outliers = rng.random(T) < noise.outlier_prob
    for t in np.flatnonzero(outliers):
        axis = rng.normal(size=3)
        kick = Rotation.from_rotvec(axis / np.linalg.norm(axis) * noise.outlier_rot).as_matrix()
        rot_obs[t] = kick @ rot_obs[t]
        direction = rng.normal(size=3)
        wrist_obs[t] += direction / np.linalg.norm(direction) * noise.outlier_trans
    betas_obs = betas + rng.normal(scale=noise.betas_sigma, size=betas.shape)
    return {"rot": rot_obs, "wrist": wrist_obs, "pose": pose_obs, "betas": betas_obs, "outliers": outliers}


def observe_object_poses(obj_to_cam: np.ndarray, noise: ObjectPoseNoise,
                         rng: np.random.Generator) -> np.ndarray:
    """Noisy (T, 4, 4) object → camera poses, perturbed in the object's frame."""
    T = len(obj_to_cam)
    rot = rng.normal(scale=noise.rot_jitter, size=(T, 3)) + _drift(T, 3, noise.rot_drift, rng)
    trans = rng.normal(scale=noise.trans_jitter, size=(T, 3)) + _drift(T, 3, noise.drift, rng)
    delta = np.tile(np.eye(4), (T, 1, 1))
    delta[:, :3, :3] = Rotation.from_rotvec(rot).as_matrix()
    delta[:, :3, 3] = trans
    return obj_to_cam @ delta


def reconstruct_mesh(mesh: trimesh.Trimesh, noise: MeshNoise,
                     rng: np.random.Generator) -> tuple[trimesh.Trimesh, float]:
    """A SAM 3D-like reconstruction: resampled, smoothed, noisy surface, wrong scale.

    Returns the mesh (object frame, metres as the tool would have it after metric scaling)
    and the scale factor applied.
    """
    out = mesh.copy()
    out = out.subdivide_to_size(max_edge=noise.resample_edge, max_iter=8)
    if noise.smoothing:
        trimesh.smoothing.filter_taubin(out, iterations=noise.smoothing)
    out.vertices += out.vertex_normals * rng.normal(scale=noise.surface_noise, size=(len(out.vertices), 1))
    scale = 1.0 + noise.scale_error * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)
    out.vertices *= scale
    out.merge_vertices()
    return out, float(scale)
