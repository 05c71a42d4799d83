"""Grasps that hold the object (synthhoi-v3): soft-finger pressing and the SD gate.

A touching grasp does not hold: with a static hand and no squeeze, friction has no normal
force to act on and the object slides out (simulation displacement, SD, 6–10 cm of the
10.4 cm free fall for v2's grasps). Real hands hold with opposing pads pressed a few
millimetres into the surface (soft fingers), so each finger here is flexed a little further
until its deepest vertex is `depth` inside the object, thumb included (it opposes the
fingers). The pressed grasp is then judged with the project's own SD
(`c2dex_flow.sim.displacement`, as the evaluation judges the truth row) and rejected when it
lets the object go, as ObMan and DexGraspNet filter their grasps by simulation.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import torch
import trimesh

from ..geometry import ConvexDecompositionConfig, ObjectModel
from ..metrics.contact import evenly_spaced
from ..sim.displacement import SDConfig, hand_pieces, simulation_displacement
from .config import StabilityV3
from .grasp import FINGERS, Grasp
from .objects import object_mesh

# MANO pose rows and skinning bones of each finger (anny: bone 0 wrist, then 3 per finger)
FINGER_JOINTS = {"index": (0, 2, (1, 2, 3)), "middle": (3, 2, (4, 5, 6)), "little": (6, 2, (7, 8, 9)),
                 "ring": (9, 2, (10, 11, 12)), "thumb": (12, 0, (13, 14, 15))}  # (row, flexion axis, bones)
FLEX_WEIGHTS = np.array([1.0, 0.8, 0.6])   # as the v2 finger motion: distal joints follow less
DOWN = np.array([0.0, 0.0, -1.0])


def true_convex_parts(mesh: trimesh.Trimesh, cfg: StabilityV3) -> list[trimesh.Trimesh]:
    """The object's convex parts as the pipeline's `gt_convex` task makes them: the mesh read
    back from gt/object.obj, CoACD with pipeline.yaml's objects.convex settings."""
    text = trimesh.exchange.obj.export_obj(mesh)
    loaded = trimesh.load(trimesh.util.wrap_as_stream(text), file_type="obj", force="mesh", process=False)
    model = ObjectModel.from_trimesh(loaded)
    return model.convex_decomposition(ConvexDecompositionConfig(threshold=cfg.convex_threshold,
                                                                max_convex_hull=cfg.convex_max_hulls, seed=0))


@cache
def catalogue_parts(name: str, cfg: StabilityV3) -> tuple[trimesh.Trimesh, ...]:
    """`true_convex_parts` of a catalogue object, once per process (CoACD takes up to ~45 s
    on the bowl; the catalogue's meshes are fixed, so the parts are too)."""
    return tuple(true_convex_parts(object_mesh(name), cfg))


