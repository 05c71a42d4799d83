"""`load_robot_hand`: built-in hands by name, or a user's URDF/MJCF/YAML map by path."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import torch

from .errors import RobotDescriptionError
from .hand import RobotHand
from .handmap import read_hand_map, spec_without_map

BUILTIN = {
    ("inspire", "right"): "inspire_hand_right.yaml",
    ("inspire", "left"): "inspire_hand_left.yaml",
    ("shadow", "right"): "shadow_hand_right.yaml",
}


def asset_path(name: str) -> Path:
    """Path of a file shipped in `c2dex_flow/robot/assets`."""
    return Path(str(files("c2dex_flow.robot") / "assets" / name))


def load_robot_hand(name_or_path: str | Path, side: str | None = None,
                    keypoint_map: str | Path | None = None, clamp_coupled: bool = True,
                    dtype: torch.dtype = torch.float32) -> RobotHand:
    """Load "inspire" (right/left), "shadow" (right), or a path to a YAML hand map or to a
    URDF/MJCF file (its map: `keypoint_map`, else a sibling `<stem>.yaml`, else none).

    `clamp_coupled`: clamp mimic/coupled joints to their own limits in `expand`.
    `dtype`: storage dtype of the constants (float64 for full precision).
    """
    return RobotHand(_spec(name_or_path, side, keypoint_map), clamp_coupled, dtype)


def _spec(name_or_path: str | Path, side: str | None, keypoint_map: str | Path | None):
    key = str(name_or_path).lower()
    if key in {k for k, _ in BUILTIN}:
        wanted = side or "right"
        if (key, wanted) not in BUILTIN:
            sides = sorted(s for k, s in BUILTIN if k == key)
            raise RobotDescriptionError(f"{key}: no {wanted!r} hand (available: {sides})")
        return read_hand_map(asset_path(BUILTIN[key, wanted]), wanted)
    path = Path(name_or_path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such hand description or map "
                                f"(built-in names: inspire, shadow)")
    if path.suffix.lower() in (".yaml", ".yml"):
        return read_hand_map(path, side)
    if path.suffix.lower() not in (".urdf", ".xml", ".mjcf"):
        raise RobotDescriptionError(f"{path}: expected a .urdf, .xml/.mjcf or .yaml file")
    map_path = Path(keypoint_map) if keypoint_map else path.with_suffix(".yaml")
    if keypoint_map or map_path.is_file():
        spec = read_hand_map(map_path, side)
        if spec.source.resolve() != path.resolve():
            raise RobotDescriptionError(f"{map_path}: maps {spec.source}, not {path}")
        return spec
    return spec_without_map(path, side)
