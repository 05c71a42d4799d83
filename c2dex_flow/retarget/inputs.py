"""Retargeting inputs from an HOI bundle and its contact targets (what the tasks read)."""

from __future__ import annotations

import numpy as np

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.hand.trajectory import trajectory_keypoints
from c2dex_flow.io.hoi import HOITrack

from .contacts import finger_targets, palm_targets, vertex_fingers
from .solve import RetargetInputs


def hoi_inputs(hand_model, track: HOITrack, targets: tuple[np.ndarray, np.ndarray, np.ndarray],
               object_model: ObjectModel | None = None) -> RetargetInputs:
    """`RetargetInputs` of an HOI track: the human keypoints of its hand under `hand_model`
    (the `HumanHand` the track was made for), its object and poses, and per-finger targets
    from (frame, vertex, target_world) contact targets (`stable_contacts`' table)."""
    keypoints = trajectory_keypoints(hand_model, track.hand)
    fingers = vertex_fingers(hand_model.weights.detach().cpu().numpy())
    frame, vertex, target = targets
    target = np.asarray(target).reshape(-1, 3)
    active, target_f = finger_targets(frame, vertex, target, fingers, track.n_frames)
    palm_active, palm_target = palm_targets(frame, vertex, target, fingers, track.n_frames)
    model = object_model or ObjectModel.from_trimesh(track.object.mesh, name=track.object.name)
    return RetargetInputs(keypoints, model, np.asarray(track.object.poses, np.float64), active,
                          target_f, track.fps, palm_active, palm_target).check()