def _vertices(hand, shape: torch.Tensor, pose: np.ndarray, rot: np.ndarray, transl: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        out = hand(torch.as_tensor(pose, dtype=torch.float32)[None], shape,
                   torch.as_tensor(rot, dtype=torch.float32)[None],
                   torch.as_tensor(transl, dtype=torch.float32)[None])
    return out.vertices[0].numpy().astype(np.float64)


def _depth(mesh: trimesh.Trimesh, verts: np.ndarray) -> float:
    """Deepest exact penetration (m, ≥ 0 inside) of `verts` in the object resting at the origin."""
    return float(trimesh.proximity.signed_distance(mesh, verts).max())  # trimesh: positive inside


def press(hand, shape: torch.Tensor, mesh: trimesh.Trimesh, grasp: Grasp, depth: float,
          cfg: StabilityV3) -> Grasp | None:
    """The grasp with each finger flexed (bisection on its extra flexion, at most
    `cfg.max_press_rad`) until its deepest vertex is `depth` inside the object; fingers that
    cannot reach it are left as they are. None if the result goes deeper than
    `cfg.max_depth_m` into the object or 2 mm into the table."""
    dominant = hand.weights.numpy().argmax(axis=1)
    pose = grasp.pose.copy()
    for row, axis, bones in FINGER_JOINTS.values():
        idx = np.flatnonzero(np.isin(dominant, bones))

        def finger_depth(extra: float, row=row, axis=axis, idx=idx) -> float:
            p = pose.copy()
            p[row:row + 3, axis] += extra * FLEX_WEIGHTS
            return _depth(mesh, _vertices(hand, shape, p, grasp.rot, grasp.transl)[idx])

        if finger_depth(0.0) >= depth or finger_depth(cfg.max_press_rad) < depth:
            continue
        lo, hi = 0.0, cfg.max_press_rad
        for _ in range(9):  # 0.4 rad / 2⁹ ≈ 0.8 mrad
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if finger_depth(mid) < depth else (lo, mid)
        pose[row:row + 3, axis] += hi * FLEX_WEIGHTS
    verts = _vertices(hand, shape, pose, grasp.rot, grasp.transl)
    sd = -trimesh.proximity.signed_distance(mesh, verts)  # positive outside
    deepest = float(max(0.0, -sd.min()))
    if deepest > cfg.max_depth_m or verts[:, 2].min() < -0.002:
        return None
    pads = {f: float(np.abs(sd[np.asarray(hand.vertex_sets[f"{f}_pad"])]).min()) for f in FINGERS}
    return dataclasses.replace(grasp, pose=pose, pad_distance=pads, max_penetration=deepest)


class HoldJudge:
    """SD of the true hand at held frames, with the sequence's convex parts (world frame, gravity −z)."""

    def __init__(self, hand, shape: torch.Tensor, parts: list[trimesh.Trimesh] | tuple[trimesh.Trimesh, ...],
                 cfg: StabilityV3,
                 sd: SDConfig | None = None) -> None:
        self.hand, self.shape, self.parts, self.cfg = hand, shape, list(parts), cfg
        self.sd = sd or SDConfig()
        self.pieces = hand_pieces(hand.weights.numpy(), self.sd.overlap)

    def at(self, verts: np.ndarray, object_pose: np.ndarray) -> float:
        """SD (m) of one frame: hand vertices (V, 3) and object pose (4, 4) in the world."""
        return simulation_displacement(verts, self.pieces, self.parts, object_pose, DOWN, self.sd)

    def grasp(self, grasp: Grasp, object_poses: np.ndarray) -> np.ndarray:
        """SD (m) of a grasp held rigidly at each of `object_poses` (K, 4, 4), stopping at the
        first frame over the frame limit (the rest are inf)."""
        local = _vertices(self.hand, self.shape, grasp.pose, grasp.rot, grasp.transl)
        out = np.full(len(object_poses), np.inf)
        for k, P in enumerate(object_poses):
            out[k] = self.at(local @ P[:3, :3].T + P[:3, 3], P)
            if out[k] > self.cfg.sd_frame_limit_m:
                break
        return out

    def frames(self, held: np.ndarray, extra: tuple[int, ...] = ()) -> np.ndarray:
        """The held frames the evaluation simulates (evenly spaced) plus `extra` held ones."""
        frames = set(evenly_spaced(np.flatnonzero(held), self.cfg.sd_frames).tolist())
        frames.update(int(f) for f in extra if held[f])
        return np.array(sorted(frames), np.int64)

    def motion(self, verts: np.ndarray, object_poses: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """SD (m) at `frames` of a sequence (verts (T, V, 3) world), stopping at the first
        frame over the frame limit (the rest are inf)."""
        out = np.full(len(frames), np.inf)
        for k, t in enumerate(frames):
            out[k] = self.at(verts[t], object_poses[t])
            if out[k] > self.cfg.sd_frame_limit_m:
                break
        return out

    def holds(self, sds: np.ndarray) -> bool:
        return bool(np.all(sds <= self.cfg.sd_frame_limit_m) and np.mean(sds) <= self.cfg.sd_mean_limit_m)


def holding_grasp(hand, shape: torch.Tensor, mesh: trimesh.Trimesh, grasp: Grasp, judge: HoldJudge,
                  probe_poses: np.ndarray) -> tuple[Grasp, np.ndarray, float] | None:
    """The pressed version of `grasp` that holds best at `probe_poses` (the planned held object
    poses), over the press depths; None if none holds there."""
    best = None
    for depth in judge.cfg.press_depth_m:
        pressed = press(hand, shape, mesh, grasp, depth, judge.cfg)
        if pressed is None:
            continue
        sds = judge.grasp(pressed, probe_poses)
        if judge.holds(sds) and (best is None or sds.max() < best[1].max()):
            best = (pressed, sds, depth)
    return best
