"""Whole-arm IK of a hand-base trajectory: joint angles per frame, and whether they execute.

Input: targets (T, 4, 4), poses of the hand's `base` frame in the robot base frame (the G1
pelvis; `placement.py` turns a demonstration into that), at `fps` frames per second.

Per frame: damped least squares (`solver.solve`) from the previous frame's solution, inside
the position limits, with the relevant contacts nearer than `safety_distance` pushed apart in
the null space of the pose (rows n·(J₂ − J₁) dq = safety − d from MuJoCo's contacts: the
redundancy clears what it can, the rest is reported); the first frame tries `seeds` starts
and keeps the best converged one that is clear of contacts.

Velocity limits: if the solution moves some joint faster than its limit allows in 1/fps,
the frame is marked `velocity_limited` (with `speed_ratio`, the needed speed over the limit)
and solved again inside the box that the velocity limits leave around the previous frame —
the output never exceeds a limit, and its pose errors are those of the velocity-feasible
angles, so a frame that had to be held back reports the error it carries.
`required_time_scale` = the largest speed ratio: slowing the demonstration by that factor
would have removed every velocity clamp.

A frame is `reachable` within `pos_tol` (m) and `rot_tol_deg`; `ok` when reachable, inside
both limits and free of collisions (a relevant contact with distance < 0); the trajectory is
`executable` when every frame is ok.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ArmInputError, check_poses, check_positive, check_vector
from .model import ArmModel, Table
from .solver import Solution, SolveConfig, pose_error, solve


@dataclass(frozen=True)
class ArmIKConfig:
    """Tolerances of a reachable frame (`pos_tol` m, `rot_tol_deg`), the solver settings, the
    first frame's iterations and number of starts (`seeds`, drawn with `seed`), the collision
    push (`avoid_collisions`, `safety_distance` m, row weight `collision_weight`)."""

    pos_tol: float = 0.01
    rot_tol_deg: float = 5.0
    solve: SolveConfig = field(default_factory=SolveConfig)
    first_iters: int = 200
    seeds: int = 16
    seed: int = 0
    avoid_collisions: bool = True
    safety_distance: float = 0.01
    collision_weight: float = 1.0


@dataclass
class ArmTrajectory:
    """Per frame (T,): `q` (T, n) rad, `pos_err` m, `rot_err_deg`, `pos_margin` (rad, the
    nearest joint's distance to its position limit), `vel_margin` (1 − the largest |q̇|/limit;
    frame 0: 1), `speed_ratio` (needed speed / limit before the clamp), `velocity_limited`,
    `min_distance` (m, nearest relevant contact, capped at the model's margin), `collision`,
    `reachable`, `within_limits`, `ok`, `iterations`. `executable`: every frame ok."""

    joint_names: list[str]
    fps: float
    q: np.ndarray
    pos_err: np.ndarray
    rot_err_deg: np.ndarray
    pos_margin: np.ndarray
    vel_margin: np.ndarray
    speed_ratio: np.ndarray
    velocity_limited: np.ndarray
    min_distance: np.ndarray
    collision: np.ndarray
    reachable: np.ndarray
    within_limits: np.ndarray
    ok: np.ndarray
    iterations: np.ndarray

    FRAME_FIELDS = ("q", "pos_err", "rot_err_deg", "pos_margin", "vel_margin", "speed_ratio",
                    "velocity_limited", "min_distance", "collision", "reachable", "within_limits", "ok",
                    "iterations")

    def columns(self) -> dict[str, np.ndarray]:
        """The per-frame arrays by name (`q` is (T, n)), for a table writer."""
        return {name: getattr(self, name) for name in self.FRAME_FIELDS}

    @property
    def executable(self) -> bool:
        return bool(self.ok.all())

    @property
    def required_time_scale(self) -> float:
        return float(max(1.0, self.speed_ratio.max()))

    def summary(self) -> dict:
        """Sequence-level numbers (plain Python types, JSON-ready)."""
        return {"frames": int(len(self.q)), "fps": self.fps, "executable": self.executable,
                "ok_fraction": float(self.ok.mean()), "reachable_fraction": float(self.reachable.mean()),
                "collision_frames": int(self.collision.sum()),
                "velocity_limited_frames": int(self.velocity_limited.sum()),
                "required_time_scale": self.required_time_scale,
                "max_pos_err_m": float(self.pos_err.max()), "max_rot_err_deg": float(self.rot_err_deg.max()),
                "min_pos_margin_rad": float(self.pos_margin.min()),
                "min_vel_margin": float(self.vel_margin.min()),
                "min_distance_m": float(self.min_distance.min()),
                "mean_iterations": float(self.iterations.mean())}


def solve_trajectory(arm: ArmModel, targets: np.ndarray, fps: float, config: ArmIKConfig | None = None,
                     table: Table | None = None, q_start: np.ndarray | None = None,
                     fixed: dict[str, np.ndarray] | None = None) -> ArmTrajectory:
    """IK of `targets` (T, 4, 4) hand-base poses in the robot base frame at `fps` (Hz); `table`
    is placed for the collision checks; `q_start` (n,) replaces the first frame's seeds;
    `fixed`: model joint name → (T,) values of joints outside the IK's variables (the hand's
    fingers, as the trajectory moves them) for each frame's collision checks (default: held
    at the model's posture, fingers open)."""
    cfg = ArmIKConfig() if config is None else config
    targets = check_poses("targets", targets)
    fps = check_positive("fps", fps)
    if q_start is not None:
        q_start = check_vector("q_start", q_start, arm.n)
    saved = arm.qpos0.copy()
    try:
        return _solve(arm, targets, fps, cfg, table, q_start, fixed)
    finally:
        arm.qpos0[:] = saved          # the fixed joints' posture is this call's only


