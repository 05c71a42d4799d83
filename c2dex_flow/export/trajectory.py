"""What an export writes, independent of the stage it came from: joints by name, wrist and
object poses in the pipeline's world frame, the frame rate (docs/export.md).

`from_retargeted` takes the retargeting result (`robot.parquet`), which already holds every
joint by name; `from_executed` takes the simulated result (`executed.parquet`), which holds
the measured actuated joints only, and fills in the coupled (mimic) joints with the hand's
coupling rule; `from_commanded` the open-loop replay's commands (`commands.parquet`: the servo
targets with the grip's press, the wrist targets), filled in alike. Each refuses an empty or
failed trajectory with an `ExportError` (one line).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from c2dex_flow.joints import MissingJoints, joint_columns

STAGES = ("executed", "commanded", "retargeted")


class ExportError(ValueError):
    """An export that cannot be made; the message is one line naming the artifact and problem."""


@dataclass
class ExportTrajectory:
    """One hand's trajectory ready to export (T frames, J joints)."""

    stage: str                      # executed | commanded | retargeted
    source: str                     # the artifact it came from (for messages and metadata)
    hand: str                       # `RobotHand.ref` (what `load_robot_hand` accepts)
    side: str                       # right | left
    fps: float
    joint_names: list[str]          # the full joint vector (coupled joints included)
    actuated: list[str]             # the actuated joints (a subset of joint_names)
    q: np.ndarray                   # (T, J) rad / m
    wrist_rot: np.ndarray           # (T, 3, 3) the hand's `base` frame → world
    wrist_transl: np.ndarray        # (T, 3)
    obj_rot: np.ndarray | None = None       # (T, 3, 3) object → world
    obj_transl: np.ndarray | None = None    # (T, 3)
    arm_robot: str = ""                     # the arm that carries the hand (`with_arm`), e.g. g1
    arm_names: list[str] | None = None      # its joints (rad), (T, n) in `arm_q`
    arm_q: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return int(len(self.q))

    @property
    def has_arm(self) -> bool:
        return self.arm_q is not None

    @property
    def has_object(self) -> bool:
        return self.obj_rot is not None

    def stamps_ns(self, start_ns: int = 0) -> np.ndarray:
        """(T,) int64 time stamps: start + round(k · 1e9 / fps) ns for frame k."""
        k = np.arange(self.n_frames, dtype=np.float64)
        return int(start_ns) + np.round(k * 1e9 / self.fps).astype(np.int64)

    def check(self) -> ExportTrajectory:
        """Raise ExportError unless the trajectory can be exported (frames, shapes, finite values)."""
        where = self.source or f"<{self.stage} trajectory>"
        T = self.n_frames
        if T == 0:
            raise ExportError(f"{where}: the {self.stage} trajectory has no frames; nothing to export")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ExportError(f"{where}: frame rate {self.fps!r} is not a positive number")
        shapes = {"joints": (self.q.shape, (T, len(self.joint_names))),
                  "wrist_rot": (self.wrist_rot.shape, (T, 3, 3)),
                  "wrist_transl": (self.wrist_transl.shape, (T, 3))}
        if self.has_object:
            shapes["obj_rot"] = (self.obj_rot.shape, (T, 3, 3))
            shapes["obj_transl"] = (np.shape(self.obj_transl), (T, 3))
        if self.has_arm:
            shapes[f"{self.arm_robot} arm joints"] = (np.shape(self.arm_q), (T, len(self.arm_names or [])))
        for name, (got, want) in shapes.items():
            if tuple(got) != want:
                raise ExportError(f"{where}: {name} has shape {tuple(got)}, expected {want}")
        missing = [n for n in self.actuated if n not in self.joint_names]
        if missing:
            raise ExportError(f"{where}: actuated joints {missing} are not among the joints")
        arrays = {"joints": self.q, "wrist pose": np.concatenate(
            [self.wrist_rot.reshape(T, 9), self.wrist_transl], axis=1)}
        if self.has_object:
            arrays["object pose"] = np.concatenate([self.obj_rot.reshape(T, 9), self.obj_transl], axis=1)
        if self.has_arm:
            arrays["arm joints"] = self.arm_q
        for name, arr in arrays.items():
            bad = ~np.isfinite(arr).reshape(T, -1).all(axis=1)
            if bad.any():
                raise ExportError(f"{where}: the {self.stage} trajectory's {name} is NaN or inf from "
                                  f"frame {int(np.argmax(bad))} of {T} (a failed trajectory); "
                                  "nothing exported")
        return self


def from_retargeted(traj, obj_poses: np.ndarray | None = None, source: str = "") -> ExportTrajectory:
    """The retargeting result (`RobotTrajectory`), with the object poses (T, 4, 4) it was
    retargeted against (the reconstructed object, `hoi_solve`), if given."""
    rot = transl = None
    if obj_poses is not None:
        obj_poses = np.asarray(obj_poses, dtype=np.float64)
        rot, transl = obj_poses[:, :3, :3], obj_poses[:, :3, 3]
    return ExportTrajectory("retargeted", source, traj.hand, traj.side, float(traj.fps),
                            list(traj.full_joint_names), list(traj.actuated),
                            np.asarray(traj.q_full, dtype=np.float64),
                            np.asarray(traj.wrist_rot, dtype=np.float64),
                            np.asarray(traj.wrist_transl, dtype=np.float64), rot, transl).check()


