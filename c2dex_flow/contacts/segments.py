"""Stable temporal segments (paper Sec. III-A, step 2).

Adjacent frames t, t+1 are linked when the finger articulation barely changes,
‖θ_{t+1} − θ_t‖ < ε_θ (the norm over all 15×3 axis-angle values), and the hand's pose in the
object frame barely changes: translation step < ε_trans and rotation angle of
R_t^T R_{t+1} < ε_rot. Segments are the maximal runs of linked frames, as [start, end)
pairs covering the valid frames in order; a frame linked to neither neighbour is a
segment of length 1.

**Our addition**: with `smooth` > 0 the articulation and the relative pose are first smoothed
over time (Gaussian, σ = `smooth` frames; rotations are smoothed entry-wise and projected
back onto SO(3)), and the test runs on the smoothed signals. Per-frame perception jitter
(Dyn-HaMR-like articulation noise, a tracker's white pose noise) is as large as the motion
of a closing hand from one frame to the next; smoothing separates the two. `smooth=0`
is the paper's literal adjacent-frame test.

**Our addition**: with `eps_depth` set, the wrist's translation step in the object frame is split
along the camera ray (the unit ray from the camera centre to the wrist, in the object frame;
`rays_in_object`): the part across the ray must stay below ε_trans and the part along it below
ε_depth. A monocular hand's and object's depths are the least observed quantities of the pair
(Dyn-HaMR's and the tracker's along-ray errors drift by centimetres while the lateral ones stay
at millimetres), so the paper's isotropic test breaks held phases wherever the two depth errors
drift apart, which is the very error the contact term is there to correct. `eps_depth=None` is
the paper's test.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from c2dex_flow.contacts.observe import check_finite

# Library defaults (synthhoi-v1 era; 30 fps): with σ = 2 frames of smoothing, held phases form long
# segments while approach, closing and release break. The pipeline's values are in pipeline.yaml,
# tuned on the dev set of docs/tuning.md (there: σ = 3).
SMOOTH = 2.0  # frames, Gaussian σ applied before the test (0: the paper's literal test)
EPS_THETA = 0.2  # rad, norm over the 45 finger axis-angle values
EPS_TRANS = 0.004  # m per frame, wrist translation in the object frame
EPS_ROT = 0.06  # rad per frame, wrist rotation in the object frame


def wrist_in_object(hand_rot: np.ndarray, wrist_world: np.ndarray, object_poses: np.ndarray) -> np.ndarray:
    """(T, 4, 4) wrist → object poses from the hand's global rotation (T, 3, 3), its wrist
    position (T, 3) in the world (e.g. `HandOutput.joints[:, 0]`) and object → world poses."""
    R = np.asarray(hand_rot, np.float64)
    p = np.asarray(wrist_world, np.float64)
    P = np.asarray(object_poses, np.float64)
    wrist = np.tile(np.eye(4), (len(R), 1, 1))
    wrist[:, :3, :3], wrist[:, :3, 3] = R, p
    return np.linalg.inv(P) @ wrist


def rays_in_object(wrist_world: np.ndarray, camera_centres: np.ndarray,
                   object_poses: np.ndarray) -> np.ndarray:
    """(T, 3) unit rays from the camera centres (T, 3) to the wrist (T, 3), both in the world,
    expressed in each frame's object frame (object → world poses (T, 4, 4))."""
    ray = np.asarray(wrist_world, np.float64) - np.asarray(camera_centres, np.float64)
    ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-12)
    return np.einsum("tji,tj->ti", np.asarray(object_poses, np.float64)[:, :3, :3], ray)


