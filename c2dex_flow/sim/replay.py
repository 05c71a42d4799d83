"""Open-loop execution of a robot trajectory in a scene → the executed trajectory.

Frame 0 is the reference state of frame 0 (the object at its true initial pose); each
following frame applies that frame's servo targets for one frame's time while the wrist
target moves from the previous frame's pose to this frame's (`BatchSim`). A diverging
simulation stops the execution: the remaining frames stay NaN and the trajectory is marked
`status="unstable"` (a failure for the metrics, never a crash).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .batch import BatchSim, Reference


@dataclass
class Executed:
    """What happened in the simulator, per frame (T frames)."""

    obj_rot: np.ndarray         # (T, 3, 3) object → world (NaN after a divergence)
    obj_transl: np.ndarray      # (T, 3)
    q: np.ndarray               # (T, nu) measured actuated joints, actuator order
    wrist_rot: np.ndarray       # (T, 3, 3) measured hand base → world
    wrist_transl: np.ndarray    # (T, 3)
    force: np.ndarray           # (T,) total hand → object normal force, N
    n_contacts: np.ndarray      # (T,) hand–object contact points
    tip_force: np.ndarray       # (T, 5) normal force on each fingertip link, N
    status: str = "complete"    # complete | unstable | terminated
    joint_names: list[str] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return len(self.obj_transl)

    @property
    def valid(self) -> bool:
        return self.status == "complete" and bool(np.isfinite(self.obj_transl).all())

    def summary(self) -> dict:
        held = self.n_contacts > 0
        return {"status": self.status, "frames": int(self.n_frames),
                "contact_frames": int(held.sum()),
                "mean_force_n": float(np.nanmean(self.force)) if len(self.force) else 0.0,
                "max_force_n": float(np.nanmax(self.force)) if len(self.force) else 0.0}


#: A residual: (env, frame k about to be executed) → (ctrl, wrist orientation (rotation
#: matrices or wxyz quaternions, as `BatchSim.step` takes), wrist_transl) targets.
Driver = Callable[[BatchSim, int], tuple[np.ndarray, np.ndarray, np.ndarray]]


def record(sim: BatchSim, env: int, T: int, drive: Callable[[int], tuple]) -> Executed:
    """Run copy `env` of `sim` from its current state for frames 1 … T−1 with `drive(k)`
    giving every copy's targets of frame k (arrays for all copies); returns copy `env`'s
    executed trajectory."""
    nu = sim.model.nu
    ex = Executed(np.full((T, 3, 3), np.nan), np.full((T, 3), np.nan), np.full((T, nu), np.nan),
                  np.full((T, 3, 3), np.nan), np.full((T, 3), np.nan), np.zeros(T), np.zeros(T, int),
                  np.zeros((T, 5)), joint_names=list(sim.index.ctrl_joints))

    def keep(k: int) -> None:
        r, t = sim.object_pose()
        wr, wt = sim.wrist_pose()
        ex.obj_rot[k], ex.obj_transl[k] = r[env], t[env]
        ex.wrist_rot[k], ex.wrist_transl[k] = wr[env], wt[env]
        ex.q[k] = sim.joints()[env]
        ex.force[k], ex.n_contacts[k] = sim.force[env], sim.n_contacts[env]
        ex.tip_force[k] = sim.tip_force[env]

    keep(0)
    for k in range(1, T):
        sim.step(*drive(k))
        if sim.diverged[env]:
            ex.status = "unstable"
            break
        keep(k)
    return ex


def replay(sim: BatchSim, ref: Reference) -> Executed:
    """Open-loop replay of `ref` in copy 0 of `sim` (see module)."""
    sim.reset([0], ref, [0])
    n = sim.n

    def drive(k: int):
        return (np.repeat(ref.ctrl[k][None], n, 0), np.repeat(ref.wrist_rot[k][None], n, 0),
                np.repeat(ref.wrist_transl[k][None], n, 0))

    return record(sim, 0, ref.n_frames, drive)
