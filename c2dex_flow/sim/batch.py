"""N copies of one scene stepped in parallel, one `MjData` per copy. Used by open-loop replay
(N = 1) and the RL env. Two steppers, identical physics:

- `rollout` (default): one `mujoco.rollout` call per frame over all copies (its C++ thread
  pool, `threads` threads, no Python per physics step), then each copy's final state is set
  back into its `MjData` and `mj_forward` computes its contacts and sites;
- `threads`: a Python thread pool over the copies calling `mj_step` (which releases the GIL).

A frame of the trajectory is `substeps` physics steps with constant servo targets and a
constant mocap (wrist) target; `frame_dt = substeps · timestep = 1 / fps` exactly (the
timestep is adjusted to make it so).

A copy *diverges* when its state becomes non-finite, MuJoCo reports an unstable
acceleration (mjWARN_BADQACC: it then resets the data itself, which the rollout stepper sees
as simulated time jumping back), or a body moves faster than `SceneConfig.max_speed`; the
flag stays set until that copy is reset.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from .scene import SceneConfig, SceneIndex


@dataclass
class Reference:
    """What a scene is driven by and judged against, per frame (T frames)."""

    q_full: np.ndarray          # (T, J) the trajectory's full joint vector, in `full_names` order
    full_names: list[str]
    ctrl: np.ndarray            # (T, nu) servo targets in actuator order
    wrist_rot: np.ndarray       # (T, 3, 3) hand base → world
    wrist_transl: np.ndarray    # (T, 3)
    obj_rot: np.ndarray         # (T, 3, 3) the object → world the policy is asked to follow
    obj_transl: np.ndarray      # (T, 3)
    contact_active: np.ndarray  # (T, 5) bool
    fps: float
    start: np.ndarray | None = None  # (4, 4) the object's pose at frame 0 (default: the target's)

    @property
    def n_frames(self) -> int:
        return len(self.ctrl)


def make_reference(traj, index: SceneIndex, obj_poses: np.ndarray, start: np.ndarray | None = None,
                   ctrl: np.ndarray | None = None) -> Reference:
    """A `Reference` from a RobotTrajectory, the object poses to follow (T, 4, 4) and the
    object's initial pose (4, 4; default the first of `obj_poses`). `ctrl` (T, nu, actuator
    order) replaces the trajectory's own joints as servo targets (e.g. `grip.grip_targets`);
    resets still start from the trajectory's joints."""
    T = traj.n_frames
    if len(obj_poses) != T:
        raise ValueError(f"reference: the trajectory has {T} frames, the object truth {len(obj_poses)}")
    cols = [traj.full_joint_names.index(n) for n in index.ctrl_joints]
    servo = traj.q_full[:, cols] if ctrl is None else np.asarray(ctrl, np.float64)
    if servo.shape != (T, len(cols)):
        raise ValueError(f"reference: servo targets of shape {servo.shape}, expected {(T, len(cols))}")
    return Reference(traj.q_full, list(traj.full_joint_names), servo,
                     traj.wrist_rot, traj.wrist_transl, obj_poses[:, :3, :3], obj_poses[:, :3, 3],
                     np.asarray(traj.contact_active, bool), float(traj.fps),
                     None if start is None else np.asarray(start, np.float64))


def _quats(R: np.ndarray) -> np.ndarray:
    """(…, 3, 3) → (…, 4) wxyz."""
    xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    return xyzw[:, [3, 0, 1, 2]].reshape(*R.shape[:-2], 4)


def _mats(q: np.ndarray) -> np.ndarray:
    """(…, 4) wxyz → (…, 3, 3)."""
    return Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(*q.shape[:-1], 3, 3)


