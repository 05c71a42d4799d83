"""Where the demonstration goes in front of the robot: one rigid motion of the whole scene.

A demonstration (hand-base poses (T, 4, 4) and the object's initial pose (4, 4), both in the
demonstration's world frame with gravity along −z) is moved by A = [Rz(yaw), t] into the
robot base frame so that the object's initial position lands at (x, y) ahead of the robot on
a table of height h (the object's origin `object_above_table` above the table top). The search
over (yaw, x, y, h) inside the configured ranges maximises the fraction of sampled frames that
the arm reaches (IK within tolerance, no collision, the table included), then the mean
distance of the joints to their limits: a fixed grid, then a pattern search that halves its
steps — no randomness, the same input gives the same placement.

Default ranges are stated, not sourced: tables 0.70–0.80 m high (common table heights), the
object 0.25–0.50 m ahead of the pelvis and within 0.35 m of its midline (inside the G1 arm's
reach of about 0.45 m from the shoulder), any yaw.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .errors import ArmInputError, check_poses
from .model import ArmModel, Table
from .solver import SolveConfig, solve


@dataclass(frozen=True)
class PlacementConfig:
    """Ranges (inclusive) of the search: `table_height` (m above the floor), `yaw` (rad about
    gravity, applied to the demonstration), `object_x`, `object_y` (m, the object's initial
    position in the robot base frame; x ahead, y to the robot's left). `object_above_table`
    (m): the object's origin above its resting face. The table: near edge `table_front` (m
    ahead of the base origin), `table_size` (depth, width, thickness m). `grid`: points per
    variable (yaw, x, y, height); `frames`: how many frames (evenly spaced) are scored;
    `refine_rounds` of the pattern search; tolerances of a reached frame."""

    table_height: tuple[float, float] = (0.70, 0.80)
    yaw: tuple[float, float] = (-math.pi, math.pi)
    object_x: tuple[float, float] = (0.25, 0.50)
    object_y: tuple[float, float] = (-0.35, 0.35)
    object_above_table: float = 0.0
    table_front: float = 0.15
    table_size: tuple[float, float, float] = (0.8, 1.5, 0.04)
    grid: tuple[int, int, int, int] = (12, 3, 3, 3)
    frames: int = 16
    refine_rounds: int = 6
    pos_tol: float = 0.01
    rot_tol_deg: float = 5.0
    solve: SolveConfig = field(default_factory=lambda: SolveConfig(max_iters=40))
    first_iters: int = 120


@dataclass(frozen=True)
class Placement:
    """The chosen motion: `yaw` (rad), `translation` (m), so that robot-frame pose =
    [Rz(yaw), translation] · demonstration pose; `table_height` (m above the floor) and the
    `table` box (robot base frame), `object_position` (m, robot base frame), the score
    (`reachable_fraction` of the scored `frames`, `mean_limit_margin`: the nearest joint's
    distance to a limit as a fraction of half its range, averaged) and `candidates` tried."""

    yaw: float
    translation: tuple[float, float, float]
    table_height: float
    table: Table
    object_position: tuple[float, float, float]
    reachable_fraction: float
    mean_limit_margin: float
    frames: tuple[int, ...]
    candidates: int

    def matrix(self) -> np.ndarray:
        return _motion(np.array([self.yaw]), np.array([self.translation]))[0]

    def apply(self, poses: np.ndarray) -> np.ndarray:
        """(..., 4, 4) demonstration-frame poses → robot base frame."""
        return self.matrix() @ np.asarray(poses, dtype=np.float64)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["translation"] = list(self.translation)
        out["object_position"] = list(self.object_position)
        out["frames"] = list(self.frames)
        out["table"] = {"top_z": self.table.top_z, "front_x": self.table.front_x,
                        "size": list(self.table.size), "centre_y": self.table.centre_y}
        out["matrix"] = self.matrix().tolist()
        return out

    @classmethod
    def from_dict(cls, data: dict) -> Placement:
        """The inverse of `to_dict` (its `matrix` is derived, not read)."""
        try:
            table = data["table"]
            return cls(yaw=float(data["yaw"]), translation=tuple(map(float, data["translation"])),
                       table_height=float(data["table_height"]),
                       table=Table(top_z=float(table["top_z"]), front_x=float(table["front_x"]),
                                   size=tuple(map(float, table["size"])), centre_y=float(table["centre_y"])),
                       object_position=tuple(map(float, data["object_position"])),
                       reachable_fraction=float(data["reachable_fraction"]),
                       mean_limit_margin=float(data["mean_limit_margin"]),
                       frames=tuple(int(f) for f in data["frames"]), candidates=int(data["candidates"]))
        except (KeyError, TypeError, ValueError) as err:
            raise ArmInputError(f"placement record: missing or malformed field ({err})") from None


def _motion(yaw: np.ndarray, trans: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros((len(yaw), 4, 4))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 2, 2] = out[:, 3, 3] = 1.0
    out[:, :3, 3] = trans
    return out


def _check_range(name: str, rng: tuple[float, float]) -> None:
    if len(rng) != 2 or not all(math.isfinite(v) for v in rng) or rng[0] > rng[1]:
        raise ArmInputError(f"PlacementConfig.{name} {rng!r}: expected (low, high) finite with low <= high")


class _Scorer:
    """Scores (C, 4) candidates (yaw, x, y, h) on the sampled frames."""

    def __init__(self, arm: ArmModel, wrist: np.ndarray, obj: np.ndarray, cfg: PlacementConfig) -> None:
        self.arm, self.cfg = arm, cfg
        count = min(cfg.frames, len(wrist))
        self.frames = np.unique(np.linspace(0, len(wrist) - 1, count).round().astype(int))
        self.wrist = wrist[self.frames]
        self.obj = obj[:3, 3]
        self.count = 0

    def transforms(self, params: np.ndarray) -> np.ndarray:
        yaw, x, y, h = params.T
        z = h - self.arm.base_height + self.cfg.object_above_table
        rot_obj = np.stack([np.cos(yaw) * self.obj[0] - np.sin(yaw) * self.obj[1],
                            np.sin(yaw) * self.obj[0] + np.cos(yaw) * self.obj[1],
                            np.full_like(yaw, self.obj[2])], axis=1)
        return _motion(yaw, np.stack([x, y, z], axis=1) - rot_obj)

    def table(self, h: float) -> Table:
        return Table(top_z=float(h - self.arm.base_height), front_x=float(self.cfg.table_front),
                     size=tuple(self.cfg.table_size), centre_y=0.0)

    def score(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(C,) reachable fraction and mean limit margin."""
        arm, cfg = self.arm, self.cfg
        self.count += len(params)
        motion = self.transforms(params)
        n_c, n_f = len(params), len(self.frames)
        q = np.tile(arm.rest, (n_c, 1))
        reached = np.zeros((n_c, n_f), dtype=bool)
        margin = np.zeros((n_c, n_f))
        half = (arm.upper - arm.lower) / 2
        qs = np.zeros((n_c, n_f, arm.n))
        for f in range(n_f):
            target = motion @ self.wrist[f]
            sol = solve(arm.chain, target, q, arm.lower, arm.upper, arm.rest, cfg.solve,
                        max_iters=cfg.first_iters if f == 0 else None)
            q = sol.q
            qs[:, f] = q
            reached[:, f] = (sol.pos_err <= cfg.pos_tol) & (np.degrees(sol.rot_err) <= cfg.rot_tol_deg)
            margin[:, f] = (np.minimum(q - arm.lower, arm.upper - q) / half).min(axis=1)
        for c in range(n_c):  # collisions, the table at this candidate's height
            arm.set_table(self.table(params[c, 3]))
            for f in np.flatnonzero(reached[c]):
                if any(ct.dist < 0 for ct in arm.contacts(qs[c, f]) if arm.relevant(ct)):
                    reached[c, f] = False
        arm.set_table(None)
        return reached.mean(axis=1), margin.mean(axis=1)