def frame_steps(pose: np.ndarray, hand_to_object: np.ndarray,
                rays: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """(T−1,) changes between adjacent frames: articulation (rad), translation (m), rotation (rad);
    with `rays` (T, 3) unit camera rays in the object frame, also the translation's parts along
    the mean ray of the two frames (`depth`) and across it (`lateral`), in m."""
    theta = np.asarray(pose, np.float64).reshape(len(pose), -1)
    H = np.asarray(hand_to_object, np.float64)
    rel = np.einsum("tji,tjk->tik", H[:-1, :3, :3], H[1:, :3, :3])  # R_t^T R_{t+1}
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    step = np.diff(H[:, :3, 3], axis=0)
    out = {"theta": np.linalg.norm(np.diff(theta, axis=0), axis=1), "trans": np.linalg.norm(step, axis=1),
           "rot": np.arccos(cos)}
    if rays is not None:
        u = np.asarray(rays, np.float64)
        u = u[:-1] + u[1:]
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
        along = np.einsum("ti,ti->t", step, u)
        out["depth"] = np.abs(along)
        out["lateral"] = np.linalg.norm(step - along[:, None] * u, axis=1)
    return out


def smooth_signals(theta: np.ndarray, H: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian-smoothed (T, 45) articulation and (T, 4, 4) poses (rotations re-projected onto SO(3))."""
    if sigma <= 0 or len(theta) < 2:
        return theta, H
    theta = gaussian_filter1d(theta, sigma, axis=0, mode="nearest")
    out = H.copy()
    out[:, :3, 3] = gaussian_filter1d(H[:, :3, 3], sigma, axis=0, mode="nearest")
    U, _, Vt = np.linalg.svd(gaussian_filter1d(H[:, :3, :3], sigma, axis=0, mode="nearest"))
    U[:, :, 2] *= np.sign(np.linalg.det(U @ Vt))[:, None]  # a proper rotation
    out[:, :3, :3] = U @ Vt
    return theta, out


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) runs of True."""
    edges = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def stable_segments(
    pose: np.ndarray,
    hand_to_object: np.ndarray,
    eps_theta: float = EPS_THETA,
    eps_trans: float = EPS_TRANS,
    eps_rot: float = EPS_ROT,
    *,
    smooth: float = SMOOTH,
    valid: np.ndarray | None = None,
    eps_depth: float | None = None,
    rays: np.ndarray | None = None,
) -> list[tuple[int, int]]:
    """Maximal [start, end) runs of frames whose neighbours differ by less than the thresholds.

    pose: (T, 15, 3) or (T, 45) finger axis-angles; hand_to_object: (T, 4, 4) wrist pose in the
    object frame (`wrist_in_object`). smooth: Gaussian σ in frames (module docstring).
    valid: (T,) frames to use; an invalid frame belongs to no segment and splits the run it
    falls in (it may hold NaN; each valid run is smoothed on its own). eps_depth (m per frame)
    with rays (T, 3), the unit camera rays in the object frame (`rays_in_object`): the
    translation test split along the ray (module docstring); None: the paper's test.
    Segments are in frame order.
    """
    theta = np.asarray(pose, np.float64)
    H = np.asarray(hand_to_object, np.float64)
    T = len(theta)
    if theta.ndim not in (2, 3) or int(np.prod(theta.shape[1:])) != 45:
        raise ValueError(f"pose needs shape (T, 15, 3) or (T, 45), got {theta.shape}")
    if H.shape != (T, 4, 4):
        raise ValueError(f"hand_to_object needs shape ({T}, 4, 4), got {H.shape}")
    ok = np.ones(T, bool) if valid is None else np.asarray(valid, bool).reshape(-1)
    if ok.shape != (T,):
        raise ValueError(f"valid needs shape ({T},), got {ok.shape}")
    check_finite("pose", theta, ok)
    check_finite("hand_to_object", H, ok)
    if eps_depth is not None:
        if not eps_depth > 0:  # NaN too
            raise ValueError(f"eps_depth must be > 0 m per frame (None: the paper's test), got {eps_depth}")
        if rays is None:
            raise ValueError("eps_depth needs rays: (T, 3) camera rays in the object frame (rays_in_object)")
        rays = np.asarray(rays, np.float64)
        if rays.shape != (T, 3):
            raise ValueError(f"rays needs shape ({T}, 3), got {rays.shape}")
        check_finite("rays", rays, ok)
        rays = np.where(ok[:, None], rays, 1.0)  # invalid frames: placeholders, never linked
    if T == 0:
        return []
    theta = np.where(ok[:, None], theta.reshape(T, 45), 0.0)  # invalid frames: placeholders, never linked
    H = np.where(ok[:, None, None], H, np.eye(4))
    for a, b in _runs(ok):
        theta[a:b], H[a:b] = smooth_signals(theta[a:b], H[a:b], smooth)
    steps = frame_steps(theta, H, None if eps_depth is None else rays)
    if eps_depth is None:
        still = steps["trans"] < eps_trans
    else:
        still = (steps["lateral"] < eps_trans) & (steps["depth"] < eps_depth)
    linked = ((steps["theta"] < eps_theta) & still & (steps["rot"] < eps_rot) & ok[:-1] & ok[1:])
    starts = np.flatnonzero(ok & ~np.concatenate([[False], linked]))  # valid frames not linked backwards
    breaks = np.append(np.flatnonzero(~linked) + 1, T)  # t where frames t−1 and t are not linked
    ends = breaks[np.searchsorted(breaks, starts, side="right")]
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


def hand_segments(pose: np.ndarray, hand_rot: np.ndarray, wrist_world: np.ndarray, object_poses: np.ndarray,
                  camera_centres: np.ndarray, eps_theta: float = EPS_THETA, eps_trans: float = EPS_TRANS,
                  eps_rot: float = EPS_ROT, *, smooth: float = SMOOTH, valid: np.ndarray | None = None,
                  eps_depth: float | None = None) -> list[tuple[int, int]]:
    """`stable_segments` of a hand track seen from a camera: the wrist → object poses and (with
    eps_depth) the camera rays built here from the hand's global rotation (T, 3, 3), its wrist
    (T, 3) in the world, the object → world poses (T, 4, 4) and the camera centres (T, 3)."""
    rays = None if eps_depth is None else rays_in_object(wrist_world, camera_centres, object_poses)
    return stable_segments(pose, wrist_in_object(hand_rot, wrist_world, object_poses), eps_theta, eps_trans,
                           eps_rot, smooth=smooth, valid=valid, eps_depth=eps_depth, rays=rays)