class BatchSim:
    """`n` copies of `model` (see module)."""

    def __init__(self, model: mujoco.MjModel, index: SceneIndex, fps: float, n: int = 1,
                 threads: int = 1, cfg: SceneConfig | None = None, stepper: str = "rollout"):
        if stepper not in ("rollout", "threads"):
            raise ValueError(f"stepper must be 'rollout' or 'threads', got {stepper!r}")
        self.stepper = stepper
        self.cfg = cfg or SceneConfig()
        self.model, self.index, self.n = model, index, n
        self.substeps = max(1, round(1.0 / (fps * model.opt.timestep)))
        model.opt.timestep = 1.0 / (fps * self.substeps)
        self.datas = [mujoco.MjData(model) for _ in range(n)]
        self.threads = max(1, min(threads, n))
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._cspec = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS
                       | mujoco.mjtState.mjSTATE_MOCAP_QUAT)
        self._nstate = mujoco.mj_stateSize(model, self._spec)
        n_threads = self.threads if stepper == "rollout" else 0
        self._thread_datas = [mujoco.MjData(model) for _ in range(n_threads)]
        self._chunks = [list(range(i, n, self.threads)) for i in range(self.threads)]
        self.diverged = np.zeros(n, bool)
        self.force = np.zeros(n)          # total hand → object normal force after the last frame, N
        self.n_contacts = np.zeros(n, int)
        self.tip_force = np.zeros((n, 5))  # per fingertip link, N
        self._is_hand = np.zeros(model.ngeom, bool)
        self._is_hand[index.hand_geoms] = True
        self._is_obj = np.zeros(model.ngeom, bool)
        self._is_obj[index.object_geoms] = True
        self._tip_of_body = np.full(model.nbody, -1)
        for f, s in enumerate(index.tip_sites):
            if s >= 0:
                self._tip_of_body[model.site_bodyid[s]] = f
        self._jnt_qpos = {model.joint(n_).name: int(model.joint(n_).qposadr[0]) for n_ in range(model.njnt)}

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    # ------------------------------------------------------------------ state
    def reset(self, envs, ref: Reference, frames) -> None:
        """Put copies `envs` in the reference state of `frames`: hand joints and wrist from the
        trajectory, object at its true pose with its finite-difference velocity, at rest
        otherwise."""
        m, idx = self.model, self.index
        for e, k in zip(envs, frames, strict=True):
            d = self.datas[e]
            mujoco.mj_resetData(m, d)
            for name, v in zip(ref.full_names, ref.q_full[k], strict=True):
                if name in self._jnt_qpos:
                    d.qpos[self._jnt_qpos[name]] = v
            d.qpos[idx.base_qpos:idx.base_qpos + 3] = ref.wrist_transl[k]
            d.qpos[idx.base_qpos + 3:idx.base_qpos + 7] = _quats(ref.wrist_rot[k])
            if k == 0 and ref.start is not None:
                rot, transl = ref.start[:3, :3], ref.start[:3, 3]
            else:
                rot, transl = ref.obj_rot[k], ref.obj_transl[k]
            d.qpos[idx.object_qpos:idx.object_qpos + 3] = transl
            d.qpos[idx.object_qpos + 3:idx.object_qpos + 7] = _quats(rot)
            if 0 < k + 1 < ref.n_frames:
                v = idx.object_dof
                d.qvel[v:v + 3] = (ref.obj_transl[k + 1] - ref.obj_transl[k]) * ref.fps
                rel = ref.obj_rot[k].T @ ref.obj_rot[k + 1]
                d.qvel[v + 3:v + 6] = Rotation.from_matrix(rel).as_rotvec() * ref.fps
            d.mocap_pos[0] = ref.wrist_transl[k]
            d.mocap_quat[0] = _quats(ref.wrist_rot[k])
            d.ctrl[:] = ref.ctrl[k]
            mujoco.mj_forward(m, d)
            self.diverged[e] = False
            self.force[e], self.n_contacts[e], self.tip_force[e] = 0.0, 0, 0.0

    # ------------------------------------------------------------------ stepping
    def _run(self, envs, ctrl, mpos, mquat) -> None:
        m = self.model
        bad = mujoco.mjtWarning.mjWARN_BADQACC
        for e in envs:
            if self.diverged[e]:
                continue
            d = self.datas[e]
            d.ctrl[:] = ctrl[e]
            d.mocap_pos[0] = mpos[e]
            d.mocap_quat[0] = mquat[e]
            before = d.warning[bad].number
            for _ in range(self.substeps):
                mujoco.mj_step(m, d)
            self._contacts(e)
            if (d.warning[bad].number != before or not np.isfinite(d.qpos).all()
                    or not np.isfinite(d.qvel).all() or np.abs(d.qvel).max() > self.cfg.max_speed):
                self.diverged[e] = True

    def _rollout(self, ctrl, mpos, mquat) -> None:
        from mujoco import rollout

        m = self.model
        init = np.empty((self.n, self._nstate))
        for e, d in enumerate(self.datas):
            mujoco.mj_getState(m, d, init[e], self._spec)
        control = np.concatenate([ctrl, mpos, mquat], axis=1)[:, None, :]
        state, _ = rollout.rollout(m, self._thread_datas, init, control, control_spec=self._cspec,
                                   nstep=self.substeps, persistent_pool=self.threads > 1)
        nq, nv = m.nq, m.nv
        times = np.concatenate([init[:, :1], state[:, :, 0]], axis=1)
        with np.errstate(invalid="ignore"):
            bad = (~np.isfinite(state).all(axis=(1, 2)) | (np.diff(times, axis=1) <= 0).any(axis=1)
                   | ~(np.abs(state[:, :, 1 + nq:1 + nq + nv]).max(axis=(1, 2)) <= self.cfg.max_speed))
        self.diverged |= bad
        if self._pool is None:
            self._settle(range(self.n), state, ctrl, mpos, mquat)
        else:
            list(self._pool.map(lambda ch: self._settle(ch, state, ctrl, mpos, mquat), self._chunks))

    def _settle(self, envs, state, ctrl, mpos, mquat) -> None:
        """Copies `envs` take their rollout's last state; contacts and sites recomputed."""
        m = self.model
        for e in envs:
            d = self.datas[e]
            if self.diverged[e]:
                continue
            s = state[e]
            mujoco.mj_setState(m, d, s[-1], self._spec)
            d.ctrl[:] = ctrl[e]
            d.mocap_pos[0] = mpos[e]
            d.mocap_quat[0] = mquat[e]
            mujoco.mj_forward(m, d)
            self._contacts(e)

    def _contacts(self, e: int) -> None:
        """Hand–object normal forces of copy `e` (vectorised over its contacts; with elliptic
        cones a contact's first constraint row is its normal force)."""
        m, d = self.model, self.datas[e]
        tips = np.zeros(5)
        if d.ncon == 0:
            self.force[e], self.n_contacts[e], self.tip_force[e] = 0.0, 0, tips
            return
        geom = d.contact.geom
        obj1, obj2 = self._is_obj[geom[:, 0]], self._is_obj[geom[:, 1]]
        hand1, hand2 = self._is_hand[geom[:, 0]], self._is_hand[geom[:, 1]]
        sel = (obj1 & hand2) | (obj2 & hand1)
        adr = d.contact.efc_address[sel]
        fn = np.where(adr >= 0, np.abs(d.efc_force[np.maximum(adr, 0)]), 0.0)
        hand_geom = np.where(obj1[sel], geom[sel, 1], geom[sel, 0])
        tip_of = self._tip_of_body[m.geom_bodyid[hand_geom]]
        np.add.at(tips, tip_of[tip_of >= 0], fn[tip_of >= 0])
        self.force[e], self.n_contacts[e], self.tip_force[e] = float(fn.sum()), int(sel.sum()), tips

    def step(self, ctrl: np.ndarray, wrist_rot: np.ndarray, wrist_transl: np.ndarray) -> None:
        """One trajectory frame for every copy: servo targets (n, nu), wrist targets (n, 3, 3)
        and (n, 3)."""
        ctrl = np.asarray(ctrl, np.float64)
        mquat = _quats(np.asarray(wrist_rot, np.float64))
        mpos = np.asarray(wrist_transl, np.float64)
        if self.stepper == "rollout":
            self._rollout(ctrl, mpos, mquat)
        elif self._pool is None:
            self._run(range(self.n), ctrl, mpos, mquat)
        else:
            list(self._pool.map(lambda ch: self._run(ch, ctrl, mpos, mquat), self._chunks))

    # ------------------------------------------------------------------ reading
    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3, 3), (n, 3): object → world of every copy (NaN where diverged)."""
        a = self.index.object_qpos
        q = np.array([d.qpos[a:a + 7] for d in self.datas])
        rot, t = _mats(_safe_quat(q[:, 3:])), q[:, :3].copy()
        rot[self.diverged], t[self.diverged] = np.nan, np.nan
        return rot, t

    def object_velocity(self) -> np.ndarray:
        """(n, 6) linear (world) and angular (body) velocity of the object."""
        a = self.index.object_dof
        return np.array([d.qvel[a:a + 6] for d in self.datas])

    def wrist_pose(self) -> tuple[np.ndarray, np.ndarray]:
        a = self.index.base_qpos
        q = np.array([d.qpos[a:a + 7] for d in self.datas])
        return _mats(_safe_quat(q[:, 3:])), q[:, :3].copy()

    def joints(self) -> np.ndarray:
        """(n, nu) measured positions of the actuated joints, in actuator order."""
        adr = [self._jnt_qpos[n] for n in self.index.ctrl_joints]
        return np.array([d.qpos[adr] for d in self.datas])

    def tips(self) -> np.ndarray:
        """(n, 5, 3) fingertip keypoint positions (NaN for a hand without that site)."""
        sites = self.index.tip_sites
        out = np.full((self.n, 5, 3), np.nan)
        for e, d in enumerate(self.datas):
            for f, s in enumerate(sites):
                if s >= 0:
                    out[e, f] = d.site_xpos[s]
        return out


def _safe_quat(q: np.ndarray) -> np.ndarray:
    q = np.where(np.isfinite(q), q, 0.0)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    bad = norm[..., 0] < 1e-9
    q[bad] = [1.0, 0.0, 0.0, 0.0]
    norm[bad] = 1.0
    return q / norm
