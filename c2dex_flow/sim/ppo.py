"""Residual PPO with rsl-rl-lib's `OnPolicyRunner` on a `ResidualEnv`, and the deterministic
final rollout from frame 0 (ManipTrans §1.8: test mode, no RSI, mean actions).

The actor's last layer is scaled by `head_gain` after construction (ManipTrans: glorot gain
0.01), so the refined controller starts as the open-loop reference. Seeds: torch, the env's
RSI generator and rsl-rl all from `PPOConfig.seed`; torch runs on one thread, the env's
copies are independent, so a fixed seed gives identical results.
"""

from __future__ import annotations

import contextlib
import io
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from .batch import BatchSim, Reference
from .curriculum import Assist, CurriculumConfig
from .replay import Executed, record
from .rl_env import EnvConfig, ResidualEnv, _angle

log = logging.getLogger("c2dex_flow.sim.ppo")


@dataclass(frozen=True)
class PPOConfig:
    iterations: int = 40
    steps_per_env: int = 24
    learning_rate: float = 3e-4
    epochs: int = 4
    mini_batches: int = 4
    entropy_coef: float = 0.0
    gamma: float = 0.99
    lam: float = 0.95
    desired_kl: float = 0.01
    hidden: tuple[int, ...] = (128, 128)
    init_std: float = 0.37          # ManipTrans: log-std −1
    head_gain: float = 0.01
    seed: int = 0
    check_every: int = 0            # iterations between early-stopping checks (`stop`); 0: never
    curriculum: int = 0             # iterations of the training assist's ramp (sim/curriculum.py); 0: off
    curriculum_gravity: float = 0.0
    curriculum_friction: float = 3.0
    curriculum_term: float = 2.9

    def __post_init__(self) -> None:
        if self.curriculum and self.curriculum >= self.iterations:
            raise ValueError(f"sim.ppo: curriculum ({self.curriculum} iterations) must end before training "
                             f"does ({self.iterations}): the last policy would be trained with help")
        self.curriculum_config()          # its own checks

    def curriculum_config(self) -> CurriculumConfig:
        return CurriculumConfig(self.curriculum, self.curriculum_gravity, self.curriculum_friction,
                                self.curriculum_term)


@dataclass
class TrainResult:
    policy: torch.nn.Module
    curve: list[float] = field(default_factory=list)     # mean per-step reward per iteration
    seconds: float = 0.0
    env_steps: int = 0
    stopped_at: int | None = None    # the iteration after which an early-stopping check passed
    assist: list[dict[str, float]] = field(default_factory=list)   # the curriculum's factors per iteration


def train_config(cfg: PPOConfig) -> dict:
    """The rsl-rl-lib 5.x runner configuration."""
    return {
        "num_steps_per_env": cfg.steps_per_env, "save_interval": 10 ** 9, "check_for_nan": True,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {"class_name": "PPO", "learning_rate": cfg.learning_rate,
                      "num_learning_epochs": cfg.epochs, "num_mini_batches": cfg.mini_batches,
                      "clip_param": 0.2, "gamma": cfg.gamma, "lam": cfg.lam, "value_loss_coef": 1.0,
                      "entropy_coef": cfg.entropy_coef, "max_grad_norm": 1.0, "schedule": "adaptive",
                      "desired_kl": cfg.desired_kl},
        "actor": {"class_name": "MLPModel", "hidden_dims": list(cfg.hidden), "activation": "elu",
                  "obs_normalization": True,
                  "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": cfg.init_std}},
        "critic": {"class_name": "MLPModel", "hidden_dims": list(cfg.hidden), "activation": "elu",
                   "obs_normalization": True},
    }


def _scale_head(actor: torch.nn.Module, gain: float) -> None:
    last = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.mul_(gain)
        last.bias.zero_()


