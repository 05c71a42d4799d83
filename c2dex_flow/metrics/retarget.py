"""Retargeting metrics against the ground-truth human–object interaction (docs/metrics.md,
"Retargeting"). Identical for every method: they read only the robot trajectory (joints +
wrist pose), the robot hand's geometry, and the ground truth.

A ground-truth finger contact is a (frame, finger) where any of the human finger's vertices
is labelled in contact; its point c is the mean of those vertices, its normal n the
normalised mean of their vertex normals (out of the skin). The robot finger is the set of
collision spheres on the links that carry that finger's keypoints; fingers the robot lacks
(a four-finger hand's little finger) are left out and counted in `missing`.

- E_prec (mm): mean over ground-truth finger contacts of the distance from c to the robot
  finger's surface, max(0, min_s ‖c − centre_s‖ − r_s);
- E_align (deg): mean over the same contacts of the angle between the robot finger's surface
  normal at its point closest to c (from the nearest sphere's centre toward c) and n: does
  the robot finger meet the contact from the side the human finger did;
- D_pen^max (mm): the largest penetration depth r_s − sdf(centre_s) > 0 of any robot sphere
  into the ground-truth object over the sequence;
- contact recall / precision: a robot finger touches when its surface is within `touch`
  (5 mm) of the object; recall = touching among ground-truth contacts, precision =
  ground-truth contacts among touching (frame, finger) pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.io.robot_traj import RobotTrajectory
from c2dex_flow.robot import RobotHand
from c2dex_flow.robot.keypoints import FINGERS, KEYPOINT_NAMES

TOUCH = 0.005  # m


@dataclass(frozen=True)
class RetargetMetrics:
    e_prec_mm: float
    e_align_deg: float
    d_pen_max_mm: float
    contact_recall: float
    contact_precision: float
    n_contacts: int          # ground-truth (frame, finger) contacts the robot hand can take
    missing: int             # ground-truth contacts of fingers the robot lacks


def gt_finger_contacts(contact: np.ndarray, vertices: np.ndarray, normals: np.ndarray,
                       vertex_finger: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mask (T, 5), point (T, 5, 3), normal (T, 5, 3)) of the ground-truth finger contacts
    from per-vertex contact labels (T, V), vertices and normals (T, V, 3)."""
    T = len(contact)
    onehot = np.zeros((len(vertex_finger), 5))
    has = vertex_finger >= 0
    onehot[np.flatnonzero(has), vertex_finger[has]] = 1.0
    weight = contact.astype(np.float64)[:, :, None] * onehot[None]  # (T, V, 5)
    count = weight.sum(1)                                            # (T, 5)
    mask = count > 0
    point = np.einsum("tvf,tvk->tfk", weight, vertices) / np.maximum(count, 1)[..., None]
    normal = np.einsum("tvf,tvk->tfk", weight, normals)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    return mask, point.reshape(T, 5, 3), normal


def _finger_spheres(hand: RobotHand) -> list[np.ndarray]:
    """Per human finger, the sphere indices on the links carrying its keypoints."""
    link_of = hand._sph_link.numpy()
    out = []
    for f in FINGERS:
        links = {int(hand._kp_link[KEYPOINT_NAMES.index(n)]) for n in KEYPOINT_NAMES
                 if n.startswith(f) and bool(hand.keypoint_mask[KEYPOINT_NAMES.index(n)])}
        out.append(np.flatnonzero(np.isin(link_of, sorted(links))))
    return out


def sphere_sdf(hand: RobotHand, q: np.ndarray, wrist_rot: np.ndarray, wrist_transl: np.ndarray,
               model: ObjectModel, object_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres (T, S, 3) world, radii (S,), φ(centre) (T, S)) of the robot's collision spheres
    for actuated joints `q` (T, n) and the hand base → world pose, against `model` at
    `object_poses` (T, 4, 4)."""
    dt = torch.float64
    with torch.no_grad():
        rot = torch.tensor(np.asarray(wrist_rot), dtype=dt)
        transl = torch.tensor(np.asarray(wrist_transl), dtype=dt)
        spheres = hand.collision_spheres(torch.tensor(np.asarray(q), dtype=hand.limits.dtype))
        centres = spheres.centres.to(dt) @ rot.transpose(-1, -2) + transl[:, None]
        P = torch.as_tensor(object_poses, dtype=dt)
        local = (centres - P[:, None, :3, 3]) @ P[:, :3, :3]
        sdf = model.sdf(local.float()).double().numpy()
    return centres.numpy(), spheres.radii.to(dt).numpy(), sdf


def sphere_penetration_depth(radii: np.ndarray, sdf: np.ndarray) -> np.ndarray:
    """(T,) per frame, the deepest robot sphere: max over spheres of max(0, rₛ − φ(centreₛ))."""
    if not np.size(sdf):
        return np.zeros(len(sdf))
    return np.maximum(np.asarray(radii)[None] - sdf, 0.0).max(axis=1)


def retarget_metrics(hand: RobotHand, traj: RobotTrajectory, model: ObjectModel,
                     object_poses: np.ndarray, gt_mask: np.ndarray, gt_point: np.ndarray,
                     gt_normal: np.ndarray, touch: float = TOUCH) -> RetargetMetrics:
    """The metrics of one sequence (see the module docstring); all inputs in the world frame."""
    centres, radii, sdf = sphere_sdf(hand, traj.q, traj.wrist_rot, traj.wrist_transl, model, object_poses)
    pen = float(sphere_penetration_depth(radii, sdf).max()) if sdf.size else 0.0
    per_finger = _finger_spheres(hand)
    have = np.array([len(s) > 0 for s in per_finger])
    takes = gt_mask & have[None]
    missing = int((gt_mask & ~have[None]).sum())
    dist = np.full(gt_mask.shape, np.nan)
    angle = np.full(gt_mask.shape, np.nan)
    gap = np.full(gt_mask.shape, np.inf)  # finger surface to object
    frames = np.arange(len(centres))
    for k, idx in enumerate(per_finger):  # five fingers, vectorised over frames
        if not len(idx):
            continue
        rel = gt_point[:, k, None] - centres[:, idx]
        d = np.linalg.norm(rel, axis=-1) - radii[idx]
        best = d.argmin(1)
        dist[:, k] = np.maximum(d[frames, best], 0.0)
        out = rel[frames, best]
        out /= np.maximum(np.linalg.norm(out, axis=-1, keepdims=True), 1e-12)
        angle[:, k] = np.degrees(np.arccos(np.clip((out * gt_normal[:, k]).sum(-1), -1.0, 1.0)))
        gap[:, k] = (sdf[:, idx] - radii[idx]).min(1)
    angles = angle[takes]
    touching = (gap < touch) & have[None]
    n = int(takes.sum())
    return RetargetMetrics(
        e_prec_mm=float(1e3 * dist[takes].mean()) if n else float("nan"),
        e_align_deg=float(angles.mean()) if len(angles) else float("nan"),
        d_pen_max_mm=1e3 * pen,
        contact_recall=float((touching & takes).sum() / n) if n else float("nan"),
        contact_precision=float((touching & takes).sum() / touching.sum()) if touching.any()
        else float("nan"),
        n_contacts=n, missing=missing)
