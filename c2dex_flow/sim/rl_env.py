"""A batched residual-control environment implementing rsl-rl-lib's `VecEnv` (ManipTrans-style,
../shared/reference/methods.md §1, scaled to one hand, one object and a 30 fps reference).

- Action (6 + nu, clipped to ±1): wrist translation residual (× `pos_scale` m), wrist rotation
  residual (rotation vector × `rot_scale` rad, applied in the world frame), finger residuals
  (× `finger_scale` of each joint's range); targets = reference of the next frame + residual.
- Reference state initialisation: each reset starts at a uniform random frame of
  [0, rsi_fraction·T) (hand joints and wrist from the trajectory, object at its target pose;
  frame 0 uses the object's true initial pose).
- Observation (`policy` group): phase, joint errors to this and the next reference frame,
  wrist pose error, object position relative to the wrist, object pose error and the next
  target's offset, object velocity, fingertips relative to the object, fingertip contact
  forces / weight, the next frame's active contacts. Non-finite entries → 0, clipped to ±5.
- Reward (ManipTrans' weighted sum of exp kernels): object position 5·exp(−80 d), object
  rotation 1·exp(−3 θ), wrist 0.1·exp(−40 d) + 0.6·exp(−θ), joints 0.5·exp(−5 mean|Δq|),
  fingertips (thumb … little) 0.9/0.8/0.75/0.6/0.6 · exp(−100/90/80/60/60 · d), contact
  1·exp(−1/(Σ_active F_tip/(m g) + 1e−5)).
- Termination after ≥ `min_steps` steps: object farther than `term_pos` from its target or
  rotated more than `term_rot`; a diverged simulation at once (reward 0). Reaching the end of
  the reference (or `max_episode_length`) is a time-out.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

try:
    from rsl_rl.env import VecEnv
    from tensordict import TensorDict
except ImportError:  # rsl-rl-lib (with tensordict) is the `rl` extra; replay works without it
    VecEnv = object  # type: ignore[misc,assignment]
    TensorDict = None  # type: ignore[misc,assignment]

from .batch import BatchSim, Reference, quat_conj, quat_exp, quat_log, quat_mul, quats_of

TIP_WEIGHTS = np.array([0.9, 0.8, 0.75, 0.6, 0.6])
TIP_KERNELS = np.array([100.0, 90.0, 80.0, 60.0, 60.0])


@dataclass(frozen=True)
class EnvConfig:
    num_envs: int = 16
    threads: int = 2
    pos_scale: float = 0.02         # m per unit action
    rot_scale: float = 0.2          # rad per unit action
    finger_scale: float = 0.15      # of each joint's range per unit action
    rsi_fraction: float = 0.9
    term_pos: float = 0.06          # m
    term_rot: float = 1.0           # rad
    min_steps: int = 8
    max_episode_length: int = 400
    seed: int = 0


def reference_tips(sim: BatchSim, ref: Reference) -> np.ndarray:
    """(T, 5, 3) fingertip positions of the reference hand (NaN where the hand has no tip site)."""
    m, idx = sim.model, sim.index
    d = mujoco.MjData(m)
    out = np.full((ref.n_frames, 5, 3), np.nan)
    adr = {m.joint(j).name: int(m.joint(j).qposadr[0]) for j in range(m.njnt)}
    for k in range(ref.n_frames):
        for name, v in zip(ref.full_names, ref.q_full[k], strict=True):
            if name in adr:
                d.qpos[adr[name]] = v
        d.qpos[idx.base_qpos:idx.base_qpos + 3] = ref.wrist_transl[k]
        mujoco.mju_mat2Quat(d.qpos[idx.base_qpos + 3:idx.base_qpos + 7], ref.wrist_rot[k].reshape(9))
        mujoco.mj_kinematics(m, d)
        for f, s in enumerate(idx.tip_sites):
            if s >= 0:
                out[k, f] = d.site_xpos[s]
    return out


def object_weight(sim: BatchSim) -> float:
    """The scene's object weight m·|g| (N; at least 1e-6), what fingertip forces are measured in."""
    return max(sim.index.mass * float(np.linalg.norm(sim.model.opt.gravity)), 1e-6)


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    cos = (np.einsum("nij,nij->n", Ra, Rb) - 1) / 2
    return np.arccos(np.clip(np.nan_to_num(cos, nan=-1.0), -1.0, 1.0))


