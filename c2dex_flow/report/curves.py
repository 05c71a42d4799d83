"""Per-frame quantities a report plots, each from its metric's one definition in `metrics/`.

- object error over time: `metrics.execution.execution_errors` (the terms ATE-position and
  ATE-rotation average) of each executed object trajectory against the true one;
- penetration over time: the human hand's `metrics.contact.penetration_depth` and the robot
  hand's `metrics.retarget.sphere_penetration_depth` (the per-frame terms of pen_max_mm and
  D_pen^max), against the true object at its true poses — or, without ground truth, against
  the estimated object (then labelled so);
- contact frequency: the share of frames in which an object vertex lies within `radius` of a
  contact target (the heat map);
- the physics timeline: the object's rise against gravity (`metrics.execution.rise`, the
  quantity `lifted` compares), the simulator's hand → object normal forces and contact counts
  as the execution recorded them, and the truly held frames (`metrics.contact.held_frames`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.spatial import cKDTree

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.metrics.contact import penetration_depth, to_object_frame
from c2dex_flow.metrics.execution import contact_load, execution_errors, rise
from c2dex_flow.metrics.retarget import sphere_penetration_depth, sphere_sdf


@dataclass
class Curve:
    label: str
    values: np.ndarray          # (T,) NaN where undefined


@dataclass
class ErrorCurves:
    position_m: list[Curve] = field(default_factory=list)
    rotation_rad: list[Curve] = field(default_factory=list)
    penetration_m: list[Curve] = field(default_factory=list)
    reference: str = "truth"    # what penetration is measured against: "truth" | "estimate"

    def summary(self) -> dict[str, float]:
        """Means (position, rotation: the ATEs) and maxima (penetration) per curve."""
        out: dict[str, float] = {}
        for name, curves, how in (("pos_err_m", self.position_m, np.nanmean),
                                  ("rot_err_rad", self.rotation_rad, np.nanmean),
                                  ("pen_max_m", self.penetration_m, np.nanmax)):
            for c in curves:
                finite = c.values[np.isfinite(c.values)]
                out[f"{name}.{c.label}"] = float(how(finite)) if len(finite) else float("nan")
        return out


@dataclass
class PhysicsTimeline:
    """Per-frame physics of the executions of one sequence, {execution label: (T,) or (T, 5)}."""

    fingers: tuple[str, ...]
    rise: dict[str, np.ndarray]             # m, against gravity, from the first frame
    force: dict[str, np.ndarray]            # N, whole hand → object normal force
    tip_force: dict[str, np.ndarray]        # (T, 5) N, per fingertip link, `fingers` order
    contacts: dict[str, np.ndarray]         # hand–object contact points
    true_rise: np.ndarray | None = None     # m, the true object's (None: no ground truth)
    held: np.ndarray | None = None          # (T,) bool, the truly held frames

    def summary(self) -> dict[str, float]:
        """Peak rise (m), peak whole-hand force (N) and frames in contact per execution, and the
        frames each fingertip carries force, for the summary."""
        out: dict[str, float] = {}
        for label in self.force:
            r = self.rise.get(label)
            out[f"peak_rise_m.{label}"] = float(np.nanmax(r)) if r is not None else float("nan")
            force = self.force[label]
            frames, peak = contact_load(force, self.contacts[label], len(force))   # the metrics' definition
            out[f"peak_force_n.{label}"], out[f"contact_frames.{label}"] = peak, frames
            for k, f in enumerate(self.fingers):
                out[f"tip_frames.{f}.{label}"] = int(np.count_nonzero(self.tip_force[label][:, k] > 0))
        return out


def physics_of(executed: dict, gravity: np.ndarray | None, fingers: tuple[str, ...],
               truth_poses: np.ndarray | None = None, held: np.ndarray | None = None) -> PhysicsTimeline:
    """The timeline of executions {label: sim.replay.Executed}; `gravity` (3,) the world's (None:
    no rise), `truth_poses` (T, 4, 4) the true object, `held` (T,) its held frames."""
    rises = {} if gravity is None else {k: rise(e.obj_transl, gravity) for k, e in executed.items()}
    true_rise = None if gravity is None or truth_poses is None else rise(truth_poses[:, :3, 3], gravity)
    return PhysicsTimeline(
        fingers, rises, {k: np.asarray(e.force, np.float64) for k, e in executed.items()},
        {k: np.asarray(e.tip_force, np.float64) for k, e in executed.items()},
        {k: np.asarray(e.n_contacts) for k, e in executed.items()}, true_rise,
        None if held is None else np.asarray(held, bool))


def object_errors(executed: dict[str, np.ndarray], truth: np.ndarray) -> tuple[list[Curve], list[Curve]]:
    """(position curves, rotation curves) of executed object poses {label: (T, 4, 4)} against
    the true poses (T, 4, 4)."""
    pos, rot = [], []
    for label, P in executed.items():
        e_pos, e_rot = execution_errors(P[:, :3, :3], P[:, :3, 3], truth[:, :3, :3], truth[:, :3, 3])
        pos.append(Curve(label, e_pos))
        rot.append(Curve(label, e_rot))
    return pos, rot


def hand_penetration(model: ObjectModel, object_poses: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(T,) penetration depth of hand vertices (T, V, 3) into `model` at `object_poses`."""
    local = to_object_frame(np.asarray(vertices, np.float64), object_poses)
    with torch.no_grad():
        sdf = model.sdf(torch.as_tensor(local.reshape(-1, 3), dtype=torch.float32)).numpy()
    return penetration_depth(sdf.astype(np.float64).reshape(local.shape[:2]))


def robot_penetration(hand, q: np.ndarray, wrist_rot: np.ndarray, wrist_transl: np.ndarray,
                      model: ObjectModel, object_poses: np.ndarray) -> np.ndarray:
    """(T,) depth of the robot's deepest collision sphere in `model` at `object_poses`."""
    _, radii, sdf = sphere_sdf(hand, q, wrist_rot, wrist_transl, model, object_poses)
    return sphere_penetration_depth(radii, sdf)


def contact_frequency(vertices: np.ndarray, points: np.ndarray, frames: np.ndarray, n_frames: int,
                      radius: float = 0.01) -> np.ndarray:
    """(V,) share of the `n_frames` frames in which each object vertex (object frame) lies
    within `radius` of a contact target `points` (K, 3) (object frame) of that frame."""
    vertices = np.asarray(vertices, np.float64)
    hits = np.zeros(len(vertices))
    if not len(points) or n_frames <= 0:
        return hits
    tree = cKDTree(vertices)
    frames = np.asarray(frames)
    for t in np.unique(frames):
        near = tree.query_ball_point(np.asarray(points)[frames == t], radius)
        touched = np.unique(np.concatenate([np.asarray(n, np.int64) for n in near]))
        hits[touched] += 1
    return hits / n_frames
