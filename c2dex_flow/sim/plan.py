"""Sampling-based refinement of the residual (`sim.refine: cem`): receding-horizon
cross-entropy planning in a MuJoCo model of the scene, as SPIDER and Do As I Do refine
retargeted dexterous trajectories with MuJoCo (../shared/reference/methods.md §8), instead of
(or beside) residual PPO.

The residual is the `ResidualEnv`'s action (6 + nu, in ±1: wrist translation × `pos_scale`,
wrist rotation × `rot_scale`, fingers × `finger_scale` of their range, added to the reference's
targets of the next frame), so both refiners change the same thing by the same amounts. Per
plan, from the committed state at frame t:

- `samples` action sequences over the next `horizon` frames: the current mean plus Gaussian
  noise drawn at `knots` evenly spaced frames and linearly interpolated (a smooth residual),
  clipped to ±1; sample 0 is the mean itself, so a plan is never worse than its mean in the
  model;
- each is rolled out in its own copy of the model and costs, per frame, `w_pos` · the
  object's distance (m) to the object trajectory the execution is asked to follow (the
  *reconstruction*: never the truth) + `w_rot` · its rotation error (rad) + `w_action` · the
  mean squared action + `w_grip` · exp(−ΣF/(m g)) on frames where the reference holds the
  object (ΣF: the normal force on the fingertips the reference has in contact, m g the
  planning model's object weight; the grasp's squeeze is rewarded before the lift that it
  makes possible, like ManipTrans' contact reward) + `w_smooth` · the mean squared change of
  the action from the previous frame's (a jerk of the wrist or the fingers); a diverged copy
  costs `diverged_cost` per remaining frame;
- the `elites` cheapest give the next mean and standard deviation (`iterations` times);
- the mean's first `commit` frames (with `commit_best`: the cheapest sample's, over all the
  iterations) are executed in every copy and become the next committed state; the rest,
  shifted, warm-starts the next plan.

The result is an open-loop residual sequence (T, 6 + nu): the execution replays it
(`execute`) from frame 0 like `replay`, so it is judged exactly like replay and PPO. With
`feedback` (`plan_with_feedback`) the planner is a model-predictive controller instead: the
executing scene runs each plan's first `commit` frames and the next plan starts from the state
it reached (object pose and velocity, as a tracker and the encoders would report them), so a
model that is wrong about the object (a perceived mesh, an estimated mass) is corrected every
`commit` frames, as PPO's policy is by its observations. The
model it plans in is the caller's choice; `rl_refine` plans in a scene built from the
*perceived* object (its convex parts at the reconstructed density) for a method, the true
scene only for the `oracle` calibration row (perfect perception). Deterministic for a seed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .batch import BatchSim, Reference
from .ppo import tracking_error, tracks
from .replay import Executed, record
from .rl_env import EnvConfig, ResidualEnv, _angle, object_weight


@dataclass(frozen=True)
class PlannerConfig:
    """Receding-horizon CEM over the residual (module docstring)."""

    samples: int = 32           # action sequences per iteration (= the planning model's copies)
    horizon: int = 20           # frames looked ahead (a grasp and the lift it must survive)
    commit: int = 4             # frames executed per plan
    iterations: int = 4         # CEM updates per plan
    elites: int = 6
    std: float = 0.3            # initial noise, in action units (±1 = the env's full residual)
    min_std: float = 0.05
    knots: int = 3              # noise knots over the horizon (linear between them)
    w_pos: float = 100.0        # cost per m of object position error, per frame
    w_rot: float = 3.0          # per rad of object rotation error
    w_action: float = 2.0       # per unit mean squared action (0.05 let the residual wander before contact,
                                # where every sample costs the same)
    w_grip: float = 0.0         # per frame held in the reference without fingertip force (0: off)
    w_smooth: float = 0.0       # per unit mean squared change of the action between frames (0: off;
                                # pipeline.yaml turns it on, 10: docs/tuning.md)
    diverged_cost: float = 1e3  # per frame left after a copy diverged
    threads: int = 2
    feedback: bool = True       # re-plan from the executed state (plan_with_feedback), else open loop
    seed: int = 0
    budget: int = 300_000       # copy-frames a sequence may use: passes (seed, seed + 1, …) until one tracks
    early_stop: bool = True     # stop once an execution tracks the followed trajectory (`tracks`)
    commit_best: bool = False   # each plan commits the best sample it costed (iCEM's choice), not
                                # the last elites' mean (no sample: its cost is unknown, higher or lower)

    def __post_init__(self) -> None:
        problems = []
        for name in ("samples", "horizon", "commit", "iterations", "elites", "knots", "threads", "budget"):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be ≥ 1, got {getattr(self, name)}")
        if self.elites > self.samples:
            problems.append(f"elites ({self.elites}) must not exceed samples ({self.samples})")
        if self.commit > self.horizon:
            problems.append(f"commit ({self.commit}) must not exceed horizon ({self.horizon})")
        if not self.std > 0 or not self.min_std > 0:
            problems.append("std and min_std must be > 0")
        for name in ("w_grip", "w_smooth"):
            if not getattr(self, name) >= 0:
                problems.append(f"{name} must be ≥ 0, got {getattr(self, name)}")
        if problems:
            raise ValueError("sim.cem: " + "; ".join(problems))


@dataclass
class PlanResult:
    actions: np.ndarray                 # (T, 6 + nu): row k: the residual on frame k's targets (row 0 unused)
    cost: float                         # the plan's cost in the planning model (whole sequence)
    open_loop_cost: float               # the zero residual's, same model
    tracking_error_m: float             # mean object distance to the followed trajectory, plan, in the model
    open_loop_tracking_error_m: float   # the same with the zero residual
    seconds: float = 0.0
    env_frames: int = 0                 # copy-frames simulated
    curve: list[float] = field(default_factory=list)   # the best sample's cost of each plan, per frame
    passes: int = 1                     # planning passes run (`plan_until_tracked`); 0: the open loop tracked
    stopped: str = "single pass"        # why planning ended: "open loop tracks", "tracks", "budget"
    pass_costs: list[float] = field(default_factory=list)   # each pass's cost
    predicted: Executed | None = None   # the plan executed open loop in the model (`plan_residual`)


def _smooth_noise(rng: np.random.Generator, n: int, h: int, dim: int, knots: int) -> np.ndarray:
    """(n, h, dim) standard normal at `knots` frames of the horizon, linear in between."""
    k = min(knots, h)
    at = np.linspace(0, h - 1, k) if k > 1 else np.zeros(1)
    values = rng.standard_normal((n, k, dim))
    if k == 1:
        return np.repeat(values, h, axis=1)
    frames = np.arange(h)
    idx = np.clip(np.searchsorted(at, frames, side="right") - 1, 0, k - 2)
    w = ((frames - at[idx]) / (at[idx + 1] - at[idx]))[None, :, None]
    return (1 - w) * values[:, idx] + w * values[:, idx + 1]


class _Model:
    """The planning model: `samples` copies of a scene following `ref`, costed per frame."""

    def __init__(self, sim: BatchSim, ref: Reference, env_cfg: EnvConfig, cfg: PlannerConfig):
        self.sim, self.ref, self.cfg = sim, ref, cfg
        self.env = ResidualEnv(sim, ref, EnvConfig(**{**vars(env_cfg), "num_envs": sim.n}))
        self.weight = object_weight(sim)
        self.frames = 0

    def step_cost(self, actions: np.ndarray, k: int, prev: np.ndarray) -> np.ndarray:
        """Step every copy with `actions` (n, A) to frame k (`prev` (n, A): each copy's action of
        frame k − 1); (n,) cost of the state reached."""
        env = self.env
        env.frame[:] = k - 1
        was = self.sim.diverged.copy()
        self.sim.step(*env.targets(actions))
        self.frames += self.sim.n
        rot, transl = self.sim.object_pose()
        return frame_cost(rot, transl, self.ref, k, actions, self.sim.diverged | was, self.cfg,
                          self.sim.tip_force, self.weight, prev)


def frame_cost(rot: np.ndarray, transl: np.ndarray, ref: Reference, k: int, actions: np.ndarray,
               diverged: np.ndarray, cfg: PlannerConfig, tip_force: np.ndarray | None = None,
               weight: float | None = None, prev: np.ndarray | None = None) -> np.ndarray:
    """(n,) the planner's cost of objects at (n, 3, 3), (n, 3) in frame k of `ref`, reached with
    `actions` (n, A) and fingertip normal forces `tip_force` (n, 5) N (needed with `cfg.w_grip`;
    `weight`: the object's, N) from the actions `prev` (n, A) of frame k − 1 (needed with
    `cfg.w_smooth`); `diverged` (n,) copies cost `cfg.diverged_cost`."""
    d = np.linalg.norm(transl - ref.obj_transl[k], axis=1)
    theta = _angle(rot, np.repeat(ref.obj_rot[k][None], len(rot), 0))
    cost = cfg.w_pos * d + cfg.w_rot * theta + cfg.w_action * np.mean(np.clip(actions, -1, 1) ** 2, axis=1)
    if cfg.w_grip and ref.contact_active[k].any():
        if tip_force is None or weight is None:
            raise ValueError("sim.cem: w_grip needs the fingertip forces and the object's weight")
        squeeze = (np.nan_to_num(tip_force) * ref.contact_active[k]).sum(axis=1) / weight
        cost = cost + cfg.w_grip * np.exp(-squeeze)
    if cfg.w_smooth:
        if prev is None:
            raise ValueError("sim.cem: w_smooth needs the previous frame's actions")
        change = np.clip(actions, -1, 1) - np.clip(prev, -1, 1)
        cost = cost + cfg.w_smooth * np.mean(change ** 2, axis=1)
    return np.where(diverged | ~np.isfinite(cost), cfg.diverged_cost, cost)


def _improve(model: _Model, snap, mean: np.ndarray, t: int, h: int, rng: np.random.Generator,
             last: np.ndarray) -> tuple[np.ndarray, float]:
    """CEM on the first `h` frames of `mean` (horizon, A) from the state `snap` at frame t,
    where the action `last` (A,) was executed: (the new mean, the best sample's cost per frame).
    With `commit_best` the new mean's first `h` frames are the best sample over all iterations
    (the plan then commits actions it has costed), else the last elites' mean."""
    cfg, sim = model.cfg, model.sim
    A = mean.shape[1]
    mean = mean.copy()
    std = np.full((h, A), cfg.std)
    best, best_sample = np.inf, mean[:h].copy()
    for _ in range(cfg.iterations):
        cand = mean[:h][None] + std[None] * _smooth_noise(rng, cfg.samples, h, A, cfg.knots)
        cand[0] = mean[:h]
        cand = np.clip(cand, -1.0, 1.0)
        sim.restore(snap)
        cost = np.zeros(cfg.samples)
        prev = np.repeat(last[None], cfg.samples, 0)
        for j in range(h):
            cost += model.step_cost(cand[:, j], t + 1 + j, prev)
            prev = cand[:, j]
        elite = np.argsort(cost, kind="stable")[:cfg.elites]
        if cost[elite[0]] < best:
            best, best_sample = float(cost[elite[0]]), cand[elite[0]].copy()
        mean[:h] = cand[elite].mean(axis=0)
        std = np.maximum(cand[elite].std(axis=0), cfg.min_std)
    if cfg.commit_best:
        mean[:h] = best_sample
    return mean, best / h


def _check(sim: BatchSim, ref: Reference, cfg: PlannerConfig) -> None:
    if sim.n != cfg.samples:
        raise ValueError(f"sim.cem: the planning model has {sim.n} copies, the config {cfg.samples} samples")
    if ref.n_frames < 3:
        raise ValueError(f"sim.cem: the reference has {ref.n_frames} frames, at least 3 needed")


def plan_residual(sim: BatchSim, ref: Reference, env_cfg: EnvConfig, cfg: PlannerConfig,
                  progress=None) -> PlanResult:
    """Plan a residual sequence for `ref` in the copies of `sim` (`cfg.samples` of them; see
    module), open loop: each plan starts from the model's own prediction of the state.
    `progress(frames_done, total)` is called after each plan."""
    _check(sim, ref, cfg)
    T = ref.n_frames
    start = time.perf_counter()
    model = _Model(sim, ref, env_cfg, cfg)
    A = model.env.num_actions
    rng = np.random.default_rng(cfg.seed)
    sim.reset(range(sim.n), ref, [0] * sim.n)
    actions = np.zeros((T, A))
    mean = np.zeros((cfg.horizon, A))
    curve: list[float] = []
    t = 0
    while t < T - 1:
        h = min(cfg.horizon, T - 1 - t)
        snap = sim.snapshot(0)
        mean, best = _improve(model, snap, mean, t, h, rng, actions[t])
        curve.append(best)
        c = min(cfg.commit, h)
        sim.restore(snap)
        for j in range(c):
            model.step_cost(np.repeat(mean[j][None], sim.n, 0), t + 1 + j,
                            np.repeat((mean[j - 1] if j else actions[t])[None], sim.n, 0))
        actions[t + 1:t + 1 + c] = mean[:c]
        mean = np.concatenate([mean[c:], np.zeros((c, A))])
        t += c
        if progress is not None:
            progress(t, T - 1)
    plan_cost, plan_err, predicted = _sequence_cost(model, env_cfg, actions)
    open_cost, open_err, _ = _sequence_cost(model, env_cfg, np.zeros_like(actions))
    return PlanResult(actions, plan_cost, open_cost, plan_err, open_err, time.perf_counter() - start,
                      model.frames, curve, predicted=predicted)


def plan_with_feedback(sim: BatchSim, world: BatchSim, ref: Reference, env_cfg: EnvConfig,
                       cfg: PlannerConfig, progress=None) -> tuple[Executed, PlanResult]:
    """Model-predictive execution (`sim.cem.feedback`): copy 0 of `world` executes `ref` plus
    the plan, and every plan starts from the state `world` reached (the object's pose and
    velocity as a tracker would report them, the hand's as its encoders), copied into the
    planning model `sim`. The two must be the same scene structure (the object's geometry,
    mass and the table may differ). Returns the world's execution and the plan record (its
    `cost`/`tracking_error_m` are the world's; the open-loop fields are the model's zero
    residual)."""
    _check(sim, ref, cfg)
    if sim.state.shape[1] != world.state.shape[1]:
        raise ValueError(f"sim.cem: the planning model's state has {sim.state.shape[1]} entries, "
                         f"the executing scene's {world.state.shape[1]}: not the same scene structure")
    T = ref.n_frames
    start = time.perf_counter()
    model = _Model(sim, ref, env_cfg, cfg)
    A = model.env.num_actions
    rng = np.random.default_rng(cfg.seed)
    env = ResidualEnv(world, ref, EnvConfig(**{**vars(env_cfg), "num_envs": world.n}))
    env.reset_to(0)
    actions = np.zeros((T, A))
    mean = np.zeros((cfg.horizon, A))
    curve: list[float] = []

    def drive(k: int):
        nonlocal mean
        t = k - 1
        if t % cfg.commit == 0:               # a new plan from where the world is
            if t:
                mean = np.concatenate([mean[cfg.commit:], np.zeros((cfg.commit, A))])
            h = min(cfg.horizon, T - 1 - t)
            mean, best = _improve(model, world.snapshot(0), mean, t, h, rng, actions[t])
            curve.append(best)
            if progress is not None:
                progress(t, T - 1)
        actions[k] = mean[t % cfg.commit]
        env.frame[:] = t
        return env.targets(np.repeat(actions[k][None], world.n, 0))

    ex = record(world, 0, T, drive)
    open_cost, open_err, _ = _sequence_cost(model, env_cfg, np.zeros_like(actions))
    cost = executed_cost(ex, ref, actions, cfg, model.weight)
    return ex, PlanResult(actions, cost, open_cost, tracking_error(ex, ref), open_err,
                          time.perf_counter() - start, model.frames, curve)


def plan_until_tracked(sim: BatchSim, world: BatchSim, ref: Reference, env_cfg: EnvConfig,
                       cfg: PlannerConfig) -> tuple[Executed | None, PlanResult]:
    """The refiner's budget and early stopping (issue 21): with `early_stop`, nothing is planned
    where the zero residual already `tracks` the followed trajectory in the planning model (a
    sequence open-loop replay executes costs one model rollout); otherwise passes with seeds
    `seed`, `seed + 1`, … (`plan_with_feedback`, or `plan_residual` without `feedback`) run
    until one's execution tracks it — the world's (as its tracker sees it) with feedback, the
    model's prediction without — or the next pass would exceed `budget` copy-frames (the first
    always runs). The pass that tracks is kept, else the cheapest. Judged on the followed
    (reconstructed) trajectory only, never on the truth. Returns the world's execution (None
    without feedback: the caller executes the actions) and the kept pass, its `env_frames` the
    whole sequence's."""
    start = time.perf_counter()
    T = ref.n_frames
    frames = 0
    if cfg.early_stop:
        zero = np.zeros((T, 6 + sim.model.nu))
        predicted = execute(sim, ref, zero, env_cfg)
        frames += sim.n * (T - 1)
        if tracks(predicted, ref, env_cfg):
            err = tracking_error(predicted, ref)
            cost = executed_cost(predicted, ref, zero, cfg, object_weight(sim))
            return (execute(world, ref, zero, env_cfg) if cfg.feedback else None), PlanResult(
                zero, cost, cost, err, err, time.perf_counter() - start, frames, [],
                passes=0, stopped="open loop tracks")
    best: tuple[Executed | None, PlanResult] | None = None
    costs: list[float] = []
    stopped = "budget"
    while True:
        pcfg = replace(cfg, seed=cfg.seed + len(costs))
        if cfg.feedback:
            ex, res = plan_with_feedback(sim, world, ref, env_cfg, pcfg)
            judged = ex
        else:
            res, ex = plan_residual(sim, ref, env_cfg, pcfg), None
            judged = res.predicted
        frames += res.env_frames
        costs.append(res.cost)
        if cfg.early_stop and tracks(judged, ref, env_cfg):
            best, stopped = (ex, res), "tracks"        # the pass that tracks, whatever it costs
            break
        if best is None or res.cost < best[1].cost:
            best = (ex, res)
        if frames + res.env_frames > cfg.budget:
            break
    ex, res = best
    return ex, replace(res, seconds=time.perf_counter() - start, env_frames=frames, passes=len(costs),
                       stopped=stopped, pass_costs=costs)


def _sequence_cost(model: _Model, env_cfg: EnvConfig, actions: np.ndarray
                   ) -> tuple[float, float, Executed]:
    """(cost, `tracking_error`, the execution) of a whole residual sequence executed from frame
    0 in the model."""
    ex = execute(model.sim, model.ref, actions, env_cfg)
    model.frames += model.sim.n * (len(actions) - 1)
    return executed_cost(ex, model.ref, actions, model.cfg, model.weight), tracking_error(ex, model.ref), ex


def executed_cost(ex: Executed, ref: Reference, actions: np.ndarray, cfg: PlannerConfig,
                  weight: float) -> float:
    """The planner's cost (`frame_cost`, summed over frames 1…T−1) of an execution driven by the
    residual sequence `actions` (T, 6 + nu); `weight`: the object's weight (N) `w_grip` divides by."""
    bad = ~np.isfinite(ex.obj_transl).all(axis=1)
    return float(sum(frame_cost(ex.obj_rot[[k]], ex.obj_transl[[k]], ref, k, actions[[k]], bad[[k]], cfg,
                                ex.tip_force[[k]], weight, actions[[k - 1]])[0]
                     for k in range(1, ex.n_frames)))


def execute(sim: BatchSim, ref: Reference, actions: np.ndarray, env_cfg: EnvConfig) -> Executed:
    """Open-loop execution of `ref` plus the residual sequence `actions` (T, 6 + nu) in copy 0
    of `sim`, from frame 0 (the reference state, the object at `ref.start`)."""
    if actions.shape[0] != ref.n_frames:
        raise ValueError(f"execute: {actions.shape[0]} residual frames for a {ref.n_frames}-frame reference")
    env = ResidualEnv(sim, ref, EnvConfig(**{**vars(env_cfg), "num_envs": sim.n}))
    env.reset_to(0)

    def drive(k: int):
        env.frame[:] = k - 1
        return env.targets(np.repeat(actions[k][None], sim.n, 0))

    return record(sim, 0, ref.n_frames, drive)


__all__ = ["PlanResult", "PlannerConfig", "execute", "executed_cost", "frame_cost", "plan_residual",
           "plan_until_tracked", "plan_with_feedback"]
