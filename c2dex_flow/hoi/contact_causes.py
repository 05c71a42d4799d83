"""Where wrong contact observations come from, measured against the truth (issue 23).

Two measurements, both on one sequence:

- **Swaps.** The contact chain (observation → segments → DBSCAN medoids → frame targets) runs
  again with one of its inputs replaced by the truth: the hand's along-ray depth (`true_depth`:
  the estimated hand moved along its wrist's camera ray to the true wrist's distance), the
  object (`true_object`: the true mesh at the true poses), the hand (`true_hand`), the segments
  (`true_segments`: the estimate's observations cut by the true hand's segments), or all of them
  (`truth`: the construction fed the truth — what is left there is the construction's own:
  occlusion, the normal test, the gates). Each row scores observations and targets against the
  true contact set and says which share of the estimate's wrong observations the swap removed.
- **Bins.** The estimate's wrong observations by how far the *true* hand vertex lay from the
  *true* surface in that frame (3–10 mm: a near miss; 10–30 mm; over 30 mm: the hand over the
  object in the image, not on it), and the share in frames where the true hand touches nothing.

Frames: every track in the estimate's world frame, which the ground truth shares (the
evaluations compare them directly); observations use the estimate's camera, the images' one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from c2dex_flow.contacts.observe import ContactObservations, observe_contacts
from c2dex_flow.contacts.segments import hand_segments
from c2dex_flow.contacts.stable import frame_targets, stable_contacts
from c2dex_flow.geometry.camera import camera_centres
from c2dex_flow.hand.trajectory import pose_hand
from c2dex_flow.hoi.evaluate import score_contacts
from c2dex_flow.io.hoi import HOITrack
from c2dex_flow.io.truth import Truth, object_sdf
from c2dex_flow.metrics.contact import CONTACT_THRESHOLD, pair_mask

SWAPS = ("estimate", "true_depth", "true_object", "true_hand", "true_segments", "truth")
BINS_MM = (1000.0 * CONTACT_THRESHOLD, 10.0, 30.0)   # mm: the true vertex's distance from the true surface


@dataclass(frozen=True)
class ChainConfig:
    """The contact chain's parameters (the pipeline's `contacts.*` and `segments.*`)."""

    gamma_n: float = 0.5
    max_distance: float | None = 0.05
    depth_window: float | None = None   # None: the gap from the vertex itself (observe.py)
    depth_quantile: float = 0.5
    hit: str = "nearest"
    dbscan_eps: float = 0.02
    min_samples: int = 5
    min_support: float = 0.0
    eps_theta: float = 0.2
    eps_trans: float = 0.004
    eps_rot: float = 0.06
    smooth: float = 3.0
    eps_depth: float | None = 0.012  # None: the paper's isotropic translation test


@dataclass
class PosedHand:
    """A hand trajectory posed once: what the observation and the segments read."""

    vertices: np.ndarray   # (T, V, 3) world
    normals: np.ndarray    # (T, V, 3)
    faces: np.ndarray      # (F, 3)
    wrist: np.ndarray      # (T, 3) world
    pose: np.ndarray       # (T, 15, 3) finger articulation
    rot: np.ndarray        # (T, 3, 3) global rotation
    valid: np.ndarray      # (T,) bool


def posed(hand_model, track: HOITrack) -> PosedHand:
    h = track.hand
    out = pose_hand(hand_model, h.pose, h.betas, h.rot, h.transl)
    return PosedHand(out.vertices.numpy().astype(np.float64), out.normals.numpy().astype(np.float64),
                     out.faces.numpy(), out.keypoints.numpy()[:, 0].astype(np.float64),
                     np.asarray(h.pose), np.asarray(h.rot, np.float64), np.asarray(h.valid, bool))


def depth_corrected(est: PosedHand, true: PosedHand, centres: np.ndarray) -> PosedHand:
    """The estimated hand moved, each frame, along its wrist's camera ray so that the wrist lies
    at the true wrist's distance from the camera: the monocular depth error removed, the hand's
    shape, articulation and image position (of the wrist) kept."""
    ray = est.wrist - centres
    dist = np.linalg.norm(ray, axis=1, keepdims=True)
    true_dist = np.linalg.norm(true.wrist - centres, axis=1, keepdims=True)
    shift = ray / np.maximum(dist, 1e-12) * (true_dist - dist)
    return replace(est, vertices=est.vertices + shift[:, None], wrist=est.wrist + shift)


def observe(hand: PosedHand, mesh, object_poses: np.ndarray, track: HOITrack, cfg: ChainConfig,
            candidates: tuple[np.ndarray, np.ndarray] | None = None) -> ContactObservations:
    """The chain's first step, in the estimate's camera (`track.camera`); `candidates` as
    `observe_contacts` takes them (the silhouette overlap, when already computed)."""
    return observe_contacts(hand.vertices, hand.normals, hand.faces, mesh, object_poses, track.camera,
                            cfg.gamma_n, cfg.max_distance, hit=cfg.hit, depth_window=cfg.depth_window,
                            depth_quantile=cfg.depth_quantile, valid=hand.valid, candidates=candidates)


def segments_of(hand: PosedHand, object_poses: np.ndarray, centres: np.ndarray,
                cfg: ChainConfig) -> list[tuple[int, int]]:
    """The chain's segments; `centres` (T, 3): the camera centres, for the along-ray split."""
    return hand_segments(hand.pose, hand.rot, hand.wrist, object_poses, centres, cfg.eps_theta, cfg.eps_trans,
                         cfg.eps_rot, smooth=cfg.smooth, valid=hand.valid, eps_depth=cfg.eps_depth)


