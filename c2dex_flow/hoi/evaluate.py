"""Judge a hand trajectory and its contacts against the ground truth (docs/metrics.md).

`Truth` (c2dex_flow/io/truth.py) gathers what a sequence is judged against — the true object
(mesh, SDF, convex parts) at its true poses, the true hand and its contact set, the held frames
— built once per sequence by the `truth` task. `score_hand` scores any hand trajectory (the
imported estimate, a solve, the truth itself) and `score_contacts` the contact targets a variant
found. Estimate-frame quantities appear only as `est_*` diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.geometry.camera import camera_centres
from c2dex_flow.hand.trajectory import pose_hand, trajectory_keypoints
from c2dex_flow.io.hoi import HOITrack
from c2dex_flow.io.truth import Truth, object_sdf
from c2dex_flow.metrics.contact import (
    contact_jitter,
    evenly_spaced,
    in_contact,
    pair_mask,
    penetration,
    precision_recall,
    target_errors,
    to_object_frame,
)
from c2dex_flow.metrics.object import posed_chamfer
from c2dex_flow.metrics.pose import (
    along_ray_error,
    mpjpe,
    object_relative_depth_error,
    pa_mpjpe,
    root_relative_mpjpe,
)
from c2dex_flow.sim.displacement import SDConfig, hand_pieces, simulation_displacement

MM, CM = 1e3, 1e2
MAX_TARGETS = 20_000  # target-error pairs scored per sequence (evenly subsampled beyond)


@dataclass(frozen=True)
class EvalConfig:
    sd_frames: int = 8            # held frames simulated per trajectory (evenly spaced)
    cd_frames: int = 10           # frames of the object Chamfer/F-score (evenly spaced)
    sd: SDConfig = SDConfig()


def _vertices(hand_model, track: HOITrack) -> np.ndarray:
    h = track.hand
    return pose_hand(hand_model, h.pose, h.betas, h.rot, h.transl).vertices.numpy().astype(np.float64)


def _sd(hand_world: np.ndarray, pieces: list[np.ndarray], truth: Truth, cfg: EvalConfig) -> float:
    """Mean SD (m) over evenly spaced held frames; NaN without held frames or gravity."""
    frames = evenly_spaced(np.flatnonzero(truth.held), cfg.sd_frames)
    if not len(frames) or truth.track.gravity is None:
        return float("nan")
    sds = [simulation_displacement(hand_world[t], pieces, truth.parts, truth.track.object.poses[t],
                                   truth.track.gravity, cfg.sd) for t in frames]
    return float(np.mean(sds))


def score_hand(hand_model, track: HOITrack, truth: Truth, cfg: EvalConfig,
               estimate_model: ObjectModel | None = None) -> dict[str, float]:
    """Ground-truth metrics of `track`'s hand (and object mesh/poses): one table row.

    estimate_model: the reconstructed object (for the `est_pen_max_mm` diagnostic only)."""
    if track.n_frames != truth.n_frames:
        raise ValueError(f"estimate has {track.n_frames} frames, ground truth {truth.n_frames}")
    kp = trajectory_keypoints(hand_model, track.hand)
    return _score(hand_model, track, _vertices(hand_model, track), kp, truth, cfg, estimate_model)


def score_truth(hand_model, truth: Truth, cfg: EvalConfig) -> dict[str, float]:
    """`score_hand` of the true hand itself (the floor of each metric), from the truth's own
    hand pass rather than a second one."""
    return _score(hand_model, truth.track, truth.vertices, truth.keypoints, truth, cfg, None)


def _score(hand_model, track: HOITrack, world: np.ndarray, kp: np.ndarray, truth: Truth, cfg: EvalConfig,
           estimate_model: ObjectModel | None) -> dict[str, float]:
    """The row of `score_hand` for `track`'s posed hand: world vertices (T, V, 3), keypoints (T, 21, 3)."""
    true_obj = truth.track.object.poses
    local = to_object_frame(world, true_obj)
    sdf = object_sdf(truth.model, local)
    pen_max, pen_frac = penetration(sdf)
    precision, recall, f1 = precision_recall(in_contact(sdf), truth.contact)
    pieces = hand_pieces(hand_model.weights.numpy(), cfg.sd.overlap)
    cd, f5 = posed_chamfer(track.object.mesh, track.object.poses, truth.track.object.mesh, true_obj,
                           evenly_spaced(np.arange(truth.n_frames), cfg.cd_frames))
    row = {"pen_max_mm": MM * pen_max, "pen_frac_5mm": pen_frac, "contact_precision": precision,
           "contact_recall": recall, "contact_f1": f1, "mpjpe_mm": MM * mpjpe(kp, truth.keypoints),
           "rr_mpjpe_mm": MM * root_relative_mpjpe(kp, truth.keypoints),
           "obj_mpjpe_mm": MM * _object_relative_mpjpe(kp, track.object.poses, truth),
           "obj_depth_mm": MM * _object_relative_depth(kp, track.object.poses, truth),
           "obj_t_depth_mm": MM * _object_depth(track.object.poses, truth),
           "pmpjpe_mm": MM * pa_mpjpe(kp, truth.keypoints),
           "jitter_mm": MM * contact_jitter(local, truth.contact, truth.held),
           "sd_cm": CM * _sd(world, pieces, truth, cfg), "cd_cm2": cd, "f5_pct": f5,
           "est_pen_max_mm": float("nan")}
    if estimate_model is not None:
        row["est_pen_max_mm"] = MM * penetration(object_sdf(estimate_model, to_object_frame(world,
                                                                                      track.object.poses)))[0]
    return row


