"""Generate SynthHOI sequences: grasp, motion, camera, video, ground truth, upstream outputs."""

from __future__ import annotations

import dataclasses
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import trimesh
from scipy.spatial.transform import Rotation

from ..geometry import ObjectModel
from ..geometry.camera import PinholeCamera, intrinsics_from_fov, look_at
from ..geometry.raster import ShadedMesh, render
from ..hand import load_human_hand
from ..io.dynhamr import DynHamrResult, write_dynhamr_run
from ..io.foundationpose import write_ob_in_cam
from ..io.sam3d import write_sam3d
from ..io.video import write_video
from ..runtime import torch_threads
from .config import HoldV2, NoContact, SynthConfig, ViewV2
from .grasp import Grasp, synthesize_grasp
from .hand_geometry import hand_vertices as _hand_vertices
from .hand_geometry import penetration_fn as _penetration_fn
from .hand_geometry import rest_wrist as _rest_wrist
from .layout import SequencePaths, write_gt
from .motion import Motion, script_motion, script_motion_v2, script_no_contact
from .noise import (
    guessed_intrinsics,
    hidden_by_hand,
    observe_hand,
    observe_hand_v2,
    observe_object_poses,
    observe_object_poses_v2,
    occluded_by_object,
    occluded_fraction,
    reconstruct_mesh,
    to_guessed_camera,
)
from .objects import CATALOG, object_mesh
from .sequence_v3 import make_truth_v3

SKIN = (0.62, 0.72, 0.93)     # BGR
TABLE = (0.50, 0.56, 0.62)
CONTACT_DISTANCE = 0.003      # m: a hand vertex within this of the surface is in contact
GRAVITY_WORLD = np.array([0.0, 0.0, -1.0])
HOLD_V2 = HoldV2()
VIEW_V2 = ViewV2()
NO_CONTACT = NoContact()


@dataclass
class SequenceSummary:
    name: str
    object: str
    n_frames: int
    grasp_attempts: int
    max_penetration_mm: float
    contact_frames: int


def _camera(cfg: SynthConfig, target: np.ndarray, approach: np.ndarray,
            rng: np.random.Generator) -> PinholeCamera:
    """A static camera facing the hand's side of the object, 0.55–0.75 m away, 25–45° up."""
    base = np.arctan2(-approach[1], -approach[0])  # the side the hand comes from
    az = base + rng.uniform(0.5, 1.2) * rng.choice([-1, 1])
    el = np.radians(rng.uniform(25, 45))
    dist = rng.uniform(0.55, 0.75)
    eye = target + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    K = intrinsics_from_fov(cfg.width, cfg.height, cfg.fov_x_deg)
    return PinholeCamera(K, look_at(eye, target), cfg.width, cfg.height)


def _camera_v2(cfg: SynthConfig, target: np.ndarray, approach: np.ndarray,
               rng: np.random.Generator) -> tuple[PinholeCamera, dict]:
    """synthhoi-v2: the camera behind the object as seen from the hand (the object hides the
    fingers), on the hand's side (the hand hides the object), or anywhere on the circle, by
    shares of sequences; a wider elevation range; the horizontal field of view drawn per
    sequence (the Dyn-HaMR file gets the guessed one)."""
    base = np.arctan2(-approach[1], -approach[0])  # the side the hand comes from
    u = rng.random()
    side = "far" if u < VIEW_V2.far_side_share else (
        "hand" if u < VIEW_V2.far_side_share + VIEW_V2.hand_side_share else "any")
    az = {"far": base + np.pi + rng.uniform(-0.6, 0.6), "hand": base + rng.uniform(-0.6, 0.6),
          "any": rng.uniform(-np.pi, np.pi)}[side]
    el = np.radians(rng.uniform(*VIEW_V2.elevation_deg))
    dist = rng.uniform(*VIEW_V2.distance_m)
    fov = rng.uniform(*cfg.fov_x_deg_range)
    eye = target + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    K = intrinsics_from_fov(cfg.width, cfg.height, fov)
    rel = float(np.degrees(np.angle(np.exp(1j * (az - base)))))
    return PinholeCamera(K, look_at(eye, target), cfg.width, cfg.height), {
        "side": side, "azimuth_from_hand_side_deg": rel, "elevation_deg": float(np.degrees(el)),
        "distance_m": float(dist), "fov_x_deg": float(fov)}


