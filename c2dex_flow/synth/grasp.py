"""Plausible human grasps by optimisation with the hand model and the object's SDF.

A grasp is placed by a rule per object shape (where the palm goes, which way it faces and
which way the fingers point), then finger pose and a small wrist correction are optimised
so that finger pads and palm touch the surface without penetrating it or the table.
The result is checked against trimesh's exact signed distance (pads within 3 mm of the
surface, no vertex deeper than 2 mm); a failed attempt is retried with another placement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from ..geometry import ObjectModel
from .objects import CATALOG

FINGERS = ("thumb", "index", "middle", "ring", "little")
MAX_PENETRATION = 0.002   # m, accepted depth of any hand vertex inside the object
PAD_CONTACT = 0.003       # m, a pad counts as touching within this distance


def pose_bounds() -> tuple[torch.Tensor, torch.Tensor]:
    """(15, 3) lower and upper bounds of a natural hand pose (anny/MANO axes, radians)."""
    lo = torch.zeros(15, 3)
    hi = torch.zeros(15, 3)
    for base in (0, 3, 6, 9):  # fingers: flexion about z, abduction about y at the knuckle
        lo[base:base + 3, 2] = torch.tensor([-0.25, 0.0, 0.0])
        hi[base:base + 3, 2] = torch.tensor([1.6, 1.9, 1.4])
        lo[base, 1], hi[base, 1] = -0.3, 0.3
        lo[base:base + 3, 0], hi[base:base + 3, 0] = -0.1, 0.1
        lo[base + 1:base + 3, 1], hi[base + 1:base + 3, 1] = -0.08, 0.08
    lo[12:15] = torch.tensor([[-0.4, -0.6, -0.6], [-0.3, -0.4, -0.3], [-0.3, -0.3, -0.3]])
    hi[12:15] = torch.tensor([[1.2, 0.7, 0.6], [1.0, 0.4, 0.3], [1.2, 0.3, 0.3]])
    return lo, hi


def curl_template(amount: float) -> torch.Tensor:
    """(15, 3) MANO-layout pose curling the fingers by `amount` (0 = flat, 1 = a firm wrap).

    Fingers flex about +z, the thumb towards the palm about +x (the anny/MANO axes).
    """
    pose = torch.zeros(15, 3)
    for base in (0, 3, 6, 9):  # index, middle, little, ring (MANO order), three joints each
        pose[base:base + 3, 2] = torch.tensor([0.55, 0.75, 0.45]) * amount
    pose[12:15, 0] = torch.tensor([0.55, 0.35, 0.35]) * amount  # thumb opposition + flexion
    pose[12, 1] = 0.25 * amount
    return pose


@dataclass
class Grasp:
    """A hand pose in the object's frame (object resting on z = 0)."""

    pose: np.ndarray           # (15, 3) MANO-layout axis-angles
    rot: np.ndarray            # (3, 3) global rotation (about the rest wrist)
    transl: np.ndarray         # (3,)
    approach: np.ndarray       # (3,) unit direction from hand to object
    pad_distance: dict[str, float]
    max_penetration: float
    attempts: int


@dataclass(frozen=True)
class _Placement:
    palm_center: np.ndarray
    approach: np.ndarray       # palm normal direction (palm → object)
    fingers: np.ndarray        # finger direction (wrist → knuckles)


def _placement(name: str, mesh: trimesh.Trimesh, rng: np.random.Generator) -> _Placement:
    spec = CATALOG[name]
    lo, hi = mesh.bounds
    height = hi[2] - lo[2]
    up = np.array([0.0, 0.0, 1.0])
    if spec.kind in ("sphere", "bowl"):
        approach = -up  # from above
        yaw = rng.uniform(0, 2 * np.pi)
        fingers = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        offset = np.zeros(3) if spec.kind == "sphere" else fingers * (spec.size[0] / 2 - 0.01)
        center = np.array([0, 0, hi[2] + 0.012]) + offset
        return _Placement(center, approach, fingers)
    if spec.kind in ("box", "bottle"):
        # palm on a narrow side face, fingers across the thin dimension
        thin = 0 if (hi - lo)[0] <= (hi - lo)[1] else 1
        wide = 1 - thin
        sign = rng.choice([-1.0, 1.0])
        approach = np.zeros(3)
        approach[wide] = -sign
        half = (hi - lo)[wide] / 2
        fingers = np.zeros(3)
        fingers[thin] = rng.choice([-1.0, 1.0])
    else:  # cylinder, mug: from any side (the mug from the side away from its handle)
        az = rng.uniform(0, 2 * np.pi) if spec.kind == "cylinder" else rng.uniform(2.2, 4.1)
        approach = -np.array([np.cos(az), np.sin(az), 0.0])
        half = spec.size[0] / 2
        fingers = np.cross(up, approach)
    z = lo[2] + height * rng.uniform(0.35, 0.55 if spec.kind != "bottle" else 0.4)
    center = -approach * (half + 0.012) + np.array([0, 0, z])
    if spec.kind in ("box", "bottle"):
        center[:2] = -approach[:2] * (half + 0.012)
    # thumb up: the hand frame's thumb side (approach × fingers) should point up
    if np.dot(np.cross(approach, fingers), up) < 0:
        fingers = -fingers
    return _Placement(center, approach, fingers)


