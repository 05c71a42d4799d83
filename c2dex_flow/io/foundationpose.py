"""FoundationPose / BundleSDF per-frame poses: `ob_in_cam/<frame>.txt`, one `np.savetxt` 4x4 each.

Each file is the object -> camera pose (OpenCV camera, metres, original mesh frame) of the frame
whose rgb image has the same stem (NVlabs/FoundationPose run_demo.py; NVlabs/BundleSDF). Stems are
numbers (zero-padded indices, or timestamps in some datasets); frames are ordered numerically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.poses import ROTATION_ATOL
from c2dex_flow.io.validate import (
    atomic_write_text,
    check_pose_matrices,
    poses_and_frames,
    read_text_matrix,
    require_dir,
)


def _list_ids(missing: Sequence[int], limit: int = 10) -> str:
    shown = ", ".join(str(i) for i in missing[:limit])
    return shown + (f", ... ({len(missing)} in all)" if len(missing) > limit else "")


def load_ob_in_cam(directory: Path | str, allow_gaps: bool = False,
                   atol: float = ROTATION_ATOL) -> tuple[np.ndarray, np.ndarray]:
    """Read every `<frame>.txt` -> (frame_ids (N,) int64 sorted, T (N, 4, 4) object -> camera).

    Each matrix must be 4x4, finite, with last row (0, 0, 0, 1) and an orthonormal rotation.
    A gap in the numbering is an error naming the missing ids unless `allow_gaps=True`
    (needed when the stems are timestamps).
    """
    directory = require_dir(directory)
    entries: list[tuple[int, Path]] = []
    for path in directory.glob("*.txt"):
        try:
            entries.append((int(path.stem), path))
        except ValueError:
            raise FormatError(path, "pose file name is not a frame number") from None
    if not entries:
        raise FormatError(directory, "holds no <frame>.txt pose files")
    entries.sort()
    ids = np.array([i for i, _ in entries], dtype=np.int64)
    duplicate = ids[1:][np.diff(ids) == 0]
    if duplicate.size:
        same = [p.name for i, p in entries if i == duplicate[0]]
        raise FormatError(directory, f"frame {duplicate[0]} appears twice ({', '.join(same)})")
    if not allow_gaps and ids[-1] - ids[0] + 1 != len(ids):
        missing = sorted(set(range(int(ids[0]), int(ids[-1]) + 1)) - set(ids.tolist()))
        raise FormatError(directory, f"missing frames {_list_ids(missing)} between {ids[0]} and {ids[-1]} "
                                     "(pass allow_gaps=True to accept gaps)")
    poses = np.empty((len(entries), 4, 4))
    for k, (_, path) in enumerate(entries):
        matrix = read_text_matrix(path)
        if matrix.shape != (4, 4):
            raise FormatError(path, f"holds a {matrix.shape[0]}x{matrix.shape[1]} matrix, expected 4x4")
        check_pose_matrices(path, "pose", matrix, atol=atol)
        poses[k] = matrix
    return ids, poses


def write_ob_in_cam(directory: Path | str, poses: np.ndarray, frame_ids: Sequence[int] | None = None) -> Path:
    """Write one `<frame:06d>.txt` per pose (`np.savetxt`, like the tool); ids default to 0..N-1."""
    directory = Path(directory)
    poses, ids = poses_and_frames(poses, frame_ids)
    check_pose_matrices(directory, "poses", poses, ("frame",))
    directory.mkdir(parents=True, exist_ok=True)
    for frame, pose in zip(ids.tolist(), poses, strict=True):
        lines = "\n".join(" ".join(f"{v:.18e}" for v in row) for row in pose) + "\n"
        atomic_write_text(directory / f"{frame:06d}.txt", lines)
    return directory