def _clearance(hand, shape: torch.Tensor, mesh: trimesh.Trimesh, model: ObjectModel, motion: Motion) -> float:
    """Smallest exact distance (m) of any hand vertex to the object over the sequence."""
    verts, _ = _hand_vertices(hand, shape, motion)
    poses = motion.object_poses
    local = np.einsum("tji,tvj->tvi", poses[:, :3, :3], verts - poses[:, None, :3, 3])
    with torch.no_grad():
        approx = model.sdf(torch.as_tensor(local, dtype=torch.float32)).numpy()
    near = approx < 0.03
    if not near.any():
        return float(approx.min())
    return float(-trimesh.proximity.signed_distance(mesh, local[near]).max())


def _no_contact_motion(cfg: SynthConfig, hand, shape, mesh, model, grasp, wrist, rest, n_frames,
                       rng) -> tuple[Motion, dict]:
    """The hand comes to a few cm of the object and retreats; retried further away until every
    vertex stays `NO_CONTACT.min_clearance` from the object."""
    seed = int(rng.integers(2**32))
    standoff = float(rng.uniform(*NO_CONTACT.standoff_m))
    for _ in range(8):
        motion = script_no_contact(grasp, wrist, rest, n_frames, cfg.fps, np.random.default_rng(seed),
                                   standoff)
        clearance = _clearance(hand, shape, mesh, model, motion)
        if clearance >= NO_CONTACT.min_clearance:
            break
        standoff += 0.015
    else:
        raise RuntimeError("no-contact sequence: the hand could not be kept clear of the object")
    return motion, {"standoff_m": standoff, "clearance_m": clearance}


def _posed(mesh: trimesh.Trimesh, pose: np.ndarray) -> np.ndarray:
    return mesh.vertices @ pose[:3, :3].T + pose[:3, 3]


