"""A ROS 2 bag (rosbag2, sqlite3 or mcap storage) written with `rosbags` (docs/export.md).

Topics (namespace `/c2dex` by default), one message per frame, each stamped with the frame's
time (header stamp = bag time stamp):

- `<ns>/joint_states`  sensor_msgs/msg/JointState: every joint by name, position only;
- `<ns>/inspire/cmd`   sensor_msgs/msg/JointState: the Inspire's 6 motors in hardware order,
                       position = the [0, 1] command (1 open, 0 closed);
- `<ns>/wrist_pose`    geometry_msgs/msg/PoseStamped in the world frame;
- `<ns>/object_pose`   geometry_msgs/msg/PoseStamped in the world frame;
- `<ns>/g1/joint_states` sensor_msgs/msg/JointState: the arm carrying the hand (`--robot g1`),
                       its joints by name, position only.

The bag's `custom_data` (metadata.yaml) holds `c2dex.*` entries: stage, source artifact, hand,
side, fps, frame names, mount.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .prepare import Prepared

ROS_DISTRO_STORE = "ROS2_HUMBLE"
JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


def typestore():
    """The ROS 2 Humble message definitions of `rosbags`."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, ROS_DISTRO_STORE))


def write_rosbag2(prep: Prepared, path: Path | str, storage: str = "sqlite3") -> None:
    """Write `prep` as a rosbag2 folder at `path` (which must not exist; see atomic_output)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = typestore()
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    JointState = ts.types[JOINT_STATE]
    PoseStamped = ts.types[POSE_STAMPED]
    Pose = ts.types["geometry_msgs/msg/Pose"]
    Point = ts.types["geometry_msgs/msg/Point"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    empty = np.zeros(0, dtype=np.float64)

    def header(ns: int, frame: str):
        return Header(stamp=Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000)),
                      frame_id=frame)

    def pose_msg(ns: int, pos: np.ndarray, quat: np.ndarray):
        x, y, z, w = (float(v) for v in quat)
        return PoseStamped(header=header(ns, prep.world_frame), pose=Pose(
            position=Point(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
            orientation=Quaternion(x=x, y=y, z=z, w=w)))

    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    with Writer(Path(path), version=Writer.VERSION_LATEST, storage_plugin=plugin) as writer:
        for key, value in prep.meta.items():
            writer.set_custom_data(f"c2dex.{key}", str(value))
        conns = {"joints": writer.add_connection(prep.topics["joints"], JOINT_STATE, typestore=ts),
                 "wrist": writer.add_connection(prep.topics["wrist"], POSE_STAMPED, typestore=ts)}
        if prep.cmd is not None:
            conns["hardware"] = writer.add_connection(prep.topics["hardware"], JOINT_STATE, typestore=ts)
        if prep.obj_pos is not None:
            conns["object"] = writer.add_connection(prep.topics["object"], POSE_STAMPED, typestore=ts)
        if prep.arm_q is not None:
            conns["arm"] = writer.add_connection(prep.topics["arm"], JOINT_STATE, typestore=ts)
        for k in range(prep.n_frames):
            ns = int(prep.stamps_ns[k])
            msgs = {"joints": (JointState(header=header(ns, ""), name=list(prep.joint_names),
                                          position=prep.q[k].astype(np.float64), velocity=empty,
                                          effort=empty), JOINT_STATE),
                    "wrist": (pose_msg(ns, prep.wrist_pos[k], prep.wrist_quat[k]), POSE_STAMPED)}
            if prep.cmd is not None:
                msgs["hardware"] = (JointState(header=header(ns, ""), name=list(prep.cmd_names),
                                               position=prep.cmd[k].astype(np.float64), velocity=empty,
                                               effort=empty), JOINT_STATE)
            if prep.obj_pos is not None:
                msgs["object"] = (pose_msg(ns, prep.obj_pos[k], prep.obj_quat[k]), POSE_STAMPED)
            if prep.arm_q is not None:
                msgs["arm"] = (JointState(header=header(ns, ""), name=list(prep.arm_names),
                                          position=prep.arm_q[k].astype(np.float64), velocity=empty,
                                          effort=empty), JOINT_STATE)
            for role, (msg, msgtype) in msgs.items():
                writer.write(conns[role], ns, ts.serialize_cdr(msg, msgtype))