def _rotation_from_frames(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Rotation taking the orthonormal columns `src` onto `dst` (both (3, 3))."""
    u, _, vt = np.linalg.svd(dst @ src.T)
    return u @ np.diag([1, 1, np.linalg.det(u @ vt)]) @ vt


def _hand_frame(hand, shape: torch.Tensor) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rest wrist, palm centre, palm normal, finger direction) in the hand model's frame."""
    with torch.no_grad():
        out = hand(torch.zeros(1, 15, 3), shape)
    verts = out.vertices[0].numpy()
    normals = out.normals[0].numpy()
    kp = out.keypoints[0].numpy()
    palm = hand.vertex_sets["palm"]
    palm_normal = normals[palm].mean(0)
    palm_normal /= np.linalg.norm(palm_normal)
    fingers = kp[9] - kp[0]  # wrist → middle knuckle
    fingers -= palm_normal * np.dot(fingers, palm_normal)
    fingers /= np.linalg.norm(fingers)
    return kp[0], verts[palm].mean(0), palm_normal, fingers  # the palm faces the object


def _closest(x: torch.Tensor) -> torch.Tensor:
    """The smallest signed distance of a vertex set (its gradient reaches that vertex)."""
    return x.min()


def synthesize_grasp(hand, shape: torch.Tensor, name: str, model: ObjectModel,
                     rng: np.random.Generator, iterations: int = 250, max_attempts: int = 6) -> Grasp:
    """Find a grasp of catalogue object `name`; raises RuntimeError if none passes the checks."""
    mesh = model.mesh
    wrist, palm_c, palm_n, finger_d = _hand_frame(hand, shape)
    src = np.stack([palm_n, finger_d, np.cross(palm_n, finger_d)], axis=1)
    pads = {f: torch.as_tensor(hand.vertex_sets[f"{f}_pad"]) for f in FINGERS}
    palm = torch.as_tensor(hand.vertex_sets["palm"])
    power = CATALOG[name].kind not in ("bowl",)
    for attempt in range(1, max_attempts + 1):
        place = _placement(name, mesh, rng)
        dst = np.stack([place.approach, place.fingers, np.cross(place.approach, place.fingers)], axis=1)
        rot0 = _rotation_from_frames(src, dst)
        transl0 = place.palm_center - wrist - rot0 @ (palm_c - wrist)
        # alternate how hard penetration is pushed back: small boxes need the softer setting
        w_pen = 3e4 if attempt % 2 else 1e5
        grasp = _optimise(hand, shape, model, rot0, transl0, pads, palm, power, iterations, w_pen=w_pen)
        pose, rot, transl = grasp
        check = _check(hand, shape, mesh, pose, rot, transl, pads)
        if check is not None:
            pad_d, depth = check
            return Grasp(pose, rot, transl, place.approach, pad_d, depth, attempt)
    raise RuntimeError(f"no grasp of {name} passed the checks in {max_attempts} attempts")


def _optimise(hand, shape, model, rot0, transl0, pads, palm, power, iterations, w_contact=1e4,
              w_pen=3e4):
    template = curl_template(0.6)
    pose = template.clone().requires_grad_(True)
    d_rot = torch.zeros(3, requires_grad=True)
    d_t = torch.zeros(3, requires_grad=True)
    rot0_t = torch.as_tensor(rot0, dtype=torch.float32)
    t0 = torch.as_tensor(transl0, dtype=torch.float32)
    opt = torch.optim.Adam([{"params": [pose], "lr": 0.02}, {"params": [d_rot], "lr": 0.01},
                            {"params": [d_t], "lr": 0.002}])
    from ..hand.rotation import axis_angle_to_matrix

    lo, hi = pose_bounds()
    for _ in range(iterations):
        opt.zero_grad()
        rot = axis_angle_to_matrix(d_rot[None])[0] @ rot0_t
        out = hand(pose[None], shape, rot[None], (t0 + d_t)[None])
        v = out.vertices[0]
        sdf = model.sdf(v)
        contact = sum(_closest(sdf[idx]) ** 2 for idx in pads.values())
        if power:
            contact = contact + 0.5 * _closest(sdf[palm]) ** 2
        depth = torch.cat([torch.relu(-sdf), torch.relu(-v[:, 2])])
        penetration = depth.pow(2).sum() + 1e-3 * depth.sum()  # the linear term still pushes at 0.1 mm
        prior = (pose - template).pow(2).sum()
        off_axis = pose[:12, :2].pow(2).sum()  # fingers bend mostly about their flexion axis
        loss = (w_contact * contact + w_pen * penetration + 0.02 * prior + 0.2 * off_axis
                + 0.5 * d_rot.pow(2).sum() + 10.0 * d_t.pow(2).sum())
        loss.backward()
        opt.step()
        with torch.no_grad():  # projected gradient: stay within the natural range
            pose.copy_(torch.maximum(torch.minimum(pose, hi), lo))
    with torch.no_grad():
        rot = (axis_angle_to_matrix(d_rot[None])[0] @ rot0_t).numpy().astype(np.float64)
    return pose.detach().numpy().astype(np.float64), rot, (t0 + d_t).detach().numpy().astype(np.float64)


def _check(hand, shape, mesh, pose, rot, transl, pads):
    with torch.no_grad():
        out = hand(torch.as_tensor(pose, dtype=torch.float32)[None], shape,
                   torch.as_tensor(rot, dtype=torch.float32)[None],
                   torch.as_tensor(transl, dtype=torch.float32)[None])
    v = out.vertices[0].numpy().astype(np.float64)
    near = np.linalg.norm(v - mesh.bounding_box.centroid, axis=1) < np.linalg.norm(mesh.extents)
    sd = np.full(len(v), np.inf)
    if near.any():
        sd[near] = -trimesh.proximity.signed_distance(mesh, v[near])  # trimesh: positive inside
    depth = float(max(0.0, -sd.min(), -v[:, 2].min()))
    pad_d = {f: float(np.abs(sd[idx.numpy()]).min()) for f, idx in pads.items()}
    touching = [f for f, d in pad_d.items() if d <= PAD_CONTACT]
    if depth > MAX_PENETRATION or "thumb" not in touching or len(touching) < 3:
        return None
    return pad_d, depth
