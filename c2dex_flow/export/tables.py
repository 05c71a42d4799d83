"""CSV and NPZ forms of an export (docs/export.md): the same values as the bag's topics.

CSV: one row per frame — `frame`, `stamp_ns`, `t_s`, one column per joint (its name), then
`cmd.<motor>` (hardware order, when the hardware mapping applies), `wrist.{x,y,z,qx,qy,qz,qw}`
and `object.{…}` (world frame, ROS quaternion order), then `arm.<joint>` (with
`--robot`). NPZ: arrays `stamp_ns`, `joint_names`,
`q`, `cmd_names`, `cmd`, `wrist_pos`, `wrist_quat_xyzw`, `object_pos`, `object_quat_xyzw`,
`arm_joint_names`, `arm_q` (empty where absent) and `meta` (a JSON string: stage, hand, side, fps, frames, …).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from c2dex_flow.flow.tables import write_csv

from .prepare import Prepared

POSE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw")


def csv_header(prep: Prepared) -> list[str]:
    head = ["frame", "stamp_ns", "t_s", *prep.joint_names]
    if prep.cmd is not None:
        head += [f"cmd.{m}" for m in prep.cmd_names]
    head += [f"wrist.{f}" for f in POSE_FIELDS]
    if prep.obj_pos is not None:
        head += [f"object.{f}" for f in POSE_FIELDS]
    if prep.arm_q is not None:
        head += [f"arm.{n}" for n in prep.arm_names]
    return head


def csv_rows(prep: Prepared) -> Iterator[list]:
    """The rows under `csv_header`, one per frame."""
    t0 = int(prep.stamps_ns[0]) if prep.n_frames else 0
    for k in range(prep.n_frames):
        ns = int(prep.stamps_ns[k])
        row: list = [k, ns, (ns - t0) / 1e9, *prep.q[k]]
        if prep.cmd is not None:
            row += [*prep.cmd[k]]
        row += [*prep.wrist_pos[k], *prep.wrist_quat[k]]
        if prep.obj_pos is not None:
            row += [*prep.obj_pos[k], *prep.obj_quat[k]]
        if prep.arm_q is not None:
            row += [*prep.arm_q[k]]
        yield row


def write_csv_export(prep: Prepared, path: Path | str) -> None:
    """One row per frame through the shared writer (`flow.tables.write_csv`); floats written
    with repr (they read back exactly), lines ended by RFC 4180's CRLF."""
    write_csv(path, csv_header(prep), csv_rows(prep), float_format="{!r}", lineterminator="\r\n")


def write_npz(prep: Prepared, path: Path | str) -> None:
    """Arrays of the module docstring, uncompressed `.npz` (opened by a file handle, so numpy
    does not append a suffix to the temporary name)."""
    none3, none4 = np.zeros((0, 3)), np.zeros((0, 4))
    arrays = {"stamp_ns": prep.stamps_ns.astype(np.int64), "joint_names": np.array(prep.joint_names),
              "q": prep.q, "cmd_names": np.array(prep.cmd_names or [], dtype=str),
              "cmd": prep.cmd if prep.cmd is not None else np.zeros((0, 6)),
              "wrist_pos": prep.wrist_pos, "wrist_quat_xyzw": prep.wrist_quat,
              "object_pos": prep.obj_pos if prep.obj_pos is not None else none3,
              "object_quat_xyzw": prep.obj_quat if prep.obj_quat is not None else none4,
              "arm_joint_names": np.array(prep.arm_names or [], dtype=str),
              "arm_q": prep.arm_q if prep.arm_q is not None else np.zeros((0, 0)),
              "meta": np.array(json.dumps({**prep.meta, "topics": prep.topics}, sort_keys=True))}
    with open(path, "wb") as f:
        np.savez(f, **arrays)
