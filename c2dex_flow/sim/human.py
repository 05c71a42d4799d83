"""The human's own hand in the execution physics: can the truth's grasp carry the object?
(issue 20's diagnosis; the `human_exec` task, docs/sim.md "The human's own hand").

SynthHOI attaches the object to the true hand kinematically, so the truth never had to hold it.
Here the true hand mesh, cut into one convex piece per skinning bone as the
simulation-displacement test cuts it (`sim/displacement.py` `hand_pieces`), follows the true
trajectory in the robot's execution physics (`scene.add_world`: the same object parts and mass,
friction, contact model, table, timestep; the same substeps per frame), and is scored like every
execution. Each piece is a gravity-compensated free body welded (`HumanHandPhysics`: a direct
stiffness, the finger pulp's compliance) to a mocap target moved along the truth: a teleported
mocap body has no velocity, so friction would not carry anything with it.

Each piece's target is the rigid transform that best maps its shape in a reference frame onto
its vertices in every frame (Kabsch); a bone's piece is nearly rigid under skinning, and the
largest vertex residual is reported (`PieceMotion.fit_residual_m`). A kinematic copy of a pose
adds no squeeze, which any hand holding an object does: `press_into` moves, in held frames, the
pieces near the object `press` further in along its inward normal.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import trimesh

from ..hand.fit import kabsch
from ..io.poses import matrix_to_quat_wxyz
from .displacement import hand_pieces
from .scene import SceneConfig, _floats, add_world, check_scene_inputs

__all__ = ["HumanHandPhysics", "HumanReplay", "PieceMotion", "human_execution", "human_scene_xml",
           "piece_motion", "press_into", "replay_human"]


@dataclass(frozen=True)
class HumanHandPhysics:
    """How the kinematic hand's pieces follow the truth: welded to their targets."""

    piece_mass: float = 0.05          # kg per piece (gravity-compensated)
    weld_stiffness: float = 10000.0   # N/m (and N·m/rad) per piece, direct (solref −k −b)
    weld_damping: float = 100.0       # N·s/m
    press: float = 0.005              # m: the squeeze added in held frames (`press_into`)
    gate: float = 0.005               # m: pieces within this of the object are pressed

    def __post_init__(self) -> None:
        bad = [f"{k} = {getattr(self, k)}" for k in ("piece_mass", "weld_stiffness", "weld_damping")
               if not getattr(self, k) > 0] + [f"{k} = {getattr(self, k)}" for k in ("press", "gate")
                                               if not getattr(self, k) >= 0]
        if bad:
            raise ValueError(f"sim.human: {', '.join(bad)} (masses, stiffness, damping > 0; press, gate ≥ 0)")


@dataclass
class PieceMotion:
    """The hand's convex pieces as rigid bodies: shapes in their own frames and their poses."""

    pieces: list[np.ndarray]   # per piece the hand mesh's vertex indices (`hand_pieces`)
    shapes: list[np.ndarray]   # per piece (n_k, 3) vertices in the piece's frame, m
    pos: np.ndarray            # (T, P, 3) piece frame origin in the world, m
    quat: np.ndarray           # (T, P, 4) wxyz piece → world
    fit_residual_m: float      # the largest vertex distance between the rigid pieces and the mesh


@dataclass
class HumanReplay:
    """The object as the kinematic human hand moved it: per frame (frame end)."""

    obj_rot: np.ndarray        # (T, 3, 3) object → world
    obj_transl: np.ndarray     # (T, 3)
    force: np.ndarray          # (T,) total hand → object normal force at the frame's last substep, N
    n_contacts: np.ndarray     # (T,) hand–object contact points then
    valid: bool                # False once the simulation diverged (later frames NaN)
    fit_residual_m: float