def wrong_observation_bins(frame: np.ndarray, vertex: np.ndarray, truth: Truth) -> dict[str, float]:
    """Shares of the wrong observations (not in the true contact set) by the true vertex's
    distance from the true surface in that frame, and the share in frames without a true contact."""
    frame, vertex = np.asarray(frame, np.int64), np.asarray(vertex, np.int64)
    wrong = ~truth.contact[frame, vertex]
    out = {"obs_wrong": float(wrong.sum()), "obs_total": float(len(frame))}
    if not wrong.any():
        return {**out, **{k: float("nan") for k in _bin_names()}, "wrong_no_true_contact_frame": float("nan")}
    f, v = frame[wrong], vertex[wrong]
    mm = 1000.0 * object_sdf(truth.model, truth.local[f, v])
    edges = (*BINS_MM, np.inf)
    for name, lo, hi in zip(_bin_names(), edges[:-1], edges[1:], strict=True):
        out[name] = float(((mm >= lo) & (mm < hi)).mean())
    out["wrong_no_true_contact_frame"] = float((~truth.contact[f].any(axis=1)).mean())
    return out


def _bin_names() -> list[str]:
    edges = [f"{e:g}" for e in BINS_MM]
    inner = [f"wrong_{lo}_{hi}mm" for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    return [*inner, f"wrong_over_{edges[-1]}mm"]


def score_chain(obs: ContactObservations, segs, object_poses, truth: Truth,
                cfg: ChainConfig) -> dict[str, float]:
    """The rest of the chain (stable contacts → frame targets) on given observations and segments,
    scored against the truth (`score_contacts`: observation and target precision/recall, error)."""
    st = stable_contacts(obs, segs, cfg.dbscan_eps, cfg.min_samples, cfg.min_support)
    frame, vertex, target = frame_targets(st, segs, object_poses)
    return score_contacts((frame, vertex, target), len(st), (obs.frame, obs.vertex), truth)


def _row(obs: ContactObservations, segs, object_poses, truth: Truth, cfg: ChainConfig,
         wrong_estimate: np.ndarray) -> dict[str, float]:
    row = score_chain(obs, segs, object_poses, truth, cfg)
    observed = pair_mask(obs.frame, obs.vertex, truth.contact.shape)
    n = int(wrong_estimate.sum())
    row["wrong_removed"] = float((wrong_estimate & ~observed).sum() / n) if n else float("nan")
    row["observations"] = float(len(obs))
    row["segments"] = float(len(segs))
    return row


def contact_causes(hand_model, estimate: HOITrack, ground_truth: HOITrack, truth: Truth,
                   cfg: ChainConfig = ChainConfig()) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    """({swap: scores}, bins of the estimate's wrong observations) for one sequence (module doc).

    Scores per swap: `score_contacts`' observation and target precision/recall and target error,
    `wrong_removed` (the share of the estimate's wrong observations the swap no longer makes),
    and the observation and segment counts.
    """
    est, true = posed(hand_model, estimate), posed(hand_model, ground_truth)
    true = replace(true, valid=true.valid & est.valid)
    est_mesh, est_poses = estimate.object.mesh, estimate.object.poses
    true_mesh, true_poses = ground_truth.object.mesh, ground_truth.object.poses
    centres = camera_centres(estimate.camera.world_to_cam, len(est.vertices))

    obs_est = observe(est, est_mesh, est_poses, estimate, cfg)
    wrong = pair_mask(obs_est.frame, obs_est.vertex, truth.contact.shape) & ~truth.contact
    segs_est = segments_of(est, est_poses, centres, cfg)
    segs_true = segments_of(true, true_poses, centres, cfg)
    depth = depth_corrected(est, true, centres)
    runs = {
        "estimate": (obs_est, segs_est, est_poses),
        "true_depth": (observe(depth, est_mesh, est_poses, estimate, cfg),
                       segments_of(depth, est_poses, centres, cfg), est_poses),
        "true_object": (observe(est, true_mesh, true_poses, estimate, cfg),
                        segments_of(est, true_poses, centres, cfg), true_poses),
        "true_hand": (observe(true, est_mesh, est_poses, estimate, cfg),
                      segments_of(true, est_poses, centres, cfg), est_poses),
        "true_segments": (obs_est, segs_true, est_poses),
        "truth": (observe(true, true_mesh, true_poses, estimate, cfg), segs_true, true_poses),
    }
    rows = {name: _row(obs, segs, poses, truth, cfg, wrong) for name, (obs, segs, poses) in runs.items()}
    return rows, wrong_observation_bins(obs_est.frame, obs_est.vertex, truth)
