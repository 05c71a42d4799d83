"""Baseline retargeters, same inputs and output (`RobotTrajectory`) as the C2Dex solve."""

from .dex import DexRetargetConfig, dex_retarget, kinematic_urdf
from .geort import (
    GeoRTConfig,
    GeoRTModel,
    geort_retarget,
    load_geort,
    save_geort,
    train_geort,
    train_geort_hand,
)

__all__ = [
    "DexRetargetConfig",
    "GeoRTConfig",
    "GeoRTModel",
    "dex_retarget",
    "geort_retarget",
    "kinematic_urdf",
    "load_geort",
    "save_geort",
    "train_geort",
    "train_geort_hand",
]
