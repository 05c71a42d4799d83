"""Robot output: executed, commanded or retargeted trajectories as ROS 2 bags, CSV or NPZ
(docs/export.md).

`from_executed` / `from_commanded` / `from_retargeted` build an `ExportTrajectory` (refusing empty or failed
ones); `export_trajectory(traj, path, ExportOptions(...))` checks the request once and writes it
atomically (`write_export`: the same, for a caller that checked first). The Inspire's
hardware command mapping is `c2dex_flow.robot.inspire_hw`.
"""

from .api import check_output, export_trajectory, write_export
from .frames import G1_RIGHT_MOUNT, mount_transform, ros_quaternions
from .prepare import FORMATS, STORAGES, ExportOptions, Prepared, prepare
from .trajectory import (
    STAGES,
    ExportError,
    ExportTrajectory,
    from_commanded,
    from_executed,
    from_retargeted,
    refuse_arm,
    refuse_failed,
    with_arm,
)

__all__ = [
    "FORMATS",
    "G1_RIGHT_MOUNT",
    "STAGES",
    "STORAGES",
    "ExportError",
    "ExportOptions",
    "ExportTrajectory",
    "Prepared",
    "check_output",
    "export_trajectory",
    "from_commanded",
    "from_executed",
    "from_retargeted",
    "mount_transform",
    "prepare",
    "refuse_arm",
    "refuse_failed",
    "ros_quaternions",
    "with_arm",
    "write_export",
]