def with_arm(traj: ExportTrajectory, arm, force: bool = False, source: str = "") -> ExportTrajectory:
    """`traj` with the arm joint trajectory `arm` (`io.arm_traj.ArmJointTrajectory`, from the
    `arm_ik` task) that carries its hand. Refused (ExportError, one line) when the arm cannot
    execute it (some frame unreachable, past a limit or in collision: docs/arm.md) unless
    `force`, or when the two disagree in frames, frame rate or side."""
    where = source or f"<{arm.robot} arm trajectory>"
    refuse_arm(arm, force, where)
    if arm.n_frames != traj.n_frames or abs(float(arm.fps) - float(traj.fps)) > 1e-9 or arm.side != traj.side:
        raise ExportError(f"{where}: the arm trajectory ({arm.n_frames} frames at {arm.fps} fps, "
                          f"{arm.side} arm) "
                          f"does not match the {traj.stage} one ({traj.n_frames} frames at {traj.fps} fps, "
                          f"{traj.side} hand)")
    traj.arm_robot, traj.arm_names = arm.robot, list(arm.joint_names)
    traj.arm_q = np.asarray(arm.q, dtype=np.float64)
    return traj.check()


def refuse_arm(arm, force: bool = False, where: str = "<arm trajectory>") -> None:
    """ExportError (one line) unless the arm trajectory is executable or `force` is given."""
    if not arm.executable and not force:
        raise ExportError(f"{where}: the {arm.robot} arm cannot execute this trajectory (arm_ik: not "
                          "executable); pass --force to export it anyway")


def refuse_failed(ex, where: str = "<executed trajectory>") -> None:
    """ExportError unless the executed trajectory (`Executed`) has frames and completed."""
    if ex.n_frames == 0:
        raise ExportError(f"{where}: the executed trajectory has no frames; nothing to export")
    if ex.status != "complete":
        bad = ~np.isfinite(np.asarray(ex.obj_transl)).all(axis=1)
        at = f" (NaN from frame {int(np.argmax(bad))} of {ex.n_frames})" if bad.any() else ""
        raise ExportError(f"{where}: the simulation ended '{ex.status}'{at}, a failed trajectory; "
                          "nothing exported")


def from_executed(ex, hand, fps: float, source: str = "") -> ExportTrajectory:
    """The simulated result (`Executed`: measured actuated joints in actuator order, named by
    `ex.joint_names`) on `hand` (a `RobotHand`), its coupled joints filled in by
    `hand.expand` (the hand's mimic rule). `fps`: the frame rate of the trajectory it executed.
    A trajectory whose simulation did not complete is refused. Load the hand with
    `dtype=torch.float64` (as the CLI does): a float32 hand rounds the mimic multipliers."""
    refuse_failed(ex, source or "<executed trajectory>")
    return _actuated("executed", source, hand, fps, ex.q, list(ex.joint_names), ex.wrist_rot,
                     ex.wrist_transl, ex.obj_rot, ex.obj_transl)


def from_commanded(cmd, hand, fps: float, source: str = "") -> ExportTrajectory:
    """What the open-loop replay commanded (`io.executed.Commands`: servo targets in actuator
    order with the grip's press, the wrist targets, the object trajectory planned against), on
    `hand`, the coupled joints filled in by `hand.expand` (load it with float64, as for
    `from_executed`)."""
    if cmd.n_frames == 0:
        raise ExportError(f"{source or '<commanded trajectory>'}: the commanded trajectory has no "
                          "frames; nothing to export")
    return _actuated("commanded", source, hand, fps, cmd.ctrl, list(cmd.joint_names), cmd.wrist_rot,
                     cmd.wrist_transl, cmd.obj_rot, cmd.obj_transl)


def _actuated(stage: str, source: str, hand, fps: float, q, names: list[str], wrist_rot, wrist_transl,
              obj_rot, obj_transl) -> ExportTrajectory:
    """An `ExportTrajectory` from actuated joints `q` (T, nu) named `names`, coupled joints
    filled in by the hand's rule; ExportError where `names` lack one of the hand's."""
    import torch

    try:
        q_act = joint_columns(names, np.asarray(q, dtype=np.float64), hand.joint_names)
    except MissingJoints as exc:
        raise ExportError(f"{source or f'<{stage} trajectory>'}: the {stage} joints {names} lack "
                          f"{exc.missing} of hand {hand.ref}") from None
    with torch.no_grad():
        q_full = hand.expand(torch.as_tensor(q_act, dtype=torch.float64)).numpy()
    return ExportTrajectory(stage, source, hand.ref, hand.side, float(fps), list(hand.full_joint_names),
                            list(hand.joint_names), q_full, np.asarray(wrist_rot, dtype=np.float64),
                            np.asarray(wrist_transl, dtype=np.float64), np.asarray(obj_rot, dtype=np.float64),
                            np.asarray(obj_transl, dtype=np.float64)).check()
