"""Export options and the per-frame arrays every writer emits (topics, columns, arrays)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from c2dex_flow.robot import inspire_hw

from .frames import mount_transform, mounted_wrist, ros_quaternions, wrist_link_name
from .trajectory import ExportError, ExportTrajectory

log = logging.getLogger(__name__)

FORMATS = ("rosbag2", "csv", "npz")
STORAGES = ("sqlite3", "mcap")
HARDWARE = ("auto", "on", "off")


@dataclass(frozen=True)
class ExportOptions:
    """How to export (docs/export.md, "Parameters")."""

    format: str = "rosbag2"                 # rosbag2 | csv | npz
    storage: str = "sqlite3"                # rosbag2 storage plugin: sqlite3 | mcap
    side: str | None = None                 # right | left; None: the trajectory's own side
    world_frame: str = "world"              # frame_id of every pose (the sequence's camera frame)
    mount: str | tuple[float, ...] = "none"  # none | g1 | (x, y, z, roll, pitch, yaw): wrist link → base
    wrist_frame: str | None = None          # name of what the wrist pose locates (default from mount)
    namespace: str = "/c2dex"               # topic prefix
    start_ns: int = 0                       # time stamp of frame 0, ns
    joint_prefix: str = ""                  # prepended to every joint name (Unitree URDFs: R_ / L_)
    hardware: str = "auto"                  # Inspire [0, 1] command topic: auto | on | off
    force: bool = False                     # replace an existing output

    def check(self) -> ExportOptions:
        for name, value, allowed in (("format", self.format, FORMATS), ("storage", self.storage, STORAGES),
                                     ("hardware", self.hardware, HARDWARE),
                                     ("side", self.side, (None, "right", "left"))):
            if value not in allowed:
                raise ExportError(f"{name} {value!r}: expected one of {', '.join(map(str, allowed))}")
        if not self.namespace.startswith("/") or self.namespace.endswith("/") and self.namespace != "/":
            raise ExportError(f"namespace {self.namespace!r}: expected '/name' (no trailing slash)")
        if not 0 <= int(self.start_ns) < 2**63:  # ROS time stamps are int64 ns
            raise ExportError(f"start time {self.start_ns} ns: must be in [0, 2^63)")
        if not self.world_frame:
            raise ExportError("world frame: the name must not be empty")
        return self

    def topic(self, name: str) -> str:
        return f"{self.namespace.rstrip('/')}/{name}"


@dataclass
class Prepared:
    """What the writers write, frame by frame (T frames)."""

    stamps_ns: np.ndarray               # (T,) int64
    joint_names: list[str]              # as exported (prefix applied)
    q: np.ndarray                       # (T, J)
    wrist_pos: np.ndarray               # (T, 3) in world_frame
    wrist_quat: np.ndarray              # (T, 4) x, y, z, w
    obj_pos: np.ndarray | None
    obj_quat: np.ndarray | None
    cmd_names: list[str] | None         # hardware order
    cmd: np.ndarray | None              # (T, 6) in [0, 1]
    world_frame: str
    wrist_frame: str
    topics: dict[str, str]              # role → topic
    meta: dict[str, str] = field(default_factory=dict)
    arm_names: list[str] | None = None  # the arm's joints (`with_arm`), topic role "arm"
    arm_q: np.ndarray | None = None     # (T, n) rad

    @property
    def n_frames(self) -> int:
        return int(len(self.stamps_ns))


def _want_hardware(traj: ExportTrajectory, mode: str) -> bool:
    if mode == "off":
        return False
    try:
        inspire_hw.check_inspire(traj.actuated, traj.hand)
    except inspire_hw.HardwareMappingError as exc:
        if mode == "on":
            raise ExportError(f"{traj.source or traj.hand}: {exc}") from None
        log.info("%s: not an Inspire hand, no hardware command topic", traj.hand)
        return False
    return True


def prepare(traj: ExportTrajectory, options: ExportOptions, info: dict[str, str] | None = None) -> Prepared:
    """The arrays to write for `traj` under `options` (raises ExportError on a bad request).
    Trusts `options` to have passed `ExportOptions.check()`: the entry points (`export_trajectory`,
    the CLI) run it once."""
    traj.check()
    side = options.side or traj.side
    if side != traj.side:
        raise ExportError(f"{traj.source or traj.hand}: a {traj.side}-hand trajectory cannot be exported "
                          f"as --side {side} (mirroring is not supported: retarget the {side} hand)")
    mount = mount_transform(options.mount, side, traj.hand)
    wrist_rot, wrist_pos = mounted_wrist(traj.wrist_rot, traj.wrist_transl, mount)
    cmd = cmd_names = None
    if _want_hardware(traj, options.hardware):
        cmd, clipped = inspire_hw.to_commands(inspire_hw.hardware_angles(traj.joint_names, traj.q))
        if clipped:
            log.warning("%s: %d of %d joint angles lie outside the Inspire's hardware ranges "
                        "(hands.md §1.8); their commands are clipped to [0, 1]",
                        traj.source or traj.hand, clipped, cmd.size)
        cmd_names = inspire_hw.motor_names(side)
    topics = {"joints": options.topic("joint_states"), "wrist": options.topic("wrist_pose")}
    if cmd is not None:
        topics["hardware"] = options.topic("inspire/cmd")
    if traj.has_object:
        topics["object"] = options.topic("object_pose")
    if traj.has_arm:
        topics["arm"] = options.topic(f"{traj.arm_robot}/joint_states")
    wrist_frame = options.wrist_frame or wrist_link_name(options.mount, side)
    meta = {"stage": traj.stage, "source": traj.source, "hand": traj.hand, "side": side,
            "fps": repr(float(traj.fps)), "frames": str(traj.n_frames), "world_frame": options.world_frame,
            "wrist_frame": wrist_frame, "mount": _mount_text(options.mount),
            "start_ns": str(int(options.start_ns))}
    if traj.has_arm:
        meta["arm_robot"] = traj.arm_robot
        meta["arm_joints"] = ",".join(traj.arm_names)
    if cmd_names is not None:
        meta["hardware_motor_ids"] = ",".join(map(str, inspire_hw.motor_ids(side)))
    meta.update(info or {})
    return Prepared(traj.stamps_ns(options.start_ns), [options.joint_prefix + n for n in traj.joint_names],
                    traj.q.copy(), wrist_pos, ros_quaternions(wrist_rot),
                    traj.obj_transl.copy() if traj.has_object else None,
                    ros_quaternions(traj.obj_rot) if traj.has_object else None,
                    cmd_names, cmd, options.world_frame, wrist_frame, topics, meta,
                    list(traj.arm_names) if traj.has_arm else None,
                    traj.arm_q.copy() if traj.has_arm else None)


def _mount_text(mount: str | Sequence[float]) -> str:
    return mount if isinstance(mount, str) else " ".join(repr(float(v)) for v in np.ravel(mount))
