"""synthhoi-v3 motions: manipulation over most of the sequence.

approach (short) → close → lift → move (carry + rotate) → hold (in the air) → place →
release, or, in the other sequences, the hold lasts to the end (a pick-up-and-hold clip).
The object's path is planned first (`plan_object_motion`), long enough that an object that
never moved fails the end-to-end thresholds; the hand follows it with v1's approach and
release (`hand_motion`). v2's within-hold slip / finger motion / regrasp are applied on top
by `motion.script_motion_v2`. Hand poses use the MANO convention (see `motion`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..metrics.execution import execution_metrics
from .config import MotionV3
from .grasp import Grasp
from .motion import Motion, hand_in_object_frame, hand_in_world, smoothstep

PHASES_V3 = ("approach", "close", "lift", "move", "hold", "place", "release")


@dataclass
class ObjectPlan:
    """The object's trajectory and the phase bookkeeping of one v3 sequence."""

    object_poses: np.ndarray               # (T, 4, 4) object → world
    phases: dict[str, tuple[int, int]]     # name → [start, end); place/release [T, T] when absent
    held: np.ndarray                       # (T,) bool
    info: dict                             # what was drawn and measured (meta.json "motion")

    @property
    def placed(self) -> bool:
        return self.phases["place"][0] < self.phases["place"][1]


def _split(n: int, cfg: MotionV3, placed: bool, rng: np.random.Generator) -> dict[str, tuple[int, int]]:
    names = PHASES_V3 if placed else PHASES_V3[:5]
    shares = {name: getattr(cfg, f"{name}_share") for name in names}
    weights = np.array([rng.uniform(*shares[name]) for name in names])
    counts = np.maximum(4, np.floor(weights / weights.sum() * n)).astype(int)
    counts[names.index("hold")] += n - counts.sum()  # rounding goes to the hold
    bounds = np.concatenate([[0], np.cumsum(counts)])
    phases = {name: (int(bounds[i]), int(bounds[i + 1])) for i, name in enumerate(names)}
    for name in PHASES_V3[len(names):]:
        phases[name] = (n, n)
    return phases


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R, t
    return out


def _segment(a: np.ndarray, b: np.ndarray, n: int, rot_share: float = 1.0) -> np.ndarray:
    """(n, 4, 4) smooth (smoothstep) poses from a to b, a excluded, b included; the rotation
    completes within the first `rot_share` of the segment."""
    x = (np.arange(n) + 1) / n
    s_t = smoothstep(x)
    s_r = smoothstep(np.minimum(1.0, x / rot_share))
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([a[:3, :3], b[:3, :3]])))
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = slerp(s_r).as_matrix()
    out[:, :3, 3] = a[:3, 3] + (b[:3, 3] - a[:3, 3]) * s_t[:, None]
    return out


def static_errors(object_poses: np.ndarray) -> tuple[float, float]:
    """(ATE-position m, ATE-rotation rad) of an object that never leaves its first pose,
    by the project's execution metric."""
    static = np.repeat(object_poses[:1], len(object_poses), axis=0)
    m = execution_metrics(static[:, :3, :3], static[:, :3, 3], object_poses[:, :3, :3],
                          object_poses[:, :3, 3])
    return m.ate_pos_m, m.ate_rot_rad