def _best(frac: np.ndarray, margin: np.ndarray) -> int:
    """Index of the lexicographic best (fraction, then margin); ties → the first."""
    return int(np.lexsort((np.arange(len(frac)), -np.round(margin, 9), -np.round(frac, 9)))[0])


def place_demonstration(arm: ArmModel, wrist: np.ndarray, object_pose: np.ndarray,
                        config: PlacementConfig | None = None) -> Placement:
    """Choose the placement of a demonstration for `arm`: `wrist` (T, 4, 4) hand-base poses and
    `object_pose` (4, 4) the object's initial pose, both in the demonstration's world frame
    (gravity −z, metres)."""
    cfg = PlacementConfig() if config is None else config
    wrist = check_poses("wrist", wrist)
    obj = check_poses("object_pose", object_pose, single=True)
    for name in ("table_height", "yaw", "object_x", "object_y"):
        _check_range(name, getattr(cfg, name))
    if len(cfg.grid) != 4 or min(cfg.grid) < 1:
        raise ArmInputError(f"PlacementConfig.grid {cfg.grid!r}: expected four counts >= 1")
    if cfg.frames < 1:
        raise ArmInputError(f"PlacementConfig.frames {cfg.frames!r}: expected >= 1")
    scorer = _Scorer(arm, wrist, obj, cfg)
    ranges = np.array([cfg.yaw, cfg.object_x, cfg.object_y, cfg.table_height], dtype=np.float64)
    axes = []
    for i, (count, (lo, hi)) in enumerate(zip(cfg.grid, ranges, strict=True)):
        full_circle = i == 0 and hi - lo >= 2 * math.pi - 1e-9
        axes.append(np.linspace(lo, hi, count, endpoint=not full_circle) if count > 1
                    else np.array([(lo + hi) / 2]))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)
    frac, margin = scorer.score(grid)
    k = _best(frac, margin)
    best, best_frac, best_margin = grid[k], frac[k], margin[k]
    steps = np.array([(hi - lo) / max(count - 1, 1) / 2
                      for count, (lo, hi) in zip(cfg.grid, ranges, strict=True)])
    if cfg.grid[0] > 1 and ranges[0, 1] - ranges[0, 0] >= 2 * math.pi - 1e-9:
        steps[0] = (ranges[0, 1] - ranges[0, 0]) / cfg.grid[0] / 2
    for _ in range(cfg.refine_rounds):
        moves = np.concatenate([np.diag(steps), -np.diag(steps)])
        cand = np.clip(best + moves, ranges[:, 0], ranges[:, 1])
        f2, m2 = scorer.score(cand)
        j = _best(f2, m2)
        if (round(f2[j], 9), round(m2[j], 9)) > (round(best_frac, 9), round(best_margin, 9)):
            best, best_frac, best_margin = cand[j], f2[j], m2[j]
        else:
            steps = steps / 2
    motion = scorer.transforms(best[None])[0]
    return Placement(yaw=float(best[0]), translation=tuple(float(v) for v in motion[:3, 3]),
                     table_height=float(best[3]), table=scorer.table(best[3]),
                     object_position=tuple(float(v) for v in (motion @ obj)[:3, 3]),
                     reachable_fraction=float(best_frac), mean_limit_margin=float(best_margin),
                     frames=tuple(int(f) for f in scorer.frames), candidates=scorer.count)