class ResidualEnv(VecEnv):
    """`num_envs` copies of one scene following one reference (see module)."""

    def __init__(self, sim: BatchSim, ref: Reference, cfg: EnvConfig):
        if sim.n != cfg.num_envs:
            raise ValueError(f"residual env: the simulator has {sim.n} copies, "
                             f"the config {cfg.num_envs} envs")
        if ref.n_frames < 3:
            raise ValueError(f"residual env: the reference has {ref.n_frames} frames, at least 3 needed")
        self.sim, self.ref, self.cfg = sim, ref, cfg
        self.num_envs = cfg.num_envs
        self.nu = sim.model.nu
        self.num_actions = 6 + self.nu
        self.max_episode_length = cfg.max_episode_length
        self.device = "cpu"
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.rng = np.random.default_rng(cfg.seed)
        self.lo, self.hi = (sim.model.actuator_ctrlrange[:, i].copy() for i in (0, 1))
        self.ref_tips = reference_tips(sim, ref)
        # the reference orientations as quaternions: the wrist targets, and the inverses for the
        # pose errors of reward and observation
        self._wrist_q = quats_of(ref.wrist_rot)
        self._wrist_q_inv = quat_conj(self._wrist_q)
        self._obj_q_inv = quat_conj(quats_of(ref.obj_rot))
        self.weight = object_weight(sim)
        self.frame = np.zeros(self.num_envs, int)
        self.residual_rsi = True
        self.reward_sum = 0.0
        self.reward_steps = 0
        self._reset(np.arange(self.num_envs))
        self._obs = self._observe()

    def _reset(self, envs: np.ndarray, frames: np.ndarray | None = None) -> None:
        if len(envs) == 0:
            return
        if frames is None:
            top = max(1, int(self.cfg.rsi_fraction * (self.ref.n_frames - 2)))
            frames = self.rng.integers(0, top, len(envs)) if self.residual_rsi else np.zeros(len(envs), int)
        self.sim.reset(list(envs), self.ref, list(frames))
        self.frame[envs] = frames
        self.episode_length_buf[torch.as_tensor(envs)] = 0

    def reset_to(self, frame: int | np.ndarray = 0) -> TensorDict:
        """Every copy to the reference state of `frame` (the deterministic final rollout), or
        copy i to `frame[i]` (num_envs,)."""
        frames = np.broadcast_to(np.asarray(frame, int), (self.num_envs,)).copy()
        self._reset(np.arange(self.num_envs), frames)
        self._obs = self._observe()
        return self.get_observations()

    def get_observations(self) -> TensorDict:
        return TensorDict({"policy": self._obs}, batch_size=[self.num_envs])

    # ------------------------------------------------------------------ targets
    def targets(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ctrl (n, nu), wrist orientation (n, 4) wxyz, wrist position (n, 3)) of the next frame
        for `actions` (num_envs, 6 + nu): `BatchSim.step`'s arguments."""
        a = np.clip(np.nan_to_num(np.asarray(actions, np.float64)), -1.0, 1.0)
        k1 = np.minimum(self.frame + 1, self.ref.n_frames - 1)
        c = self.cfg
        ctrl = np.clip(self.ref.ctrl[k1] + a[:, 6:] * c.finger_scale * (self.hi - self.lo), self.lo, self.hi)
        transl = self.ref.wrist_transl[k1] + a[:, :3] * c.pos_scale
        quat = quat_mul(quat_exp(a[:, 3:6] * c.rot_scale), self._wrist_q[k1])   # world-frame residual
        return ctrl, quat, transl

    def step(self, actions: torch.Tensor):
        self.sim.step(*self.targets(actions.detach().cpu().numpy()))
        self.frame = np.minimum(self.frame + 1, self.ref.n_frames - 1)
        self.episode_length_buf += 1
        reward, obj_err, rot_err = self._reward()
        steps = self.episode_length_buf.numpy()
        diverged = self.sim.diverged.copy()
        failed = diverged | ((steps >= self.cfg.min_steps)
                             & ((obj_err > self.cfg.term_pos) | (rot_err > self.cfg.term_rot)))
        time_out = ~failed & ((self.frame >= self.ref.n_frames - 1) | (steps >= self.max_episode_length))
        reward = np.where(diverged, 0.0, reward)
        done = failed | time_out
        self.reward_sum += float(reward.sum())
        self.reward_steps += len(reward)
        alive = obj_err[~diverged]
        log = {"/obj_err_m": float(alive.mean()) if len(alive) else 0.0, "/terminated": float(failed.mean())}
        self._reset(np.flatnonzero(done))
        self._obs = self._observe()
        extras = {"time_outs": torch.as_tensor(time_out), "log": log}
        return (self.get_observations(), torch.as_tensor(reward, dtype=torch.float32),
                torch.as_tensor(done, dtype=torch.long), extras)

    # ------------------------------------------------------------------ reward, observation
    def _pose_rotvecs(self) -> tuple[np.ndarray, np.ndarray]:
        """(wrist, object) rotation errors (n, 3) of the current state against the current
        frames' reference, log(q_ref⁻¹ ⊗ q) (R_refᵀ R as a rotation vector); once per state, for
        reward and observation. A diverged object reads the identity (its error the reference's)."""
        k, sim = self.frame, self.sim

        def compute():
            return (quat_log(quat_mul(self._wrist_q_inv[k], sim.wrist_quat())),
                    quat_log(quat_mul(self._obj_q_inv[k], sim.object_quat())))
        return sim.per_state(("pose_rotvecs", id(self), k.tobytes()), compute)

    def _reward(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k, ref, sim = self.frame, self.ref, self.sim
        w_rotvec, o_rotvec = self._pose_rotvecs()
        obj_err = np.nan_to_num(np.linalg.norm(sim.object_position() - ref.obj_transl[k], axis=1), nan=np.inf)
        rot_err = np.where(sim.diverged, np.pi, np.linalg.norm(o_rotvec, axis=1))
        w_err = np.linalg.norm(sim.wrist_position() - ref.wrist_transl[k], axis=1)
        w_rot = np.linalg.norm(w_rotvec, axis=1)
        q_err = np.abs(sim.joints() - ref.ctrl[k]).mean(axis=1)
        tip_d = np.linalg.norm(sim.tips() - self.ref_tips[k], axis=2)          # (n, 5)
        tips = np.nansum(TIP_WEIGHTS * np.exp(-TIP_KERNELS * tip_d), axis=1)
        active = ref.contact_active[k]
        force = (sim.tip_force * active).sum(axis=1) / self.weight
        r = (5.0 * np.exp(-80.0 * obj_err) + 1.0 * np.exp(-3.0 * rot_err)
             + 0.1 * np.exp(-40.0 * w_err) + 0.6 * np.exp(-w_rot) + 0.5 * np.exp(-5.0 * q_err) + tips
             + 1.0 * np.exp(-1.0 / (force + 1e-5)))
        return np.nan_to_num(r), obj_err, rot_err

    def _observe(self) -> torch.Tensor:
        k, ref, sim = self.frame, self.ref, self.sim
        kn = np.minimum(k + 1, ref.n_frames - 1)
        q = sim.joints()
        otr = sim.object_position()
        wtr = sim.wrist_position()
        vel = sim.object_velocity()
        rel_tips = (sim.tips() - otr[:, None]).reshape(self.num_envs, -1)
        w_rotvec, o_rotvec = self._pose_rotvecs()
        o_rotvec = np.where(sim.diverged[:, None], 0.0, o_rotvec)     # a diverged object reads 0
        parts = [(k / (ref.n_frames - 1))[:, None], q - ref.ctrl[k], ref.ctrl[kn] - q,
                 10 * (wtr - ref.wrist_transl[k]), w_rotvec, 10 * (otr - wtr),
                 10 * (otr - ref.obj_transl[k]), 10 * (ref.obj_transl[kn] - otr), o_rotvec,
                 vel[:, :3], 0.1 * vel[:, 3:], 10 * rel_tips, np.minimum(sim.tip_force / self.weight, 5.0),
                 ref.contact_active[kn].astype(np.float64)]
        obs = np.clip(np.nan_to_num(np.concatenate(parts, axis=1), nan=0.0, posinf=5.0, neginf=-5.0), -5, 5)
        return torch.as_tensor(obs, dtype=torch.float32)

    def mean_reward(self) -> float:
        """Mean per-step reward since the last call (one training iteration's worth)."""
        value = self.reward_sum / max(self.reward_steps, 1)
        self.reward_sum, self.reward_steps = 0.0, 0
        return value