def piece_motion(vertices: np.ndarray, weights: np.ndarray, ref: int) -> PieceMotion:
    """The rigid pieces of a hand mesh trajectory `vertices` (T, V, 3) with skinning `weights`
    (V, B), their shapes taken in frame `ref`."""
    vertices = np.asarray(vertices, np.float64)
    if vertices.ndim != 3 or vertices.shape[2] != 3 or len(vertices) == 0:
        raise ValueError(f"human hand: vertices of shape {vertices.shape}, expected (T, V, 3) with T ≥ 1")
    if not np.isfinite(vertices).all():
        raise ValueError("human hand: the vertex trajectory contains NaN or inf")
    if not 0 <= ref < len(vertices):
        raise ValueError(f"human hand: reference frame {ref} outside 0..{len(vertices) - 1}")
    pieces = hand_pieces(weights)
    shapes, pos, quat, residual = [], [], [], 0.0
    for idx in pieces:
        pts = vertices[:, idx]                          # (T, n, 3)
        centre = pts.mean(axis=1)                       # (T, 3)
        shape = pts[ref] - centre[ref]
        R = kabsch(shape, pts)
        fitted = np.einsum("tij,nj->tni", R, shape) + centre[:, None]
        residual = max(residual, float(np.linalg.norm(fitted - pts, axis=-1).max()))
        shapes.append(shape)
        pos.append(centre)
        quat.append(matrix_to_quat_wxyz(R))
    return PieceMotion(pieces, shapes, np.stack(pos, axis=1), np.stack(quat, axis=1), residual)


def press_into(motion: PieceMotion, vertices: np.ndarray, object_poses: np.ndarray, held: np.ndarray,
               sdf, depth: float, gate: float) -> PieceMotion:
    """`motion` with, in every held frame, each piece that comes within `gate` (m) of the object
    moved `depth` (m) further in, along the inward normal at its closest vertex: the squeeze a
    hand adds to the pose it holds, which a kinematic copy of that pose lacks. `sdf(points (N, 3)
    object frame) → (N,)` signed distance (< 0 inside) and its gradient are taken with torch."""
    import torch

    pos = motion.pos.copy()
    frames = np.flatnonzero(held)
    if depth <= 0 or len(frames) == 0:
        return motion
    R, t = object_poses[frames, :3, :3], object_poses[frames, :3, 3]
    local = np.einsum("tji,tvj->tvi", R, vertices[frames] - t[:, None])            # object frame
    pts = torch.as_tensor(local.reshape(-1, 3), dtype=torch.float64).requires_grad_(True)
    phi = sdf(pts)
    (grad,) = torch.autograd.grad(phi.sum(), pts)
    phi = phi.detach().numpy().reshape(local.shape[:2])
    inward = -np.einsum("tij,tvj->tvi", R, grad.numpy().reshape(local.shape))        # world frame
    for k, idx in enumerate(motion.pieces):
        closest = idx[np.argmin(phi[:, idx], axis=1)]                                # (F,)
        near = phi[np.arange(len(frames)), closest] < gate
        n = inward[np.arange(len(frames)), closest]
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        pos[frames[near], k] += depth * n[near]
    return PieceMotion(motion.pieces, motion.shapes, pos, motion.quat, motion.fit_residual_m)


def human_scene_xml(motion: PieceMotion, parts: list[trimesh.Trimesh], pose0: np.ndarray,
                    gravity_dir: np.ndarray, cfg: SceneConfig, object_name: str | None = None,
                    hand: HumanHandPhysics | None = None) -> str:
    """MJCF of the human hand's pieces and the execution scene's object, table and physics
    (`scene.add_world`). Each piece is a free body (gravity-compensated) welded to a mocap body
    the replay moves: a teleported mocap body has no velocity, so friction would not carry the
    object with it; a welded body moves with real velocity, as the robot's wrist does."""
    hand = hand or HumanHandPhysics()
    g = check_scene_inputs(parts, pose0, gravity_dir)
    root = ET.Element("mujoco", model="human_hand")
    asset = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")
    equality = ET.SubElement(root, "equality")
    for k, shape in enumerate(motion.shapes):
        name = f"hand_piece{k}"
        pose = {"pos": _floats(motion.pos[0, k]), "quat": _floats(motion.quat[0, k])}
        ET.SubElement(asset, "mesh", name=name, vertex=_floats(shape))
        ET.SubElement(world, "body", name=f"{name}_target", mocap="true", **pose)
        body = ET.SubElement(world, "body", name=name, gravcomp="1", **pose)
        ET.SubElement(body, "freejoint", name=f"{name}_free")
        # contype 2 / conaffinity 1: the pieces touch the object and the table, not each other;
        # the object's geoms have priority 1, so its friction and condim apply, as for the robot
        ET.SubElement(body, "geom", name=name, type="mesh", mesh=name, mass=f"{hand.piece_mass:.9g}",
                      contype="2", conaffinity="1", rgba="0.9 0.75 0.65 1")
        ET.SubElement(equality, "weld", body1=f"{name}_target", body2=name,
                      solref=f"{-hand.weld_stiffness:.9g} {-hand.weld_damping:.9g}")
    add_world(root, parts, pose0, g, cfg, object_name)
    return ET.tostring(root, encoding="unicode")


