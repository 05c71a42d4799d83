"""Shared pieces of the real-data dataset adapters (datasets/dexycb.py, taco.py, video.py).

Option paths, the MANO requirement, the per-sequence upstream layout, and errors at planning
time. Planning (`sequences`, `sources`) must raise `PipelineError`, which the CLI prints as one
line; loaders run inside tasks and raise `FormatError`.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from c2dex_flow.flow.errors import PipelineError

from .errors import FormatError

MANO_FILES = {"right": "MANO_RIGHT.pkl", "left": "MANO_LEFT.pkl"}
MANO_HINT = "a folder with MANO_RIGHT.pkl and MANO_LEFT.pkl (download them from mano.is.tue.mpg.de)"
UPSTREAM_PARTS = ("<seq>/dynhamr/ (Dyn-HaMR run), <seq>/sam3d/ (SAM 3D output), "
                  "<seq>/ob_in_cam/ or <seq>/poses.json")
POSE_FILES = ("ob_in_cam", "poses.json")


def option_path(options: Mapping[str, Any], key: str) -> Path | None:
    """Option `key` as an absolute path (`~` and `$VARS` expanded; relative = to the working directory)."""
    value = options.get(key)
    if value is None or value == "":
        return None
    return Path(os.path.expandvars(os.path.expanduser(str(value)))).absolute()


def require_mano_dir(options: Mapping[str, Any], adapter: str) -> Path:
    """The `mano_dir` option's folder, holding both MANO files, or a one-line PipelineError."""
    folder = option_path(options, "mano_dir")
    if folder is None:
        raise PipelineError(f"dataset adapter '{adapter}': option mano_dir is not set; "
                            f"it must name {MANO_HINT}")
    missing = [name for name in MANO_FILES.values() if not (folder / name).is_file()]
    if missing:
        raise PipelineError(f"{folder}: no {' or '.join(missing)} (dataset adapter '{adapter}', option "
                            f"mano_dir, must name {MANO_HINT})")
    return folder


def mano_model(options: Mapping[str, Any], adapter: str, side: str) -> Path:
    """The MANO model file for `side` (checked)."""
    if side not in MANO_FILES:
        raise PipelineError(f"dataset adapter '{adapter}': hand side {side!r} is not 'right' or 'left'")
    return require_mano_dir(options, adapter) / MANO_FILES[side]


@contextmanager
def planning_errors() -> Iterator[None]:
    """Turn the readers' FormatError into the PipelineError that planning code raises."""
    try:
        yield
    except FormatError as exc:
        raise PipelineError(str(exc)) from None


def apply_limit(seqs: list[str], options: Mapping[str, Any]) -> list[str]:
    limit = options.get("limit")
    return seqs[: int(limit)] if limit else seqs


def upstream_sources(folder: Path) -> dict[str, Path]:
    """{dynhamr, sam3d, poses} of one sequence's upstream outputs in `folder`, or a PipelineError."""
    if not folder.is_dir():
        raise PipelineError(f"{folder}: upstream outputs not found (expected {UPSTREAM_PARTS})")
    found = {"dynhamr": folder / "dynhamr", "sam3d": folder / "sam3d"}
    for name, path in found.items():
        if not path.is_dir():
            raise PipelineError(f"{path}: not found (the {'Dyn-HaMR run' if name == 'dynhamr' else 'SAM 3D'} "
                                "output folder of this sequence)")
    poses = [folder / name for name in POSE_FILES if (folder / name).exists()]
    if not poses:
        raise PipelineError(f"{folder}: no object poses (expected ob_in_cam/ or poses.json)")
    found["poses"] = poses[0]
    return found


def unit_vector(value: Any, where: str):
    """A (3,) unit numpy vector from a list, or None; a PipelineError for anything else."""
    import numpy as np

    if value is None:
        return None
    try:
        vec = np.asarray(value, np.float64).reshape(3)
    except (TypeError, ValueError):
        raise PipelineError(f"{where}: gravity must be [x, y, z], got {value!r}") from None
    norm = float(np.linalg.norm(vec))
    if not np.isfinite(norm) or norm == 0:
        raise PipelineError(f"{where}: gravity must be a non-zero finite vector, got {value!r}")
    return vec / norm


def load_upstream_track(files: Mapping[str, Path], *, fps: float, side: str, width: int | None,
                        height: int | None, gravity_camera, backend: str, object_name: str,
                        n_frames: int | None = None, what: str = ""):
    """The perception HOITrack from a sequence's upstream files (`dynhamr`, `sam3d`, `poses`).

    Gravity is given in the camera frame and brought into Dyn-HaMR's world (the camera frame of
    frame 0 for a static camera). `n_frames` (when given) must match the Dyn-HaMR frame count.
    """
    import numpy as np

    from .upstream import UpstreamPaths, load_upstream

    paths = UpstreamPaths(Path(files["dynhamr"]), Path(files["sam3d"]), Path(files["poses"]))
    track = load_upstream(paths, fps=float(fps), side=side, width=width, height=height,
                          backend=backend, object_name=object_name)
    if n_frames is not None and track.n_frames != n_frames:
        raise FormatError(paths.dynhamr_run,
                          f"Dyn-HaMR has {track.n_frames} frames, but {what} has {n_frames}")
    if gravity_camera is not None:
        track.gravity = track.camera.world_to_cam[0, :3, :3].T @ np.asarray(gravity_camera, np.float64)
    return track


def require_upstream(source, dataset: str, frames: str) -> None:
    """Real-data perception comes from the user's upstream runs: say how to give them."""
    from c2dex_flow.flow.errors import PipelineError

    if "dynhamr" not in source.files:
        raise PipelineError(f"{dataset} {source.seq}: perception needs upstream outputs (Dyn-HaMR, SAM 3D, "
                            f"object tracker) on the chosen camera's {frames}: set the dataset option "
                            "upstream_root to a folder with <seq>/dynhamr, <seq>/sam3d, <seq>/ob_in_cam")
