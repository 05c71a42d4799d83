"""The hand–object sequence bundle every dataset adapter produces, and its artifact files.

An `HOITrack` holds a hand trajectory (MANO layout, driving `c2dex_flow.hand`), an object
(mesh in its frame + per-frame poses) and the camera, all in one world frame per sequence,
with the frame rate and gravity. Perception (the initial estimate) and ground truth use the
same bundle. On disk (an artifact folder): hand.parquet, object.parquet, camera.parquet,
object.obj and hoi.json.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from .errors import FormatError


@dataclass
class HandTrajectory:
    side: str                   # "right" | "left"
    pose: np.ndarray            # (T, 15, 3) MANO-layout axis-angles (flat hand mean)
    rot: np.ndarray             # (T, 3, 3) global rotation about the rest wrist
    transl: np.ndarray          # (T, 3)
    betas: np.ndarray           # (10,) shape vector of `backend`
    valid: np.ndarray           # (T,) bool
    backend: str = "anny"       # the hand model the parameters are meant for


@dataclass
class ObjectTrajectory:
    name: str
    mesh: trimesh.Trimesh       # object frame, metres
    poses: np.ndarray           # (T, 4, 4) object → world
    valid: np.ndarray           # (T,) bool


@dataclass
class CameraTrack:
    K: np.ndarray               # (3, 3)
    world_to_cam: np.ndarray    # (T, 4, 4)
    width: int
    height: int


@dataclass
class HOITrack:
    fps: float
    gravity: np.ndarray | None  # (3,) unit vector in the world frame, None when unknown
    hand: HandTrajectory
    object: ObjectTrajectory
    camera: CameraTrack

    @property
    def n_frames(self) -> int:
        return len(self.hand.pose)

    def check(self, where: Path | str) -> HOITrack:
        """Consistent frame counts and finite values, or a FormatError naming `where`."""
        T = self.n_frames
        counts = {"hand.rot": len(self.hand.rot), "hand.transl": len(self.hand.transl),
                  "object.poses": len(self.object.poses),
                  "camera.world_to_cam": len(self.camera.world_to_cam)}
        bad = {k: n for k, n in counts.items() if n != T}
        if bad:
            raise FormatError(where, f"frame counts differ: hand.pose has {T}, "
                                     + ", ".join(f"{k} has {n}" for k, n in bad.items()))
        for name, arr in (("hand.pose", self.hand.pose), ("hand.transl", self.hand.transl),
                          ("object.poses", self.object.poses)):
            valid = self.hand.valid if name.startswith("hand") else self.object.valid
            finite = np.isfinite(arr.reshape(T, -1)).all(axis=1)
            if not finite[valid].all():
                frame = int(np.flatnonzero(valid & ~finite)[0])
                raise FormatError(where, f"{name} contains NaN or inf at frame {frame}")
        return self


def write_hoi(out, track: HOITrack) -> None:
    """Write a bundle through an artifact writer (`write_table`, `write_json`, `path`)."""
    T = track.n_frames
    frame = np.arange(T)
    h, o, c = track.hand, track.object, track.camera
    out.write_table("hand", {"frame": frame, "pose": h.pose.astype(np.float32),
                             "rot": h.rot.astype(np.float32), "transl": h.transl.astype(np.float32),
                             "valid": h.valid.astype(bool)})
    out.write_table("object", {"frame": frame, "pose": o.poses.astype(np.float64),
                               "valid": o.valid.astype(bool)})
    out.write_table("camera", {"frame": frame, "world_to_cam": c.world_to_cam.astype(np.float64)})
    o.mesh.export(out.path("object.obj"))
    out.write_json("hoi.json", {
        "fps": track.fps, "gravity": None if track.gravity is None else [float(v) for v in track.gravity],
        "side": h.side, "backend": h.backend, "betas": [float(b) for b in h.betas],
        "object": o.name, "K": c.K.tolist(), "width": c.width, "height": c.height, "n_frames": T})


def read_held_labels(artifact) -> np.ndarray | None:
    """(T,) the ground truth's held-frame labels (`contacts` table, SynthHOI), or None where the
    dataset labels none (DexYCB, TACO): `metrics.contact.held_frames` then infers them."""
    if "contacts.parquet" not in artifact.files():
        return None
    return np.asarray(artifact.table("contacts", columns=["held"])["held"], bool)


def read_hoi(artifact) -> HOITrack:
    """Read a bundle from an artifact (`table`, `json`, `file`)."""
    meta: dict[str, Any] = artifact.json("hoi.json")
    hand, obj, cam = artifact.table("hand"), artifact.table("object"), artifact.table("camera")
    mesh = trimesh.load(artifact.file("object.obj"), force="mesh", process=False)
    gravity = None if meta["gravity"] is None else np.asarray(meta["gravity"], np.float64)
    return HOITrack(
        fps=float(meta["fps"]), gravity=gravity,
        hand=HandTrajectory(meta["side"], hand["pose"].astype(np.float64), hand["rot"].astype(np.float64),
                            hand["transl"].astype(np.float64), np.asarray(meta["betas"], np.float64),
                            hand["valid"].astype(bool), meta["backend"]),
        object=ObjectTrajectory(meta["object"], mesh, obj["pose"], obj["valid"].astype(bool)),
        camera=CameraTrack(np.asarray(meta["K"], np.float64), cam["world_to_cam"], int(meta["width"]),
                           int(meta["height"])))
