"""SynthHOI ground truth as an `HOITrack` in the camera frame (the pipeline's world)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..io.hoi import CameraTrack, HandTrajectory, HOITrack, ObjectTrajectory


def ground_truth_in_camera(gt: dict[str, Any]) -> HOITrack:
    meta, hand = gt["meta"], gt["hand"]
    E = np.asarray(meta["world_to_cam"], np.float64)
    R_e, t_e = E[:3, :3], E[:3, 3]
    T = len(hand["pose"])
    wrist = hand["wrist_rest"]
    rot = R_e @ hand["rot"]
    transl = (wrist + hand["transl"]) @ R_e.T + t_e - wrist  # MANO: vertices = R (v − j0) + j0 + transl
    obj = E @ gt["object_poses"]
    return HOITrack(
        fps=float(meta["fps"]), gravity=np.asarray(meta["gravity_camera"], np.float64),
        hand=HandTrajectory(meta["side"], hand["pose"], rot, transl, hand["betas"], np.ones(T, bool),
                            meta["hand_model"]),
        object=ObjectTrajectory(meta["object"], gt["mesh"], obj, np.ones(T, bool)),
        camera=CameraTrack(np.asarray(meta["K"], np.float64), np.tile(np.eye(4), (T, 1, 1)),
                           int(meta["width"]), int(meta["height"])))