def _draw(rest: np.ndarray, n: int, fps: float, cfg: MotionV3, rng: np.random.Generator) -> ObjectPlan:
    placed = bool(rng.random() < cfg.place_prob)
    phases = _split(n, cfg, placed, rng)
    R0 = Rotation.from_matrix(rest[:3, :3])
    lift = rng.uniform(*cfg.lift_m)
    lifted = _pose(rest[:3, :3], rest[:3, 3] + [0.0, 0.0, lift])
    heading = rng.uniform(-np.pi, np.pi)
    carry = rng.uniform(*cfg.carry_m)
    dz = rng.uniform(-cfg.carry_dz_m, cfg.carry_dz_m)
    yaw = rng.uniform(*cfg.yaw_rad) * rng.choice([-1.0, 1.0])
    tilt_axis = rng.uniform(-np.pi, np.pi)
    tilt = rng.uniform(*cfg.tilt_rad)
    R_tilt = Rotation.from_rotvec(tilt * np.array([np.cos(tilt_axis), np.sin(tilt_axis), 0.0]))
    carried = _pose((Rotation.from_rotvec([0, 0, yaw]) * R_tilt * R0).as_matrix(),
                    lifted[:3, 3] + [carry * np.cos(heading), carry * np.sin(heading), dz])
    drift = rng.normal(size=3)
    drift *= rng.uniform(0, cfg.hold_drift_m) / np.linalg.norm(drift)
    turn = rng.uniform(-cfg.hold_turn_rad, cfg.hold_turn_rad)
    hold_end = _pose((Rotation.from_rotvec([0, 0, turn]) * Rotation.from_matrix(carried[:3, :3])).as_matrix(),
                     carried[:3, 3] + drift)
    obj = np.tile(rest, (n, 1, 1))
    (l0, l1), (m0, m1), (h0, h1) = phases["lift"], phases["move"], phases["hold"]
    obj[l0:l1] = _segment(rest, lifted, l1 - l0)
    obj[m0:m1] = _segment(lifted, carried, m1 - m0)
    obj[h0:h1] = _segment(carried, hold_end, h1 - h0)
    if placed:
        # back on the table, upright (yaw only), the tilt undone before it touches down
        placed_pose = _pose((Rotation.from_rotvec([0, 0, yaw + turn]) * R0).as_matrix(),
                            np.array([hold_end[0, 3], hold_end[1, 3], rest[2, 3]]))
        p0, p1 = phases["place"]
        obj[p0:p1] = _segment(hold_end, placed_pose, p1 - p0, rot_share=0.7)
        obj[p1:] = placed_pose
    held = np.zeros(n, bool)
    held[phases["close"][1] - 1:phases["release"][0]] = True  # from the frame the fingers close
    ate_pos, ate_rot = static_errors(obj)
    step = np.linalg.norm(np.diff(obj[:, :3, 3], axis=0), axis=1)
    turn_step = np.linalg.norm(Rotation.from_matrix(obj[1:, :3, :3] @ np.swapaxes(obj[:-1, :3, :3], 1, 2))
                               .as_rotvec(), axis=1)
    moving = step > 1e-9
    info = {"placed": placed, "lift_m": lift, "carry_m": carry, "carry_heading_rad": heading,
            "carry_dz_m": dz, "yaw_rad": yaw, "tilt_rad": tilt, "hold_drift_m": float(np.linalg.norm(drift)),
            "hold_turn_rad": turn,
            "travel_m": float(step.sum()), "turn_rad": float(turn_step.sum()),
            "max_displacement_m": float(np.linalg.norm(obj[:, :3, 3] - obj[0, :3, 3], axis=1).max()),
            "mean_speed_m_s": float(step.sum() * fps / (n - 1)),
            "moving_speed_m_s": float(step[moving].mean() * fps) if moving.any() else 0.0,
            "mean_turn_rate_rad_s": float(turn_step.sum() * fps / (n - 1)),
            "static_ate_pos_m": ate_pos, "static_ate_rot_rad": ate_rot}
    return ObjectPlan(obj, phases, held, info)


def plan_object_motion(rest: np.ndarray, n_frames: int, fps: float, cfg: MotionV3, rng: np.random.Generator,
                       mesh_vertices: np.ndarray) -> ObjectPlan:
    """Draw the object's path until the never-moved object fails by the margins and the object
    never dips into the table (mesh_vertices: object frame)."""
    for tries in range(1, cfg.tries + 1):
        plan = _draw(rest, n_frames, fps, cfg, rng)
        lowest = np.einsum("tij,vj->tvi", plan.object_poses[:, :3, :3], mesh_vertices)[..., 2].min(axis=1) \
            + plan.object_poses[:, 2, 3]
        far = (plan.info["static_ate_pos_m"] > cfg.static_margin_m
               or plan.info["static_ate_rot_rad"] > cfg.static_margin_rad)
        if far and lowest.min() > -1e-4:
            plan.info["tries"] = tries
            return plan
    raise RuntimeError(f"no v3 object path passed its checks in {cfg.tries} draws ({n_frames} frames)")


def hand_motion(plan: ObjectPlan, grasp: Grasp, wrist: np.ndarray, fps: float, rng: np.random.Generator,
                open_pose: np.ndarray) -> Motion:
    """The hand for an object plan: v1's approach (12–18 cm away, fingers open) and close, the
    grasp held rigidly while held, and, when placed, v1's release (fingers open, then retreat)."""
    pose, rel_rot, rel_t = hand_in_object_frame(grasp, plan.phases, open_pose, len(plan.object_poses), rng)
    rot, transl = hand_in_world(plan.object_poses, rel_rot, rel_t, wrist)
    return Motion(fps, plan.object_poses.copy(), pose, rot, transl, plan.held.copy(), dict(plan.phases))