def _posed_points(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return points @ pose[:3, :3].T + pose[:3, 3]


def _contacts(model: ObjectModel, verts: np.ndarray, object_poses: np.ndarray,
              inside: bool = False) -> dict[str, np.ndarray]:
    """Signed distances of every hand vertex to the object, the contact mask (|φ| ≤ 3 mm, or
    φ ≤ 3 mm with `inside`), canonical points."""
    R, t = object_poses[:, :3, :3], object_poses[:, :3, 3]
    local = np.einsum("tji,tvj->tvi", R, verts - t[:, None])  # world → object frame
    with torch.no_grad():
        dist = model.sdf(torch.as_tensor(local, dtype=torch.float32)).numpy()
    contact = (dist if inside else np.abs(dist)) <= CONTACT_DISTANCE
    frames, vertex = np.nonzero(contact)
    points = np.zeros((len(frames), 3))
    if len(frames):
        points, _, _ = trimesh.proximity.closest_point(model.mesh, local[frames, vertex])
    return {"contact": contact, "distance": dist.astype(np.float32), "contact_frame": frames,
            "contact_vertex": vertex, "contact_point": points.astype(np.float32)}


def _render_video(cam: PinholeCamera, hand_verts: np.ndarray, faces: np.ndarray, mesh: trimesh.Trimesh,
                  object_poses: np.ndarray, color: tuple[float, float, float]) -> np.ndarray:
    table = trimesh.creation.box((1.2, 1.2, 0.02))
    table.apply_translation([0, 0, -0.01])
    frames = []
    for t in range(len(hand_verts)):
        frames.append(render(cam, [ShadedMesh(table.vertices, table.faces, TABLE),
                                   ShadedMesh(_posed(mesh, object_poses[t]), mesh.faces, color),
                                   ShadedMesh(hand_verts[t], faces, SKIN)]))
    return np.stack(frames)


def _camera_v3(cfg: SynthConfig, motion: Motion, hand_verts: np.ndarray, approach: np.ndarray,
               rng: np.random.Generator) -> tuple[PinholeCamera, dict]:
    """synthhoi-v3: v2's viewpoint draw aimed at the middle of the object's path, moved back
    along its ray (×1.1 steps) until the object's and the wrist's path stay in the picture
    (5 % margin): the object now travels 25–60 cm."""
    centres = motion.object_poses[:, :3, 3]
    target = 0.5 * (centres.min(axis=0) + centres.max(axis=0)) + np.array([0, 0, 0.04])
    cam, view = _camera_v2(cfg, target, approach, rng)
    points = np.concatenate([centres, hand_verts[:, 0]])
    size = np.array([cfg.width, cfg.height])
    eye, scale = cam.center, 1.0
    for _ in range(12):
        uv, z = cam.project(points)
        if (z > 0.1).all() and (uv >= 0.05 * size).all() and (uv <= 0.95 * size).all():
            break
        scale *= 1.1
        cam = PinholeCamera(cam.K, look_at(target + (eye - target) * scale, target), cam.width, cam.height)
    view["distance_m"] = float(np.linalg.norm(cam.center - target))
    view["pulled_back"] = scale
    return cam, view


def _first_grasp(hand, shape: torch.Tensor, obj_name: str, objects: tuple[str, ...], rng: np.random.Generator,
                 name: str) -> tuple[str, trimesh.Trimesh, ObjectModel, Grasp]:
    """v1/v2: the first grasp that passes the checks, trying the objects of the list in turn."""
    mesh = object_mesh(obj_name)
    model = ObjectModel.from_trimesh(mesh, name=obj_name)
    with torch_threads(1):  # bit-for-bit determinism of the grasp optimisation
        for _ in range(len(objects)):
            try:
                return obj_name, mesh, model, synthesize_grasp(hand, shape, obj_name, model, rng)
            except RuntimeError:  # no acceptable grasp: take the next object of the list
                obj_name = objects[(objects.index(obj_name) + 1) % len(objects)]
                mesh = object_mesh(obj_name)
                model = ObjectModel.from_trimesh(mesh, name=obj_name)
    raise RuntimeError(f"{name}: no object of {', '.join(objects)} could be grasped")


def _scene(cfg: SynthConfig, rng: np.random.Generator) -> tuple[int, np.ndarray]:
    """The sequence length and the object's rest pose on the table (yaw, ±5 cm)."""
    n_frames = int(rng.integers(cfg.min_frames, cfg.max_frames + 1))
    yaw = rng.uniform(-np.pi, np.pi)
    rest = np.eye(4)
    rest[:3, :3] = Rotation.from_rotvec([0, 0, yaw]).as_matrix()
    rest[:2, 3] = rng.uniform(-0.05, 0.05, size=2)
    return n_frames, rest


def generate_sequence(out_dir: Path, index: int, cfg: SynthConfig, hand=None) -> SequenceSummary:
    """Write sequence `index` of the set to out_dir/seq_<index>, atomically."""
    rng = np.random.default_rng([cfg.seed, index])
    name = f"seq_{index:04d}"
    objects = cfg.objects or tuple(CATALOG)
    obj_name = objects[int(rng.integers(len(objects)))]
    hand = hand or load_human_hand("anny", side=cfg.side)
    shape = torch.as_tensor(rng.normal(scale=0.5, size=10), dtype=torch.float32) * torch.tensor(
        [1, 1, 1, 1, 0, 0, 0, 0, 0, 0], dtype=torch.float32)  # hand size/finger length/thickness/spacing
    v1 = cfg.generator == "synthhoi-v1"
    # v3's no-contact sequence is v2's; v4 is v3 with the carry check (sequence_v3.carries)
    v3 = cfg.generator in ("synthhoi-v3", "synthhoi-v4") and not cfg.no_contact
    extra: dict = {}
    if v3:
        wrist = _rest_wrist(hand, shape)
        n_frames, rest = _scene(cfg, rng)
        truth = make_truth_v3(hand, shape, obj_name, objects, wrist, rest, n_frames, cfg.fps, HOLD_V2, rng,
                              carry=cfg.generator == "synthhoi-v4")
        obj_name, mesh, model = truth.obj_name, truth.mesh, truth.model
        grasp, motion = truth.grasp, truth.motion
        extra.update(truth.extra)
    else:
        obj_name, mesh, model, grasp = _first_grasp(hand, shape, obj_name, objects, rng, name)
        wrist = _rest_wrist(hand, shape)
        n_frames, rest = _scene(cfg, rng)
    if cfg.no_contact:
        motion, extra["no_contact_motion"] = _no_contact_motion(cfg, hand, shape, mesh, model, grasp, wrist,
                                                                rest, n_frames, rng)
    elif v1:
        motion = script_motion(grasp, wrist, rest, n_frames, cfg.fps, rng)
    elif not v3:
        motion, extra["hold"] = script_motion_v2(grasp, wrist, rest, n_frames, cfg.fps, rng,
                                                 CATALOG[obj_name].kind, mesh.bounds, HOLD_V2,
                                                 _penetration_fn(hand, shape, mesh, model))
    approach_world = rest[:3, :3] @ grasp.approach
    target = rest[:3, 3] + np.array([0, 0, 0.08])
    hand_verts, keypoints = _hand_vertices(hand, shape, motion)
    if v1:
        cam = _camera(cfg, target, approach_world, rng)
    elif v3:
        cam, extra["view"] = _camera_v3(cfg, motion, hand_verts, approach_world, rng)
    else:
        cam, extra["view"] = _camera_v2(cfg, target, approach_world, rng)
    faces = hand.faces.numpy() if torch.is_tensor(hand.faces) else np.asarray(hand.faces)
    # v3 presses into the surface: a vertex inside counts as touching (metrics.contact.in_contact)
    contacts = _contacts(model, hand_verts, motion.object_poses, inside=v3)

    tmp = out_dir / f".{name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    paths = SequencePaths(tmp)
    tmp.mkdir(parents=True)
    try:
        color = CATALOG[obj_name].color
        frames = _render_video(cam, hand_verts, faces, mesh, motion.object_poses, color)
        write_video(paths.video, frames, cfg.fps)
        write_upstream = _write_upstream if v1 else _write_upstream_v2
        upstream = write_upstream(paths, name, cfg, rng, cam, hand, shape, wrist, motion, mesh, hand_verts)
        if not v1:
            extra["perception_smoothing_frames"] = float(upstream["smoothing_frames"])
            extra["dynhamr_intrinsics"] = upstream["intrinsics"]
        E = cam.world_to_cam
        meta = {
            "seq": name, "object": obj_name, "fps": cfg.fps, "n_frames": n_frames,
            "width": cam.width, "height": cam.height, "K": cam.K, "world_to_cam": E,
            "gravity_world": GRAVITY_WORLD, "gravity_camera": E[:3, :3] @ GRAVITY_WORLD,
            "phases": motion.phases, "held": motion.held, "difficulty": cfg.difficulty,
            "seed": cfg.seed, "index": index, "hand_model": "anny", "side": cfg.side,
            "grasp": {"attempts": grasp.attempts, "max_penetration_m": grasp.max_penetration,
                      "pad_distance_m": grasp.pad_distance},
            "noise": dataclasses.asdict(cfg.noise),
            "generator": cfg.generator,
        }
        if not v1 or cfg.no_contact:
            meta["no_contact"] = cfg.no_contact
            meta.update(extra)
        hand_gt = {"pose": motion.hand_pose, "rot": motion.hand_rot, "transl": motion.hand_transl,
                   "betas": shape.numpy().astype(np.float64), "wrist_rest": wrist, "keypoints": keypoints,
                   "faces": faces}
        write_gt(paths, meta, hand_gt, motion.object_poses, mesh, contacts, upstream)
        final = out_dir / name
        if final.exists():
            shutil.rmtree(final)
        os.rename(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return SequenceSummary(name, obj_name, n_frames, grasp.attempts, 1000 * grasp.max_penetration,
                           int(contacts["contact"].any(axis=1).sum()))


def _write_upstream(paths: SequencePaths, name: str, cfg: SynthConfig, rng: np.random.Generator,
                    cam: PinholeCamera, hand, shape: torch.Tensor, wrist: np.ndarray, motion: Motion,
                    mesh: trimesh.Trimesh, hand_verts: np.ndarray) -> dict[str, np.ndarray]:
    noise = cfg.noise
    E = cam.world_to_cam
    T = motion.n_frames
    # ground truth in the camera frame (a static-camera Dyn-HaMR run's world frame)
    rot_cam = E[:3, :3] @ motion.hand_rot
    wrist_cam = (wrist + motion.hand_transl) @ E[:3, :3].T + E[:3, 3]
    posed = [trimesh.Trimesh(_posed(mesh, p), mesh.faces, process=False) for p in motion.object_poses]
    occluded = occluded_fraction(cam, hand_verts, posed)
    obs = observe_hand(rot_cam, wrist_cam, motion.hand_pose, shape.numpy().astype(np.float64), occluded,
                       noise.hand, rng)
    j0 = _rest_wrist(hand, torch.as_tensor(obs["betas"], dtype=torch.float32))
    K = cam.K
    result = DynHamrResult(
        trans=(obs["wrist"] - j0)[None], root_orient=Rotation.from_matrix(obs["rot"]).as_rotvec()[None],
        pose_body=obs["pose"][None], betas=obs["betas"][None], is_right=np.ones((1, T)),
        cam_R=np.tile(np.eye(3), (1, T, 1, 1)), cam_t=np.zeros((1, T, 3)),
        intrins=np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]]), world_scale=1.0,
        latent_pose=obs["pose"][None], init_body_pose=obs["pose"][None])
    write_dynhamr_run(paths.dynhamr, name, result, vis_mask=(occluded < 0.9)[None])
    obj_to_cam = E @ motion.object_poses
    tracked = observe_object_poses(obj_to_cam, noise.object_pose, rng)
    write_ob_in_cam(paths.ob_in_cam, tracked)
    recon, _ = reconstruct_mesh(mesh, noise.mesh, rng)
    metres_per_unit = float(rng.uniform(0.3, 3.0))  # SAM 3D's units are not metric
    write_sam3d(paths.sam3d, recon, tracked[0][:3, :3], tracked[0][:3, 3], metres_per_unit, frame_idx=0,
                store_metric_scale=False)
    return {"occluded": occluded, "outliers": obs["outliers"], "metres_per_unit": metres_per_unit}