def _object_relative_mpjpe(kp: np.ndarray, object_poses: np.ndarray, truth: Truth) -> float:
    """MPJPE (m) of the keypoints (T, 21, 3) in their own object's frame (the estimate's object
    poses) against the true keypoints in the true object's frame, over the true held frames:
    the hand as the object sees it, which is what retargeting transfers. NaN without held frames."""
    held = np.flatnonzero(truth.held)
    if not len(held):
        return float("nan")
    return mpjpe(to_object_frame(kp[held], object_poses[held]),
                 to_object_frame(truth.keypoints[held], truth.track.object.poses[held]))


def _object_relative_depth(kp: np.ndarray, object_poses: np.ndarray, truth: Truth) -> float:
    """`object_relative_depth_error` over the true held frames; NaN without held frames."""
    held = np.flatnonzero(truth.held)
    if not len(held):
        return float("nan")
    centres = camera_centres(truth.track.camera.world_to_cam, truth.n_frames)[held]
    return object_relative_depth_error(kp[held], object_poses[held], truth.keypoints[held],
                                       truth.track.object.poses[held], centres)


def _object_depth(object_poses: np.ndarray, truth: Truth) -> float:
    """`along_ray_error` of the object's origin (its tracked or refined pose) over the true held
    frames (the frames the hand's depth can inform); NaN without held frames."""
    held = np.flatnonzero(truth.held)
    if not len(held):
        return float("nan")
    true_t = truth.track.object.poses[held, :3, 3]
    centres = camera_centres(truth.track.camera.world_to_cam, truth.n_frames)[held]
    return along_ray_error(object_poses[held, :3, 3], true_t, true_t, centres)


def score_contacts(targets: tuple[np.ndarray, np.ndarray, np.ndarray], n_stable: int,
                   observed: tuple[np.ndarray, np.ndarray], truth: Truth) -> dict[str, float]:
    """Contact targets (frame (K,), vertex (K,), world point (K, 3)) and frame-wise observations
    (frame, vertex) against the true contact set; target error against the true object-side
    points (targets moved into the true object frame of their frame)."""
    frame, vertex, point = (np.asarray(a) for a in targets)
    shape = truth.contact.shape
    obs_p, obs_r, _ = precision_recall(pair_mask(*observed, shape), truth.contact)
    tgt_p, tgt_r, _ = precision_recall(pair_mask(frame, vertex, shape), truth.contact)
    err = float("nan")
    if len(frame):
        keep = evenly_spaced(np.arange(len(frame)), MAX_TARGETS)
        f, v, x = frame[keep], vertex[keep], point.reshape(-1, 3)[keep]
        local = to_object_frame(x[:, None], truth.track.object.poses[f])[:, 0]
        err = MM * float(target_errors(local, truth.object_side_points(f, v)).mean())
    return {"target_err_mm": err, "n_stable_contacts": float(n_stable), "obs_precision": obs_p,
            "obs_recall": obs_r, "target_precision": tgt_p, "target_recall": tgt_r}
