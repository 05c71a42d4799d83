"""The whole-arm trajectory the `arm_ik` task writes (issue 25; docs/arm.md).

Two tables in the artifact:

- `arm_q.parquet`: one row per frame, `frame` and one float64 column per arm joint (its name,
  e.g. `right_shoulder_pitch_joint`, rad), in the arm's joint order. Metadata `c2dex.*`:
  `joints` (JSON list), `fps`, `robot`, `side`, `executable` ("true"/"false"), `schema`.
- `arm_ik.parquet`: the per-frame verdicts, `frame`, `pos_err_mm`, `rot_err_deg`,
  `pos_margin_rad`, `vel_margin`, `speed_ratio`, `velocity_limited`, `min_distance_mm`,
  `collision`, `reachable`, `within_limits`, `ok`, `iterations` (`robot/arm/ik.py`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from .errors import FormatError

SCHEMA = "arm_q/1"
JOINTS_TABLE = "arm_q"
IK_TABLE = "arm_ik"
IK_COLUMNS = (
    "pos_err_mm",
    "rot_err_deg",
    "pos_margin_rad",
    "vel_margin",
    "speed_ratio",
    "velocity_limited",
    "min_distance_mm",
    "collision",
    "reachable",
    "within_limits",
    "ok",
    "iterations",
)


@dataclass
class ArmJointTrajectory:
    """Arm joint angles per frame: `q` (T, n) rad by `joint_names`, at `fps`."""

    robot: str
    side: str
    joint_names: list[str]
    q: np.ndarray
    fps: float
    executable: bool

    @property
    def n_frames(self) -> int:
        return len(self.q)


def write_arm_traj(out, traj: ArmJointTrajectory, result) -> None:
    """Both tables: the joint trajectory and `result`'s (an `ArmTrajectory`) verdicts."""
    T = traj.n_frames
    frame = np.arange(T, dtype=np.int64)
    out.write_table(
        JOINTS_TABLE,
        {"frame": frame, **{n: traj.q[:, i].astype(np.float64) for i, n in enumerate(traj.joint_names)}},
        {
            "joints": json.dumps(traj.joint_names),
            "fps": repr(float(traj.fps)),
            "robot": traj.robot,
            "side": traj.side,
            "executable": "true" if traj.executable else "false",
            "schema": SCHEMA,
        },
    )
    out.write_table(
        IK_TABLE,
        {
            "frame": frame,
            "pos_err_mm": 1000.0 * result.pos_err,
            "rot_err_deg": result.rot_err_deg,
            "pos_margin_rad": result.pos_margin,
            "vel_margin": result.vel_margin,
            "speed_ratio": result.speed_ratio,
            "velocity_limited": result.velocity_limited.astype(bool),
            "min_distance_mm": 1000.0 * result.min_distance,
            "collision": result.collision.astype(bool),
            "reachable": result.reachable.astype(bool),
            "within_limits": result.within_limits.astype(bool),
            "ok": result.ok.astype(bool),
            "iterations": result.iterations.astype(np.int64),
        },
    )


def read_arm_traj(artifact) -> ArmJointTrajectory:
    """The joint trajectory of an `arm_ik` artifact (FormatError naming the file when malformed)."""
    from c2dex_flow.flow.tables import table_metadata

    path = artifact.file(f"{JOINTS_TABLE}.parquet")
    meta = table_metadata(path)
    if meta.get("schema") != SCHEMA:
        raise FormatError(path, f"schema {meta.get('schema')!r}, expected {SCHEMA!r}")
    try:
        names = json.loads(meta["joints"])
        fps = float(meta["fps"])
        t = artifact.table(JOINTS_TABLE)
        q = np.stack([np.asarray(t[n], np.float64) for n in names], axis=1)
    except (KeyError, ValueError, TypeError) as err:
        raise FormatError(path, f"missing or malformed joint columns or metadata ({err})") from None
    if not np.isfinite(q).all():
        raise FormatError(path, "joint angles contain NaN or inf")
    return ArmJointTrajectory(
        meta.get("robot", ""), meta.get("side", ""), names, q, fps, meta.get("executable") == "true"
    )


def read_arm_ik(artifact) -> dict[str, np.ndarray]:
    """The per-frame verdict table of an `arm_ik` artifact."""
    t = artifact.table(IK_TABLE)
    missing = [c for c in IK_COLUMNS if c not in t]
    if missing:
        raise FormatError(artifact.file(f"{IK_TABLE}.parquet"), f"columns {missing} missing")
    return {c: np.asarray(t[c]) for c in ("frame", *IK_COLUMNS)}


__all__ = ["IK_COLUMNS", "ArmJointTrajectory", "read_arm_ik", "read_arm_traj", "write_arm_traj"]