def train_residual(sim: BatchSim, ref: Reference, env_cfg: EnvConfig, cfg: PPOConfig,
                   assist: Assist | None = None, stop: Callable[[torch.nn.Module], bool] | None = None
                   ) -> TrainResult:
    """Train a residual policy on `ref` in the copies of `sim` (see module). `assist` (the
    curriculum, on `sim`'s own model copy) is applied before each iteration; every
    `cfg.check_every` iterations once the assist is gone, `stop(policy)` (e.g. its deterministic
    execution `tracks` the reconstruction) may end training early."""
    from rsl_rl.runners import OnPolicyRunner

    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    env = ResidualEnv(sim, ref, EnvConfig(**{**vars(env_cfg), "seed": cfg.seed}))
    env.base_cfg = env.cfg
    start = time.perf_counter()
    curve: list[float] = []
    applied: list[dict[str, float]] = []
    stopped_at = None
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, train_config(cfg), log_dir=None, device="cpu")
        _scale_head(runner.alg.actor, cfg.head_gain)
        env.mean_reward()
        for it in range(cfg.iterations):
            if assist is not None:
                applied.append(assist.set(it, env))
            runner.learn(1)
            curve.append(env.mean_reward())
            log.debug("PPO iteration %d: mean reward %.3f", it, curve[-1])
            helped = assist is not None and assist.scale(it) > 0     # this iteration trained with help
            if stop is not None and cfg.check_every and (it + 1) % cfg.check_every == 0 and not helped:
                if stop(runner.get_inference_policy()):
                    stopped_at = it + 1
                    break
    policy = runner.get_inference_policy()
    return TrainResult(policy, curve, time.perf_counter() - start,
                       len(curve) * cfg.steps_per_env * env.num_envs, stopped_at, applied)


def rollout(sim: BatchSim, ref: Reference, policy: torch.nn.Module | None, env_cfg: EnvConfig) -> Executed:
    """The deterministic execution from frame 0 (copy 0 of `sim`): mean actions of `policy`,
    zero residual when it is None. No tracking termination: the whole reference is executed
    (only a divergence stops it), so replay and refined runs are judged alike."""
    env = ResidualEnv(sim, ref, EnvConfig(**{**vars(env_cfg), "num_envs": sim.n}))
    env.reset_to(0)

    def drive(k: int):
        env._obs = env._observe()
        if policy is None:
            actions = np.zeros((env.num_envs, env.num_actions))
        else:
            with torch.inference_mode():
                actions = policy(env.get_observations()).numpy()
        targets = env.targets(actions)
        env.frame = np.minimum(env.frame + 1, ref.n_frames - 1)
        return targets

    return record(sim, 0, ref.n_frames, drive)


def tracking_error(ex: Executed, ref: Reference) -> float:
    """Mean distance (m) of an execution's object from the object trajectory the policy was asked
    to follow (the reconstruction, never the truth); inf for an invalid execution."""
    if not ex.valid:
        return float("inf")
    return float(np.linalg.norm(ex.obj_transl - ref.obj_transl, axis=1).mean())


def tracks(ex: Executed, ref: Reference, cfg) -> bool:
    """Whether an execution's object stays within the env's termination thresholds of the object
    trajectory it was asked to follow (`cfg.term_pos` m, `cfg.term_rot` rad: `EnvConfig`) on every
    frame: the refiners' early-stopping test (the reconstruction, never the truth)."""
    if not ex.valid:
        return False
    d = np.linalg.norm(ex.obj_transl - ref.obj_transl, axis=1)
    theta = _angle(ex.obj_rot, ref.obj_rot)
    return bool((d <= cfg.term_pos).all() and (theta <= cfg.term_rot).all())


def select_execution(refined: Executed, open_loop: Executed, ref: Reference) -> tuple[Executed, str]:
    """The refined execution unless the open-loop one follows the reconstructed object trajectory
    better (`tracking_error`): a residual policy trained for a few iterations can do worse than
    no residual. Judged on the reconstruction only, so the choice uses no ground truth."""
    if tracking_error(open_loop, ref) < tracking_error(refined, ref):
        return open_loop, "open_loop"
    return refined, "refined"