def _write_upstream_v2(paths: SequencePaths, name: str, cfg: SynthConfig, rng: np.random.Generator,
                       cam: PinholeCamera, hand, shape: torch.Tensor, wrist: np.ndarray, motion: Motion,
                       mesh: trimesh.Trimesh, hand_verts: np.ndarray) -> dict[str, np.ndarray]:
    """synthhoi-v2 upstream outputs (docs/synthetic.md): the hand error split along the ray and
    laterally, Dyn-HaMR's guessed intrinsics, a monocular RGB tracker's object poses."""
    noise = cfg.noise
    E = cam.world_to_cam
    T = motion.n_frames
    lo, hi = VIEW_V2.smoothing_frames[int(rng.integers(len(VIEW_V2.smoothing_frames)))]
    sigma = float(rng.uniform(lo, hi))  # perception smoothing, never the method's σ = 2 frames
    rot_cam = E[:3, :3] @ motion.hand_rot
    wrist_cam = (wrist + motion.hand_transl) @ E[:3, :3].T + E[:3, 3]
    faces = hand.faces.numpy() if torch.is_tensor(hand.faces) else np.asarray(hand.faces)
    occluded = occluded_by_object(cam, hand_verts, mesh, motion.object_poses)
    surface = ObjectModel.from_trimesh(mesh).sample(150, seed=0).points  # vertices can be just 8 corners
    object_occluded = hidden_by_hand(cam, np.stack([_posed_points(surface, p) for p in motion.object_poses]),
                                     hand_verts, faces)
    obs = observe_hand_v2(rot_cam, wrist_cam, motion.hand_pose, shape.numpy().astype(np.float64), occluded,
                          noise.hand, sigma, rng)
    K_guess = guessed_intrinsics(cam.width, cam.height)
    wrist_obs = to_guessed_camera(obs["wrist"], cam.K, K_guess)
    j0 = _rest_wrist(hand, torch.as_tensor(obs["betas"], dtype=torch.float32))
    intrins = np.array([K_guess[0, 0], K_guess[1, 1], K_guess[0, 2], K_guess[1, 2]])
    result = DynHamrResult(
        trans=(wrist_obs - j0)[None], root_orient=Rotation.from_matrix(obs["rot"]).as_rotvec()[None],
        pose_body=obs["pose"][None], betas=obs["betas"][None], is_right=np.ones((1, T)),
        cam_R=np.tile(np.eye(3), (1, T, 1, 1)), cam_t=np.zeros((1, T, 3)),
        intrins=intrins, world_scale=1.0, latent_pose=obs["pose"][None], init_body_pose=obs["pose"][None])
    write_dynhamr_run(paths.dynhamr, name, result, vis_mask=(occluded < 0.9)[None])
    tracked, injected = observe_object_poses_v2(E @ motion.object_poses, noise.object_pose, sigma, rng)
    write_ob_in_cam(paths.ob_in_cam, tracked)
    recon, _ = reconstruct_mesh(mesh, noise.mesh, rng)
    metres_per_unit = float(rng.uniform(0.3, 3.0))  # SAM 3D's units are not metric
    write_sam3d(paths.sam3d, recon, tracked[0][:3, :3], tracked[0][:3, 3], metres_per_unit, frame_idx=0,
                store_metric_scale=False)
    return {"occluded": occluded, "object_occluded": object_occluded, "outliers": obs["outliers"],
            "metres_per_unit": metres_per_unit, "hand_depth_err": obs["depth_err"],
            "hand_lateral_err": obs["lateral_err"], "smoothing_frames": sigma, "intrinsics": intrins,
            **injected}


def generate_dataset(out: Path | str, cfg: SynthConfig,
                     progress: bool | None = None) -> list[SequenceSummary]:
    """Generate cfg.n sequences into `out` (each written atomically)."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    hand = load_human_hand("anny", side=cfg.side)
    summaries = []
    for i in tqdm(range(cfg.n), desc="synth", unit="seq", disable=progress is False):
        summaries.append(generate_sequence(out, i, cfg, hand))
    return summaries