def _solve(arm: ArmModel, targets: np.ndarray, fps: float, cfg: ArmIKConfig, table: Table | None,
           q_start: np.ndarray | None, fixed: dict[str, np.ndarray] | None) -> ArmTrajectory:
    arm.set_table(table)
    n_frames, n = len(targets), arm.n
    posture = _posture(arm, fixed, n_frames)
    step = arm.velocity / fps  # rad per frame
    out_q = np.empty((n_frames, n))
    speed = np.zeros(n_frames)
    limited = np.zeros(n_frames, dtype=bool)
    iters = np.zeros(n_frames, dtype=int)
    extra = _collision_rows(arm, cfg) if cfg.avoid_collisions else None
    for t in range(n_frames):
        target = targets[t:t + 1]
        posture(t)
        if t == 0:
            start = _first_frame(arm, target, cfg, q_start)
            sol = solve(arm.chain, target, start.q, arm.lower, arm.upper, arm.rest, cfg.solve, extra)
            iters[t] = start.iters[0] + sol.iters[0]  # the chosen start's, then the push's
            out_q[t] = sol.q[0]
            continue
        prev = out_q[t - 1][None]
        sol = solve(arm.chain, target, prev, arm.lower, arm.upper, arm.rest, cfg.solve, extra)
        iters[t] = sol.iters[0]
        ratio = float(np.max(np.abs(sol.q[0] - prev[0]) / step))
        speed[t] = ratio
        if ratio > 1.0:
            limited[t] = True
            lo = np.maximum(arm.lower, prev - step)
            hi = np.minimum(arm.upper, prev + step)
            sol = solve(arm.chain, target, np.clip(sol.q, lo, hi), lo, hi, arm.rest, cfg.solve, extra)
            iters[t] += sol.iters[0]
        out_q[t] = sol.q[0]
    return _judge(arm, targets, out_q, fps, speed, limited, iters, cfg, posture)


def _posture(arm: ArmModel, fixed: dict[str, np.ndarray] | None, n_frames: int):
    """A function putting frame t's `fixed` joint values into the arm's collision model."""
    values = {}
    for name, v in (fixed or {}).items():
        arr = np.asarray(v, dtype=np.float64)
        if arr.shape != (n_frames,) or not np.isfinite(arr).all():
            raise ArmInputError(f"fixed joint {name!r}: expected {n_frames} finite values, "
                                f"got shape {arr.shape}")
        values[name] = arr

    def at(t: int) -> None:
        if values:
            arm.set_fixed({name: v[t] for name, v in values.items()})
    at(0)  # (checks the names at once)
    return at


def _first_frame(arm: ArmModel, target: np.ndarray, cfg: ArmIKConfig, q_start: np.ndarray | None) -> Solution:
    """The best of several starts, no collision rows: the rest posture and seeded draws around
    it; where none converges (a limit traps them all), `seeds` × 3 draws over the whole range."""
    rng = np.random.default_rng(cfg.seed)
    if q_start is not None:
        starts = q_start[None]
    else:
        spread = rng.uniform(-1.0, 1.0, size=(max(cfg.seeds, 1) - 1, arm.n)) * (arm.upper - arm.lower) / 4
        starts = np.clip(np.concatenate([arm.rest[None], arm.rest + spread]), arm.lower, arm.upper)
    best = _best_start(arm, target, starts, cfg)
    converged = best.pos_err[0] < 10 * cfg.solve.pos_tol and best.rot_err[0] < 10 * cfg.solve.rot_tol
    if q_start is None and not converged:
        wide = rng.uniform(arm.lower, arm.upper, size=(3 * max(cfg.seeds, 1), arm.n))
        other = _best_start(arm, target, wide, cfg)
        if other.pos_err[0] + cfg.solve.rot_weight * other.rot_err[0] < \
                best.pos_err[0] + cfg.solve.rot_weight * best.rot_err[0]:
            best = other
    return best


