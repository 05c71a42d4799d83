"""A checked HOI-trajectory folder (`io/capture.py`) → the `HOITrack` every adapter produces.

The hand becomes MANO-layout parameters of one hand model:

- MANO parameters with MANO's model files (`mano_dir`): used as given (backend "mano");
- otherwise the open anny hand is fitted (`hand/fit.py`, backend "anny") to the keypoints, and
  to the vertices when they are given (a Chamfer term; without keypoints, a MANO-topology mesh
  gives its five fingertips and its wrist opening as partial keypoints).

The world frame of the track is the camera's (the pipeline's convention): the capture's own
camera when meta.json has one, else a virtual camera (640 × 480, 60° wide) 0.8 m from the
object, looking at it level with gravity from 30° above. `fixed` (the default) looks at the
object's mean position from one place; `follow` keeps that view of the object's smoothed
position in every frame, so an object carried far stays in the image (GRAB's passes leave the
fixed view in up to 38 % of their frames). With `follow` the track's world is the first
frame's camera and `CameraTrack.world_to_cam` moves.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from c2dex_flow.geometry.camera import intrinsics_from_fov, look_at

from .capture import Capture, CaptureCamera
from .errors import FormatError
from .hoi import CameraTrack, HandTrajectory, HOITrack, ObjectTrajectory

VIRTUAL_SIZE = (640, 480)
VIRTUAL_FOV_DEG = 60.0
VIRTUAL_DISTANCE = 0.8
VIRTUAL_ELEVATION_DEG = 30.0
VIRTUAL_MODES = ("fixed", "follow")
FOLLOW_SMOOTH_S = 0.5               # s: Gaussian σ of the object position the following camera aims at
# MANO-topology (778 vertices) fingertips, thumb to little (smplx's `vertex_ids["mano"]`).
MANO_TIP_VERTICES = (744, 320, 443, 554, 671)
MANO_VERTICES = 778


@dataclass
class HandFromCapture:
    hand: HandTrajectory
    rest_wrist: np.ndarray          # (3,) J0 of the hand model for these betas
    fit: dict[str, float] | None   # the anny fit's residual summary (mm), None when not fitted


def virtual_camera(object_poses: np.ndarray, gravity: np.ndarray | None) -> CaptureCamera:
    """A camera that sees the object's mean position from 30° above (gravity unknown: -z down)."""
    return _camera_at(np.asarray(object_poses)[:, :3, 3].mean(0), gravity)


def following_camera(object_poses: np.ndarray, valid: np.ndarray, gravity: np.ndarray | None,
                     fps: float) -> tuple[CaptureCamera, np.ndarray]:
    """(the first frame's camera, (T, 4, 4) world → camera of every frame): the view of
    `virtual_camera`, aimed each frame at the object's position smoothed over `FOLLOW_SMOOTH_S`
    (frames where the object is not valid take the valid neighbours' value)."""
    from scipy.ndimage import gaussian_filter1d

    p = np.asarray(object_poses, np.float64)[:, :3, 3]
    w = np.asarray(valid, np.float64)
    sigma = FOLLOW_SMOOTH_S * fps
    num = gaussian_filter1d(p * w[:, None], sigma, axis=0, mode="nearest")
    den = gaussian_filter1d(w, sigma, mode="nearest")[:, None]
    centres = np.where(den > 1e-6, num / np.maximum(den, 1e-12), p[valid].mean(0))
    cams = [_camera_at(c, gravity) for c in centres]
    return cams[0], np.stack([np.asarray(c.world_to_cam, np.float64) for c in cams])


