"""ProxyPose benchmark results JSON: per-frame `pose_4x4` (camera-from-object, metres, OpenCV).

The benchmark script (ruihangzhang97/proxypose inference/evaluate_all.py) appends, for every scene
it runs, one record per frame to `ours_results_attempt_XX.json`:
`{scene_name, dataset, obj_id, object_class, frame_idx, pose_4x4, time_sec}`, where `frame_idx`
counts from the evaluated window's anchor frame. The reader (evaluation/evaluate.py) accepts a
list of records or `{"predictions": [...]}` and `object_id` for `obj_id`; so do we.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.poses import ROTATION_ATOL
from c2dex_flow.io.validate import (
    as_float_array,
    atomic_write_json,
    check_pose_matrices,
    poses_and_frames,
    read_json,
)

_REQUIRED = ("scene_name", "frame_idx", "pose_4x4")


def _records(path: Path, doc: Any) -> list[dict]:
    records = doc.get("predictions") if isinstance(doc, dict) else doc
    if not isinstance(records, list):
        raise FormatError(path, 'expected a list of predictions or {"predictions": [...]}')
    for k, record in enumerate(records):
        if not isinstance(record, dict):
            raise FormatError(path, f"prediction {k} is a {type(record).__name__}, expected an object")
        missing = [key for key in _REQUIRED if key not in record]
        if "obj_id" not in record and "object_id" not in record:
            missing.append("obj_id")
        if missing:
            raise FormatError(path, f"prediction {k} is missing {', '.join(missing)}")
    return records


def _obj_id(record: dict) -> Any:
    return record["obj_id"] if "obj_id" in record else record["object_id"]


def load_proxypose_json(path: Path | str, scene: str | None = None, obj_id: int | str | None = None,
                        atol: float = ROTATION_ATOL) -> tuple[np.ndarray, np.ndarray]:
    """One object's track -> (frame_idx (N,) int64 ascending, T (N, 4, 4) camera-from-object).

    `scene` and `obj_id` (compared as text) select the object; it is an error if the file, after
    filtering, holds no prediction or more than one (scene, obj_id), or a frame twice.
    """
    path = Path(path)
    records = _records(path, read_json(path))
    chosen = [r for r in records if (scene is None or r["scene_name"] == scene)
              and (obj_id is None or str(_obj_id(r)) == str(obj_id))]
    if not chosen:
        wanted = ", ".join(f"{k}={v!r}" for k, v in (("scene", scene), ("obj_id", obj_id)) if v is not None)
        raise FormatError(path, f"no predictions{' for ' + wanted if wanted else ''} "
                                f"(has {len(records)} predictions)")
    objects = sorted({(str(r["scene_name"]), str(_obj_id(r))) for r in chosen})
    if len(objects) > 1:
        listing = ", ".join(f"scene {s!r} obj {o}" for s, o in objects[:6])
        more = f", ... ({len(objects)} in all)" if len(objects) > 6 else ""
        raise FormatError(path, f"holds several objects ({listing}{more}); pass scene= and obj_id=")
    frames = np.empty(len(chosen), dtype=np.int64)
    poses = np.empty((len(chosen), 4, 4))
    for k, record in enumerate(chosen):
        frame = record["frame_idx"]
        if not isinstance(frame, int) or isinstance(frame, bool) or frame < 0:
            raise FormatError(path, f"frame_idx {frame!r} is not a non-negative integer")
        pose = as_float_array(path, f"pose_4x4 of frame {frame}", record["pose_4x4"])
        if pose.shape == (16,):
            pose = pose.reshape(4, 4)
        if pose.shape != (4, 4):
            raise FormatError(path, f"pose_4x4 of frame {frame} has shape {pose.shape}, expected (4, 4)")
        check_pose_matrices(path, f"pose_4x4 of frame {frame}", pose, atol=atol)
        frames[k], poses[k] = frame, pose
    order = np.argsort(frames, kind="stable")
    frames, poses = frames[order], poses[order]
    repeated = frames[1:][np.diff(frames) == 0]
    if repeated.size:
        raise FormatError(path, f"frame_idx {repeated[0]} appears more than once for scene "
                                f"{objects[0][0]!r} obj {objects[0][1]}")
    return frames, poses


def write_proxypose_json(path: Path | str, poses: np.ndarray, frame_idx: Sequence[int] | None = None, *,
                         scene_name: str = "scene", dataset: str = "custom", obj_id: int | str = 1,
                         object_class: str = "object", time_sec: float = 0.0, wrap: bool = False) -> Path:
    """Write one object's camera-from-object poses as a ProxyPose results list (atomically).

    `wrap=True` writes `{"predictions": [...]}` instead of the bare list.
    """
    poses, frames = poses_and_frames(poses, frame_idx, "frame_idx")
    check_pose_matrices(path, "poses", poses, ("frame",))
    records = [{"scene_name": scene_name, "dataset": dataset, "obj_id": obj_id, "object_class": object_class,
                "frame_idx": int(f), "pose_4x4": pose.tolist(), "time_sec": float(time_sec)}
               for f, pose in zip(frames.tolist(), poses, strict=True)]
    return atomic_write_json(path, {"predictions": records} if wrap else records)