def replay_human(model, motion: PieceMotion, fps: float) -> HumanReplay:
    """Step `model` (from `human_scene_xml`) along `motion`: per frame `substeps` physics steps
    (the timestep adjusted so that they last 1/fps, as `BatchSim` does), the pieces' poses
    interpolated over them (linear, normalised-linear quaternions)."""
    import mujoco

    T, P = motion.pos.shape[:2]
    substeps = max(1, round(1.0 / (fps * model.opt.timestep)))
    model.opt.timestep = 1.0 / (fps * substeps)
    data = mujoco.MjData(model)
    obj = model.body("object").id
    obj_geoms = set(np.flatnonzero(model.geom_bodyid == obj).tolist())
    hand_geoms = {model.geom(f"hand_piece{k}").id for k in range(P)}
    mocap = np.array([model.body_mocapid[model.body(f"hand_piece{k}_target").id] for k in range(P)])
    data.mocap_pos[mocap] = motion.pos[0]
    data.mocap_quat[mocap] = motion.quat[0]
    mujoco.mj_forward(model, data)
    rot = np.full((T, 3, 3), np.nan)
    transl = np.full((T, 3), np.nan)
    force, count = np.zeros(T), np.zeros(T)
    rot[0], transl[0] = data.xmat[obj].reshape(3, 3), data.xpos[obj]
    f6 = np.zeros(6)
    valid = True
    for t in range(1, T):
        q0, q1 = motion.quat[t - 1], motion.quat[t].copy()
        q1[np.einsum("pi,pi->p", q0, q1) < 0] *= -1.0
        for j in range(1, substeps + 1):
            a = j / substeps
            data.mocap_pos[mocap] = motion.pos[t - 1] + a * (motion.pos[t] - motion.pos[t - 1])
            q = q0 + a * (q1 - q0)
            data.mocap_quat[mocap] = q / np.linalg.norm(q, axis=1, keepdims=True)
            mujoco.mj_step(model, data)
        if not np.isfinite(data.qpos).all():
            valid = False
            break
        rot[t], transl[t] = data.xmat[obj].reshape(3, 3), data.xpos[obj]
        for i in range(data.ncon):
            c = data.contact[i]
            pair = {int(c.geom1), int(c.geom2)}
            if pair & obj_geoms and pair & hand_geoms:
                mujoco.mj_contactForce(model, data, i, f6)
                force[t] += f6[0]
                count[t] += 1
    return HumanReplay(rot, transl, force, count, valid, motion.fit_residual_m)


def human_execution(vertices: np.ndarray, weights: np.ndarray, parts: list[trimesh.Trimesh],
                    object_poses: np.ndarray, held: np.ndarray, sdf, gravity_dir: np.ndarray, fps: float,
                    cfg: SceneConfig, object_name: str | None = None,
                    hand: HumanHandPhysics | None = None) -> HumanReplay:
    """The whole replay of a hand mesh trajectory (T, V, 3) with skinning `weights` along the
    true object poses (T, 4, 4) (the first places it; the held frames (T,) and the object's `sdf`
    place the squeeze): pieces (their shapes from the middle held frame, frame 0 if none),
    squeeze, scene, stepping."""
    import mujoco

    hand = hand or HumanHandPhysics()
    frames = np.flatnonzero(held)
    ref = int(frames[len(frames) // 2]) if len(frames) else 0
    motion = press_into(piece_motion(vertices, weights, ref), vertices, object_poses, held, sdf,
                        hand.press, hand.gate)
    pose0 = object_poses[0]
    xml = human_scene_xml(motion, parts, pose0, gravity_dir, cfg, object_name, hand)
    model = mujoco.MjModel.from_xml_string(xml)
    return replay_human(model, motion, fps)