def _camera_at(centre: np.ndarray, gravity: np.ndarray | None) -> CaptureCamera:
    down = gravity if gravity is not None else np.array([0.0, 0.0, -1.0])
    up = -down / np.linalg.norm(down)
    side = np.cross(up, [1.0, 0.0, 0.0])
    if np.linalg.norm(side) < 1e-6:
        side = np.cross(up, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    el = np.radians(VIRTUAL_ELEVATION_DEG)
    eye = centre + VIRTUAL_DISTANCE * (np.cos(el) * side + np.sin(el) * up)
    w, h = VIRTUAL_SIZE
    return CaptureCamera(intrinsics_from_fov(w, h, VIRTUAL_FOV_DEG), w, h, look_at(eye, centre, tuple(up)))


def mesh_partial_keypoints(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((T, 21, 3) keypoints, (21,) mask) a hand mesh gives without a joint regressor: the wrist
    as the centroid of the mesh's opening (its longest boundary loop), and for MANO's topology the
    five fingertips."""
    from c2dex_flow.geometry.mesh_repair import boundary_loops

    T = len(vertices)
    kp = np.full((T, 21, 3), np.nan)
    mask = np.zeros(21, bool)
    loops = boundary_loops(np.asarray(faces))
    if loops:
        ring = max(loops, key=len)
        kp[:, 0] = vertices[:, ring].mean(1)
        mask[0] = True
    if vertices.shape[1] == MANO_VERTICES:
        for k, v in zip((4, 8, 12, 16, 20), MANO_TIP_VERTICES, strict=True):
            kp[:, k] = vertices[:, v]
            mask[k] = True
    return kp, mask


def fitted_hand(capture: Capture, where: Path | str, fit_config=None) -> HandFromCapture:
    """The anny hand fitted to the capture's keypoints (and vertices)."""
    from c2dex_flow.hand import load_human_hand
    from c2dex_flow.hand.fit import fit_keypoints

    model = load_human_hand("anny", capture.side)
    T = capture.n_frames
    valid = np.ones(T, bool) if capture.hand_valid is None else capture.hand_valid.copy()
    if capture.keypoints is not None:
        kp = np.array(capture.keypoints, np.float64)
        mask = np.isfinite(kp).all(2)
    else:
        kp, m = mesh_partial_keypoints(capture.vertices, capture.faces)
        if not m[0]:
            raise FormatError(where, "vertices: the hand mesh has no opening at the wrist and no keypoints "
                                     "are given; add keypoints (T, 21, 3) to hand.npz")
        # the opening's centroid stands in for the wrist joint (a few mm off); the Chamfer term
        # to the vertices then places the surface
        mask = np.broadcast_to(m, (T, 21)).copy()
    kp[~valid] = np.nan
    mask &= valid[:, None]
    surface = None if capture.vertices is None else np.where(valid[:, None, None], capture.vertices, np.nan)
    try:
        res = fit_keypoints(model, kp, mask, fit_config, surface=surface)
    except ValueError as exc:
        raise FormatError(where, f"keypoints: {exc}") from None
    hand = HandTrajectory(capture.side, res.pose, res.rot, res.transl, res.betas, valid, "anny")
    from . import mano_convert as mc

    return HandFromCapture(hand, mc.rest_wrist(model, res.betas), res.summary())


def mano_hand(capture: Capture, mano_file: Path) -> HandFromCapture:
    """The capture's MANO parameters as a flat-hand-mean, smplx-convention MANO trajectory."""
    from scipy.spatial.transform import Rotation

    from . import mano_convert as mc

    m = capture.mano
    pose = np.asarray(m.pose, np.float64)
    if not m.flat_hand_mean:
        _, mean = mc.pca_basis(mano_file)
        pose = pose + np.asarray(mean, np.float64).reshape(1, 15, 3)
    transl = np.asarray(m.transl, np.float64)
    j0 = mc.rest_wrist(mc.load_mano_hand(mano_file, capture.side), m.betas)
    if m.transl_convention == "wrist":
        transl = mc.wrist_to_transl(transl, j0)
    T = capture.n_frames
    valid = np.ones(T, bool) if capture.hand_valid is None else capture.hand_valid.copy()
    rot = Rotation.from_rotvec(np.asarray(m.rot, np.float64)).as_matrix()
    return HandFromCapture(HandTrajectory(capture.side, pose, rot, transl, m.betas, valid, "mano"), j0,
                           None)


def capture_track(capture: Capture, hand: HandFromCapture, gravity_override: np.ndarray | None = None,
                  virtual: str = "fixed") -> HOITrack:
    """The HOITrack in the camera frame (the capture's camera, else the `virtual` one: module doc)."""
    from . import mano_convert as mc

    if virtual not in VIRTUAL_MODES:
        raise ValueError(f"virtual camera must be one of {VIRTUAL_MODES}, got {virtual!r}")
    gravity = gravity_override if gravity_override is not None else capture.gravity
    T = capture.n_frames
    valid = capture.object_valid if capture.object_valid is not None else np.ones(T, bool)
    moving = None
    if capture.camera is not None:
        cam = capture.camera
    elif virtual == "follow":
        cam, moving = following_camera(capture.object_poses, valid, gravity, capture.fps)
    else:
        cam = virtual_camera(capture.object_poses[valid], gravity)
    w2c = np.asarray(cam.world_to_cam, np.float64)
    h = hand.hand
    j0 = hand.rest_wrist
    rot, transl = mc.hand_to_frame(h.rot, h.transl, j0, w2c)
    hand_traj = HandTrajectory(h.side, h.pose, rot, transl, h.betas, h.valid, h.backend)
    obj_valid = np.ones(T, bool) if capture.object_valid is None else capture.object_valid
    poses = np.where(obj_valid[:, None, None], capture.object_poses, np.eye(4))
    obj = ObjectTrajectory(capture.object_name, capture.mesh.copy(), w2c @ poses, obj_valid.copy())
    g = None if gravity is None else w2c[:3, :3] @ np.asarray(gravity, np.float64)
    frames_w2c = np.tile(np.eye(4), (T, 1, 1)) if moving is None else moving @ np.linalg.inv(w2c)
    camera = CameraTrack(np.asarray(cam.K, np.float64), frames_w2c, cam.width, cam.height)
    return HOITrack(float(capture.fps), g, hand_traj, obj, camera)


def contact_labels(track: HOITrack, hand_model) -> dict[str, np.ndarray]:
    """The capture's contact labels, by the metrics' one definition (a vertex of the hand model
    is in contact when its signed distance to the object is ≤ 3 mm, `metrics.contact.in_contact`;
    held: the object more than 1 cm from where it started, `held_frames`): {contact (T, V) bool,
    distance (T, V) m, held (T,) bool}. What the truth task computes, given as the ground truth's
    labels so that Table III's evaluations, which read them, run on captures too."""
    from c2dex_flow.geometry import ObjectModel
    from c2dex_flow.hand.trajectory import pose_hand
    from c2dex_flow.metrics.contact import held_frames, in_contact, to_object_frame
    from c2dex_flow.runtime import torch_threads

    from .truth import object_sdf

    h = track.hand
    with torch_threads(1):
        vertices = pose_hand(hand_model, h.pose, h.betas, h.rot, h.transl).vertices.numpy().astype(np.float64)
        model = ObjectModel.from_trimesh(track.object.mesh, name=track.object.name)
        sdf = object_sdf(model, to_object_frame(vertices, track.object.poses))
    return {"contact": in_contact(sdf), "distance": sdf.astype(np.float32),
            "held": held_frames(track.object.poses)}
