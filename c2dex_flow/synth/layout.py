"""The SynthHOI on-disk layout, one folder per sequence (read and written only here).

  <seq>/video.mp4                          rendered RGB video
  <seq>/dynhamr/smooth_fit/<seq>_000000_world_results.npz, track_info.json   (Dyn-HaMR run)
  <seq>/sam3d/{mesh.glb, pose.json}        SAM 3D Objects output for frame 0
  <seq>/ob_in_cam/<frame:06d>.txt          tracker poses (object → camera)
  <seq>/gt/meta.json                       fps, size, camera, gravity, phases, object, noise levels
  <seq>/gt/hand.npz                        pose (T,15,3), rot (T,3,3), transl (T,3), betas, keypoints
  <seq>/gt/object.npz                      poses (T,4,4) object → world
  <seq>/gt/object.obj                      the object mesh (object frame, metres)
  <seq>/gt/contacts.npz                    contact (T,V) bool, distance (T,V), canonical points
  <seq>/gt/upstream_truth.npz              what the noise did: occluded share, outliers, SAM 3D units
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from ..io.errors import FormatError

VIDEO = "video.mp4"
DYNHAMR = "dynhamr"
SAM3D = "sam3d"
OB_IN_CAM = "ob_in_cam"
GT = "gt"


@dataclass(frozen=True)
class SequencePaths:
    root: Path

    @property
    def name(self) -> str:
        return self.root.name

    @property
    def video(self) -> Path:
        return self.root / VIDEO

    @property
    def dynhamr(self) -> Path:
        return self.root / DYNHAMR

    @property
    def sam3d(self) -> Path:
        return self.root / SAM3D

    @property
    def ob_in_cam(self) -> Path:
        return self.root / OB_IN_CAM

    @property
    def gt(self) -> Path:
        return self.root / GT


def list_sequences(root: Path | str) -> list[str]:
    root = Path(root)
    if not root.is_dir():
        raise FormatError(root, "SynthHOI folder not found (make one with: c2dex synth --out DIR)")
    return sorted(p.name for p in root.iterdir() if (p / GT / "meta.json").is_file())


def write_gt(paths: SequencePaths, meta: dict[str, Any], hand: dict[str, np.ndarray],
             object_poses: np.ndarray, mesh: trimesh.Trimesh, contacts: dict[str, np.ndarray],
             upstream: dict[str, np.ndarray]) -> None:
    paths.gt.mkdir(parents=True, exist_ok=True)
    (paths.gt / "meta.json").write_text(json.dumps(meta, indent=1, default=_json_default))
    np.savez_compressed(paths.gt / "hand.npz", **hand)
    np.savez_compressed(paths.gt / "object.npz", poses=object_poses)
    mesh.export(paths.gt / "object.obj")
    np.savez_compressed(paths.gt / "contacts.npz", **contacts)
    np.savez_compressed(paths.gt / "upstream_truth.npz", **upstream)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def read_meta(paths: SequencePaths) -> dict[str, Any]:
    path = paths.gt / "meta.json"
    if not path.is_file():
        raise FormatError(path, "ground-truth metadata not found")
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise FormatError(path, f"invalid JSON: {exc}") from None


def read_npz(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FormatError(path, "file not found")
    with np.load(path) as data:
        missing = [k for k in keys if k not in data.files]
        if missing:
            raise FormatError(path, f"missing keys {', '.join(missing)}")
        return {k: data[k] for k in data.files}


def read_gt(paths: SequencePaths) -> dict[str, Any]:
    """meta, hand, object poses, mesh and contacts of one sequence."""
    return {
        "meta": read_meta(paths),
        "hand": read_npz(paths.gt / "hand.npz", ("pose", "rot", "transl", "betas", "keypoints")),
        "object_poses": read_npz(paths.gt / "object.npz", ("poses",))["poses"],
        "mesh": trimesh.load(paths.gt / "object.obj", force="mesh", process=False),
        "contacts": read_npz(paths.gt / "contacts.npz", ("contact", "distance")),
    }
