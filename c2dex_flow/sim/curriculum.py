"""The residual PPO's training curriculum (`sim.ppo.curriculum`, issue 21), after ManipTrans'
residual stage (../shared/reference/methods.md §1.6, §8): gravity from `gravity_from` × g to g
and the object's friction from `friction_from` × to its own (ManipTrans: 0 → 1 and 3 → 1,
linear over 1,920 frames), the env's termination thresholds from `term_from` × to their values
(ManipTrans tightens by an exponential decay from 2.9 × its final 2 cm / 30°; linear here), all
over the first `iterations` PPO iterations, the true physics after.

The assist lives in a *copy* of the scene's `MjModel` that only the training copies step
(`training_model`): the evaluated rollout, built from the caller's model, never sees it
(tests/test_sim_curriculum.py fails if it does).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace

import mujoco
import numpy as np


@dataclass(frozen=True)
class CurriculumConfig:
    iterations: int = 0           # PPO iterations over which the assist decays to none (0: off)
    gravity_from: float = 0.0     # × gravity at iteration 0
    friction_from: float = 3.0    # × friction at iteration 0
    term_from: float = 2.9        # × the termination thresholds at iteration 0 (ManipTrans: 1/0.343)

    def __post_init__(self) -> None:
        problems = [f"{k} must be ≥ 0, got {getattr(self, k)}" for k in
                    ("iterations", "gravity_from", "friction_from", "term_from") if getattr(self, k) < 0]
        if problems:
            raise ValueError("sim.ppo curriculum: " + "; ".join(problems))

    @property
    def on(self) -> bool:
        return self.iterations > 0


def training_model(model: mujoco.MjModel, cfg: CurriculumConfig) -> mujoco.MjModel:
    """The model the training copies step: a copy when the curriculum is on, else `model`."""
    return copy.deepcopy(model) if cfg.on else model


class Assist:
    """Applies the curriculum of iteration `it` to the training model and env (`set`)."""

    def __init__(self, train: mujoco.MjModel, true: mujoco.MjModel, object_geoms, cfg: CurriculumConfig):
        if cfg.on and train is true:
            raise ValueError("curriculum: the training model must be a copy (training_model), "
                             "not the model the evaluation runs in")
        self.model, self.cfg = train, cfg
        self.geoms = np.asarray(object_geoms, int)
        self.gravity = np.array(true.opt.gravity)
        self.friction = np.array(true.geom_friction[self.geoms])

    def scale(self, it: int) -> float:
        """The assist left at iteration `it`: 1 at the start, 0 from `iterations` on."""
        return 0.0 if not self.cfg.on else max(0.0, 1.0 - it / self.cfg.iterations)

    def set(self, it: int, env) -> dict[str, float]:
        """Put iteration `it`'s gravity and friction in the training model and its thresholds in
        `env` (a ResidualEnv whose `base_cfg` holds the true ones); the factors applied."""
        a = self.scale(it)
        g = 1.0 + a * (self.cfg.gravity_from - 1.0)
        f = 1.0 + a * (self.cfg.friction_from - 1.0)
        t = 1.0 + a * (self.cfg.term_from - 1.0)
        if self.cfg.on:
            self.model.opt.gravity[:] = g * self.gravity
            self.model.geom_friction[self.geoms] = f * self.friction
            base = env.base_cfg
            env.cfg = replace(base, term_pos=t * base.term_pos, term_rot=t * base.term_rot)
        return {"gravity": g, "friction": f, "term": t}


__all__ = ["Assist", "CurriculumConfig", "training_model"]