def _best_start(arm: ArmModel, target: np.ndarray, starts: np.ndarray, cfg: ArmIKConfig) -> Solution:
    sol = solve(arm.chain, np.repeat(target, len(starts), axis=0), starts, arm.lower, arm.upper,
                arm.rest, cfg.solve, max_iters=cfg.first_iters)
    cost = sol.pos_err + cfg.solve.rot_weight * sol.rot_err
    # among starts that converge equally well, prefer one clear of contacts, then the one
    # farthest from the limits
    margin = np.minimum(sol.q - arm.lower, arm.upper - sol.q).min(axis=1)
    clearance = np.full(len(starts), -np.inf)
    good = np.flatnonzero(np.round(cost, 5) <= np.round(cost.min(), 5))
    for i in good:
        dists = [c.dist for c in arm.contacts(sol.q[i]) if arm.relevant(c)]
        clearance[i] = min(min(dists, default=arm.margin), cfg.safety_distance)
    best = int(np.lexsort((-margin, -clearance, np.round(cost, 5)))[0])
    return Solution(sol.q[best:best + 1], sol.pos_err[best:best + 1], sol.rot_err[best:best + 1],
                    sol.iters[best:best + 1])


def _collision_rows(arm: ArmModel, cfg: ArmIKConfig):
    """Rows n·(J₂(p₂) − J₁(p₁)) dq = safety − dist for relevant contacts nearer than safety."""
    def rows(q: np.ndarray, poses):
        if q.shape[0] != 1:
            raise ArmInputError("collision rows: one problem at a time")
        near = [c for c in arm.contacts(q[0]) if c.dist < cfg.safety_distance and arm.relevant(c)]
        if not near:
            return None
        a, b = [], []
        for c in near:
            j1 = arm.chain.jacobian(poses, c.p1[None], arm.body_chain_index[c.body1])[0, :3]
            j2 = arm.chain.jacobian(poses, c.p2[None], arm.body_chain_index[c.body2])[0, :3]
            a.append(cfg.collision_weight * (c.normal @ (j2 - j1)))
            b.append(cfg.collision_weight * (cfg.safety_distance - c.dist))
        return np.array(a)[None], np.array(b)[None]
    return rows


def _judge(arm: ArmModel, targets: np.ndarray, q: np.ndarray, fps: float, speed: np.ndarray,
           limited: np.ndarray, iters: np.ndarray, cfg: ArmIKConfig, posture=None) -> ArmTrajectory:
    """Measure the output angles: errors by FK, margins, contacts, the verdicts."""
    dp, dr = pose_error(targets, arm.chain.poses(q).tip)
    pos_err = np.linalg.norm(dp, axis=1)
    rot_err = np.degrees(np.linalg.norm(dr, axis=1))
    pos_margin = np.minimum(q - arm.lower, arm.upper - q).min(axis=1)
    vel = np.zeros_like(q)
    vel[1:] = np.diff(q, axis=0) * fps
    vel_margin = 1.0 - (np.abs(vel) / arm.velocity).max(axis=1)
    min_dist = np.full(len(q), arm.margin)
    collision = np.zeros(len(q), dtype=bool)
    for t in range(len(q)):
        if posture is not None:
            posture(t)
        dists = [c.dist for c in arm.contacts(q[t]) if arm.relevant(c)]
        if dists:
            min_dist[t] = min(min(dists), arm.margin)
            collision[t] = min_dist[t] < 0
    reachable = (pos_err <= cfg.pos_tol) & (rot_err <= cfg.rot_tol_deg)
    # 1e-9: the bound itself is inside; rounding of q ± step must not flip a verdict
    within = (pos_margin >= -1e-9) & (vel_margin >= -1e-9)
    ok = reachable & within & ~collision
    return ArmTrajectory(joint_names=list(arm.joint_names), fps=fps, q=q, pos_err=pos_err,
                         rot_err_deg=rot_err, pos_margin=pos_margin, vel_margin=vel_margin,
                         speed_ratio=speed, velocity_limited=limited, min_distance=min_dist,
                         collision=collision, reachable=reachable, within_limits=within, ok=ok,
                         iterations=iters)
