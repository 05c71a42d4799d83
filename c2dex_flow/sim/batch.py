"""N copies of one scene stepped in parallel, one `MjData` per copy. Used by open-loop replay
(N = 1) and the RL env. Two steppers, identical physics:

- `rollout` (default): one `mujoco.rollout` call per frame over all copies (a C++ thread
  pool of `threads` threads owned by the sim, no Python per physics step), with `scene.py`'s
  read-out sensors computed in each substep's forward pass; the last substep's give the
  contact forces and fingertip sites. The copies' states stay in one (n, nstate) array; a
  copy's `MjData` is only written on a reset or where the sensors cannot answer (no such
  sensors in the model, more contacts than their slots): there the frame is stepped again
  with `mj_step` from its start, the same steps, and `MjData` holds the same quantities;
- `threads`: a Python thread pool over the copies calling `mj_step` (which releases the GIL);
- `warp`: MuJoCo Warp, all copies as the worlds of one device data (`warp_stepper.py`; CUDA
  where present, else Warp's CPU device), the same scene in float32; contacts and sites come
  from a host forward pass of each copy's state before the frame's last substep. Divergence
  is judged on the frame's final state only (the CPU steppers check every substep).

The readers (`object_pose`, `object_position`, `object_quat`, `wrist_pose`, `wrist_position`,
`wrist_quat`, `joints`, `tips`, `object_velocity`) are
vectorised over the state array, computed once per state and returned read-only. The contact
read-out (`force`, `n_contacts`, `tip_force`) and `tips` of the CPU steppers are what the
frame's last `mj_step` leaves in `MjData`: its forward pass, at the state one substep before the
frame's end (the contact forces acting over that substep; 2 ms at the default timestep).

A frame of the trajectory is `substeps` physics steps with constant servo targets;
`frame_dt = substeps · timestep = 1 / fps` exactly (the timestep is adjusted to make it so).
The mocap (wrist) target moves from the previous frame's pose to this frame's over the frame's
substeps (linear in position, normalised-linear in the quaternion), as a wrist following a
30 fps trajectory moves between samples, and it is led by the weld's lag (`weld_lag`: MuJoCo
treats the mocap body as still, so the welded hand trails a moving target by 2 τ ζ² · v, 2 cm
at 1 m/s with the weld's τ = 10 ms): `SceneConfig.wrist_path = "track"`, the default.
`"interpolate"` leaves the lag (the hand 1–2 cm behind its trajectory while it moves, off the
object it should hold); `"hold"` jumps once per frame, and the weld then snaps the hand a
frame's travel (1 cm at 0.3 m/s) within a few milliseconds, accelerations of 10–20 g that
shake a held object loose (issue 20; docs/sim.md "Stepping").

A copy *diverges* when its state becomes non-finite, MuJoCo reports an unstable
acceleration (mjWARN_BADQACC: it then resets the data itself, which the rollout stepper sees
as simulated time jumping back), or a body moves faster than `SceneConfig.max_speed`; the
flag stays set until that copy is reset.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from c2dex_flow.joints import joint_columns

from .scene import FINGERS, SceneConfig, SceneIndex

STEPPERS = ("rollout", "threads", "warp")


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
    joints = joint_columns(traj.full_joint_names, traj.q_full, index.ctrl_joints)  # also checks the names
    servo = joints if ctrl is None else np.asarray(ctrl, np.float64)
    if servo.shape != joints.shape:
        raise ValueError(f"reference: servo targets of shape {servo.shape}, expected {joints.shape}")
    return Reference(traj.q_full, list(traj.full_joint_names), servo,
                     traj.wrist_rot, traj.wrist_transl, obj_poses[:, :3, :3], obj_poses[:, :3, 3],
                     np.asarray(traj.contact_active, bool), float(traj.fps),
                     None if start is None else np.asarray(start, np.float64))


@dataclass
class Snapshot:
    """One copy's state (`BatchSim.snapshot`), to put copies back into (`BatchSim.restore`)."""

    state: np.ndarray           # (nstate,) FULLPHYSICS
    mocap_pos: np.ndarray       # (3,) the wrist target the last frame ended at
    mocap_quat: np.ndarray      # (4,) wxyz
    tips: np.ndarray            # (5, 3) fingertip sites
    force: float                # N, hand → object in the last frame's read-out
    n_contacts: int
    tip_force: np.ndarray       # (5,) N
    diverged: bool
    warmstart: np.ndarray       # (nv,) the constraint solver's warm start (`BatchSim.warmstart`)


_EYE = np.eye(3)
_ORTHO_TOL = 1e-12 + 1e-5 * _EYE   # scipy's orthogonality test: isclose(R Rᵀ, I, atol=1e-12)


def rotation_of(R: np.ndarray) -> Rotation:
    """`Rotation.from_matrix(R)` of a stack (n, 3, 3), bit-identical, with less per-call
    overhead: scipy's own determinant and orthogonality tests and SVD projection of the
    matrices failing the latter, then its conversion of valid matrices. Not
    `io.poses.project_to_rotation` on purpose: that projects every matrix and flips
    reflections, which would change the bits scipy gives (and the rollouts built on them)."""
    R = np.asarray(R, np.float64)
    if R.ndim != 3 or not np.isfinite(R).all() or (np.linalg.det(R) <= 0).any():
        return Rotation.from_matrix(R)          # scipy's errors and edge cases
    ok = (np.abs(R @ np.swapaxes(R, 1, 2) - _EYE) <= _ORTHO_TOL).all(axis=(1, 2))
    if not ok.any():
        U, _, Vt = np.linalg.svd(R, full_matrices=False)
        R = U @ Vt
    elif not ok.all():
        R = R.copy()
        U, _, Vt = np.linalg.svd(R[~ok], full_matrices=False)
        R[~ok] = U @ Vt
    return Rotation.from_matrix(R, assume_valid=True)


def quats_of(R: np.ndarray) -> np.ndarray:
    """(…, 3, 3) → (…, 4) wxyz."""
    xyzw = rotation_of(R.reshape(-1, 3, 3)).as_quat()
    return xyzw[:, [3, 0, 1, 2]].reshape(*R.shape[:-2], 4)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions (…, 4), broadcast."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(np.shape(a), np.shape(b)))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def quat_conj(q: np.ndarray) -> np.ndarray:
    """The inverse of unit wxyz quaternions (…, 4)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (…, 3) of unit wxyz quaternions (…, 4), the short way round (angle in
    [0, π]); without scipy's per-call checks, for the per-step observations."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    nv = np.sqrt(np.einsum("...i,...i->...", v, v))
    angle = 2.0 * np.arctan2(nv, q[..., 0])
    scale = np.divide(angle, nv, out=np.full_like(nv, 2.0), where=nv > 1e-12)  # 2 v near identity
    return v * scale[..., None]


def quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit wxyz quaternions (…, 4) of rotation vectors (…, 3); the identity, exactly, for 0."""
    angle = np.sqrt(np.einsum("...i,...i->...", rotvec, rotvec))
    half = 0.5 * angle
    # sin(θ/2)/θ, with its limit 1/2 near 0 (relative error θ²/24 < 1e-17 below 1e-8)
    scale = np.divide(np.sin(half), angle, out=np.full_like(angle, 0.5), where=angle > 1e-8)
    out = np.empty((*np.shape(angle), 4))
    out[..., 0] = np.cos(half)
    out[..., 1:] = rotvec * scale[..., None]
    return out


def _mats(q: np.ndarray) -> np.ndarray:
    """(…, 4) wxyz → (…, 3, 3)."""
    return Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(*q.shape[:-1], 3, 3)


def weld_lag(model: mujoco.MjModel, index: SceneIndex) -> float:
    """Seconds by which a body welded to a moving mocap body trails it at constant velocity.
    MuJoCo treats the mocap body as still, so the weld's damping b resists the motion its
    stiffness k pulls along: the body settles b/k · v behind. With solref (τ, ζ): b = 2/τ,
    k = 1/(τ² ζ²), so b/k = 2 τ ζ² (20 ms for mjcf_write's 0.01 s, 1: 1 cm at 0.5 m/s); with
    solref (−k, −b) directly b/k. 0 where the hand's base has no weld to a mocap body."""
    for i in range(model.neq):
        if model.eq_type[i] != mujoco.mjtEq.mjEQ_WELD:
            continue
        bodies = {int(model.eq_obj1id[i]), int(model.eq_obj2id[i])}
        if index.base_body in bodies and any(model.body_mocapid[b] >= 0 for b in bodies):
            ref0, ref1 = (float(v) for v in model.eq_solref[i])
            return 2.0 * ref0 * ref1 ** 2 if ref0 > 0 else ref1 / ref0
    return 0.0


class _Sensors:
    """Addresses of the read-out sensors (scene.py) in `sensordata`, or `ok` False where the
    model lacks them or they would not reproduce `BatchSim._contacts`."""

    def __init__(self, model: mujoco.MjModel, index: SceneIndex):
        self.ok = False

        def find(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)

        hand = find("c2dex_hand")
        tip_sites = [int(s) for s in index.tip_sites]
        tip_bodies = [int(b) for b in index.tip_bodies if b >= 0]
        if hand < 0 or len(set(tip_bodies)) != len(tip_bodies):
            return
        in_hand = np.zeros(model.nbody, bool)       # the sensor's subtree = the index's hand geoms?
        for b in range(1, model.nbody):
            a = b
            while a != 0 and a != index.base_body:
                a = model.body_parentid[a]
            in_hand[b] = a == index.base_body
        if set(np.flatnonzero(in_hand[model.geom_bodyid]).tolist()) != set(index.hand_geoms.tolist()):
            return
        self.hand = self._slots(model, hand)
        self.tips: list[tuple[int, int, int]] = []    # (finger, contact slots address, count)
        self.kp: list[tuple[int, int]] = []           # (finger, framepos address)
        for f, s in enumerate(tip_sites):
            if s < 0:
                continue
            tip, kp = find(f"c2dex_tip_{FINGERS[f]}"), find(f"c2dex_kp_{FINGERS[f]}")
            if tip < 0 or kp < 0 or model.sensor_objid[kp] != s:
                return
            self.tips.append((f, *self._slots(model, tip)))
            self.kp.append((f, int(model.sensor_adr[kp])))
        self.ok = True

    @staticmethod
    def _slots(model: mujoco.MjModel, sid: int) -> tuple[int, int]:
        """(address, slots) of a contact sensor reporting "found force" (4 values a slot)."""
        fields = ((1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND))
                  | (1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE)))
        if (model.sensor_type[sid] != mujoco.mjtSensor.mjSENS_CONTACT
                or model.sensor_intprm[sid, 0] != fields or model.sensor_intprm[sid, 1] != 0):
            raise ValueError(f"scene: sensor {model.sensor(sid).name} is not a 'found force' contact "
                             "sensor without reduction")
        return int(model.sensor_adr[sid]), int(model.sensor_dim[sid]) // 4


class BatchSim:
    """`n` copies of `model` (see module). `state` (n, nstate, FULLPHYSICS) is every copy's
    current state; with the `rollout` and `warp` steppers `datas[e]` is only scratch (a reset,
    a re-stepped frame, the host read-out), not the copy's state."""

    def __init__(self, model: mujoco.MjModel, index: SceneIndex, fps: float, n: int = 1,
                 threads: int = 1, cfg: SceneConfig | None = None, stepper: str = "rollout"):
        if stepper not in STEPPERS:
            raise ValueError(f"stepper must be one of {', '.join(STEPPERS)}, got {stepper!r}")
        from mujoco import rollout

        self.stepper = stepper
        self.cfg = cfg or SceneConfig()
        self.model, self.index, self.n = model, index, n
        self.substeps = max(1, round(1.0 / (fps * model.opt.timestep)))
        model.opt.timestep = 1.0 / (fps * self.substeps)
        self.datas = [mujoco.MjData(model) for _ in range(n)]
        self.threads = max(1, min(threads, n))
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 and stepper == "threads" else None
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._cspec = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS
                       | mujoco.mjtState.mjSTATE_MOCAP_QUAT)
        self._nstate = mujoco.mj_stateSize(model, self._spec)
        self.state = np.zeros((n, self._nstate))  # FULLPHYSICS state of every copy (read-only outside)
        # each copy's qacc_warmstart: FULLPHYSICS leaves it out, and a per-frame rollout that
        # started every frame's solver cold would not be the continuous simulation mj_step runs
        # (chaotic grasps drift apart by centimetres within a second)
        self.warmstart = np.zeros((n, model.nv))
        for e, d in enumerate(self.datas):
            mujoco.mj_getState(model, d, self.state[e], self._spec)
        self._tips = np.full((n, 5, 3), np.nan)   # fingertip sites of the last frame's read-out
        self._has_tip = np.asarray(index.tip_sites) >= 0
        self._tip_sites = np.asarray(index.tip_sites)[self._has_tip]
        self._tips[:, self._has_tip] = 0.0
        self._cache: dict = {}
        self._ref_states: tuple[Reference, tuple[np.ndarray, ...]] | None = None
        self._rollout_pool = None
        self._thread_datas: list[mujoco.MjData] = []
        # a list here receives each frame's substep controls (n, substeps, ncontrol) of the
        # rollout stepper: what a raw `mujoco.rollout` of the same motion is given (benchmarks)
        self.record_controls: list[np.ndarray] | None = None
        self.physics_s = 0.0              # wall seconds inside `mujoco.rollout` (rollout stepper; benchmarks)
        self.restepped = 0                # copy-frames stepped again with mj_step (`_resimulate`)
        if stepper == "rollout":
            pooled = self.threads > 1
            self._rollout_pool = rollout.Rollout(nthread=self.threads if pooled else 0)
            self._thread_datas = [mujoco.MjData(model) for _ in range(self.threads if pooled else 1)]
        self._warp = None
        if stepper == "warp":
            from .warp_stepper import WarpStepper
            self._warp = WarpStepper(model, n)
        self._sensors = _Sensors(model, index)
        self._chunks = [list(range(i, n, self.threads)) for i in range(self.threads)]
        self.diverged = np.zeros(n, bool)
        self.force = np.zeros(n)          # total hand → object normal force of the last frame's read-out, N
        self.n_contacts = np.zeros(n, int)
        self.tip_force = np.zeros((n, 5))  # per fingertip link, N
        self._is_hand = np.zeros(model.ngeom, bool)
        self._is_hand[index.hand_geoms] = True
        self._is_obj = np.zeros(model.ngeom, bool)
        self._is_obj[index.object_geoms] = True
        self._tip_of_body = np.full(model.nbody, -1)
        for f, b in enumerate(index.tip_bodies):
            if b >= 0:
                self._tip_of_body[b] = f
        self._jnt_qpos = {model.joint(n_).name: int(model.joint(n_).qposadr[0]) for n_ in range(model.njnt)}
        self._ctrl_qpos = np.array([self._jnt_qpos[j] for j in index.ctrl_joints], int)
        self.weld_lag = weld_lag(model, index)
        # the wrist target each copy's last frame ended at (where the next frame's path starts)
        self._mocap_pos = np.tile(model.body_pos[model.body_mocapid >= 0][:1], (n, 1)) if model.nmocap else \
            np.zeros((n, 3))
        self._mocap_quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._rollout_pool is not None:
            self._rollout_pool.close()
        self._rollout_pool = None

    # ------------------------------------------------------------------ state
    def _reference_states(self, ref: Reference) -> tuple[np.ndarray, ...]:
        """(qpos (T, nq), qvel (T, nv), wrist quaternions (T, 4)) of the reference states of
        every frame of `ref` (see `reset`), computed once per `Reference` (a record: not to be
        changed once a sim was reset to it)."""
        if self._ref_states is not None and self._ref_states[0] is ref:
            return self._ref_states[1]
        m, idx = self.model, self.index
        T = ref.n_frames
        ks = np.arange(T)
        obj_rot, obj_transl = ref.obj_rot.copy(), ref.obj_transl.copy()
        if ref.start is not None:                   # frame 0: the object's true initial pose
            obj_rot[0], obj_transl[0] = ref.start[:3, :3], ref.start[:3, 3]
        wrist_q, obj_q = quats_of(ref.wrist_rot), quats_of(obj_rot)
        k1 = np.minimum(ks + 1, T - 1)
        rel = np.stack([ref.obj_rot[k].T @ ref.obj_rot[j] for k, j in zip(ks, k1, strict=True)])
        spin = rotation_of(rel).as_rotvec() * ref.fps
        cols = [(i, self._jnt_qpos[name]) for i, name in enumerate(ref.full_names) if name in self._jnt_qpos]
        src, dst = np.array([c[0] for c in cols], int), np.array([c[1] for c in cols], int)
        qpos = np.tile(m.qpos0, (T, 1))
        qpos[:, dst] = ref.q_full[:, src]
        qpos[:, idx.base_qpos:idx.base_qpos + 3] = ref.wrist_transl
        qpos[:, idx.base_qpos + 3:idx.base_qpos + 7] = wrist_q
        qpos[:, idx.object_qpos:idx.object_qpos + 3] = obj_transl
        qpos[:, idx.object_qpos + 3:idx.object_qpos + 7] = obj_q
        qvel = np.zeros((T, m.nv))
        v = idx.object_dof
        qvel[:-1, v:v + 3] = (ref.obj_transl[1:] - ref.obj_transl[:-1]) * ref.fps
        qvel[:-1, v + 3:v + 6] = spin[:-1]
        self._ref_states = (ref, (qpos, qvel, wrist_q))
        return qpos, qvel, wrist_q

    def reset(self, envs, ref: Reference, frames) -> None:
        """Put copies `envs` in the reference state of `frames`: hand joints and wrist from the
        trajectory, object at its true pose with its finite-difference velocity, at rest
        otherwise."""
        m = self.model
        envs, frames = list(envs), list(frames)
        if len(envs) != len(frames):
            raise ValueError(f"reset: {len(envs)} copies but {len(frames)} frames")
        if not envs:
            return
        qpos, qvel, wrist_q = self._reference_states(ref)
        for e, k in zip(envs, frames, strict=True):
            d = self.datas[e]
            mujoco.mj_resetData(m, d)
            d.qpos[:] = qpos[k]
            d.qvel[:] = qvel[k]
            d.mocap_pos[0] = ref.wrist_transl[k]
            d.mocap_quat[0] = wrist_q[k]
            d.ctrl[:] = ref.ctrl[k]
            self._mocap_pos[e], self._mocap_quat[e] = ref.wrist_transl[k], wrist_q[k]
            mujoco.mj_kinematics(m, d)              # the sites; forces read 0 until the first frame
            mujoco.mj_getState(m, d, self.state[e], self._spec)
            self.warmstart[e] = 0.0                 # mj_resetData's cold start
            self._read_sites(e)
            self.diverged[e] = False
            self.force[e], self.n_contacts[e], self.tip_force[e] = 0.0, 0, 0.0
        self._cache.clear()

    def snapshot(self, e: int) -> Snapshot:
        """Copy `e`'s whole simulated state (physics, wrist target, last contact read-out)."""
        return Snapshot(self.state[e].copy(), self._mocap_pos[e].copy(), self._mocap_quat[e].copy(),
                        self._tips[e].copy(), float(self.force[e]), int(self.n_contacts[e]),
                        self.tip_force[e].copy(), bool(self.diverged[e]), self.warmstart[e].copy())

    def restore(self, snap: Snapshot, envs=None) -> None:
        """Put copies `envs` (default: all) in the state `snap` was taken in: a sampling planner
        rolls every copy out from one committed state."""
        envs = list(range(self.n)) if envs is None else list(envs)
        self.state[envs] = snap.state
        self._mocap_pos[envs], self._mocap_quat[envs] = snap.mocap_pos, snap.mocap_quat
        self._tips[envs] = snap.tips
        self.force[envs], self.n_contacts[envs] = snap.force, snap.n_contacts
        self.tip_force[envs] = snap.tip_force
        self.diverged[envs] = snap.diverged
        self.warmstart[envs] = snap.warmstart
        if self.stepper == "threads":           # that stepper steps the copies' MjData
            for e in envs:
                mujoco.mj_setState(self.model, self.datas[e], snap.state, self._spec)
                self.datas[e].qacc_warmstart[:] = snap.warmstart
        self._cache.clear()

    def _read_sites(self, e: int) -> None:
        self._tips[e, self._has_tip] = self.datas[e].site_xpos[self._tip_sites]

    # ------------------------------------------------------------------ stepping
    def wrist_path(self, mpos: np.ndarray, mquat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The mocap targets of every substep of the next frame, (n, substeps, 3) and (n,
        substeps, 4) wxyz, from each copy's last target to `mpos` (n, 3), `mquat` (n, 4) (see
        module): `"track"` interpolated and led by the weld's lag, `"interpolate"` interpolated,
        `"hold"` the new target throughout."""
        S = self.substeps
        if self.cfg.wrist_path == "hold":
            return (np.repeat(mpos[:, None], S, axis=1), np.repeat(mquat[:, None], S, axis=1))
        a = (np.arange(1, S + 1) / S)[None, :, None]
        p0, q0 = self._mocap_pos[:, None], self._mocap_quat[:, None]
        q1 = np.where((np.einsum("ni,ni->n", self._mocap_quat, mquat) < 0)[:, None], -mquat, mquat)[:, None]
        pos = p0 + a * (mpos[:, None] - p0)
        quat = q0 + a * (q1 - q0)
        quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
        if self.cfg.wrist_path == "interpolate" or self.weld_lag == 0.0:
            return pos, quat
        fps = 1.0 / (S * self.model.opt.timestep)
        lead = self.weld_lag * fps                               # the lag in frames
        pos = pos + lead * (mpos - self._mocap_pos)[:, None]
        # the frame's rotation in the world frame, q1 ⊗ q0⁻¹, scaled by the lead: (n, 4)
        rel = quat_mul(q1[:, 0], quat_conj(self._mocap_quat))
        rel *= np.where(rel[:, :1] < 0, -1.0, 1.0)                 # the short way round
        half = np.arctan2(np.linalg.norm(rel[:, 1:], axis=1), rel[:, 0])   # half the frame's angle
        axis = np.divide(rel[:, 1:], np.sin(half)[:, None], out=np.zeros_like(rel[:, 1:]),
                         where=np.abs(np.sin(half))[:, None] > 1e-12)
        ahead = np.concatenate([np.cos(lead * half)[:, None], np.sin(lead * half)[:, None] * axis], axis=1)
        return pos, quat_mul(ahead[:, None], quat)

    def _run(self, envs, ctrl, path_pos, path_quat) -> None:
        m = self.model
        bad = mujoco.mjtWarning.mjWARN_BADQACC
        for e in envs:
            if self.diverged[e]:
                continue
            d = self.datas[e]
            before = d.warning[bad].number
            self._step_frame(d, ctrl[e], path_pos[e], path_quat[e])
            self._contacts(e)
            mujoco.mj_getState(m, d, self.state[e], self._spec)
            self.warmstart[e] = d.qacc_warmstart
            self._read_sites(e)
            if (d.warning[bad].number != before or not np.isfinite(d.qpos).all()
                    or not np.isfinite(d.qvel).all() or np.abs(d.qvel).max() > self.cfg.max_speed):
                self.diverged[e] = True

    def _step_frame(self, d: mujoco.MjData, ctrl: np.ndarray, path_pos: np.ndarray,
                    path_quat: np.ndarray) -> None:
        """One copy's frame with `mj_step`: servo targets `ctrl` (nu,), the wrist's mocap target
        per substep `path_pos` (S, 3), `path_quat` (S, 4)."""
        d.ctrl[:] = ctrl
        for j in range(self.substeps):
            d.mocap_pos[0] = path_pos[j]
            d.mocap_quat[0] = path_quat[j]
            mujoco.mj_step(self.model, d)

    def _roll(self, init: np.ndarray, warmstart: np.ndarray, control: np.ndarray, nstep: int,
              sensors: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """`mujoco.rollout` of `nstep` steps from `init` (k, nstate) and the solver's warm start
        (k, nv) with `control` (k, nstep, ncontrol): (states after each step (k, nstep, nstate),
        the sensor data of each step's forward pass (k, nstep, nsensordata) or None), on the
        sim's thread pool."""
        m = self.model
        k = len(init)
        control = np.ascontiguousarray(control)
        state = np.empty((k, nstep, self._nstate))
        sens = np.empty((k, nstep, m.nsensordata)) if sensors else None
        prev = m.opt.disableflags
        flag = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        m.opt.disableflags = (prev & ~flag) if sensors else (prev | flag)
        start = time.perf_counter()
        try:
            self._rollout_pool.rollout([m] * k, self._thread_datas, np.ascontiguousarray(init), control,
                                       control_spec=self._cspec, skip_checks=True, nstep=nstep,
                                       initial_warmstart=np.ascontiguousarray(warmstart),
                                       state=state, sensordata=sens)
        finally:
            m.opt.disableflags = prev
            self.physics_s += time.perf_counter() - start
        return state, sens

    def _rollout(self, ctrl, path_pos, path_quat) -> None:
        m = self.model
        init, warm0 = self.state.copy(), self.warmstart.copy()
        S = self.substeps
        path = np.concatenate([np.repeat(ctrl[:, None], S, axis=1), path_pos, path_quat], axis=2)
        if self.record_controls is not None:
            self.record_controls.append(path)
        # the read-out sensors are computed in every substep's forward pass (0.1 ms a frame for
        # 16 copies, against 1 ms for a separate pass); the last substep's is the read-out
        sensing = self._sensors.ok
        state, sens = self._roll(init, warm0, path, S, sensors=sensing)
        nq, nv = m.nq, m.nv
        times = np.concatenate([init[:, :1], state[:, :, 0]], axis=1)
        with np.errstate(invalid="ignore"):
            bad = (~np.isfinite(state).all(axis=(1, 2)) | (np.diff(times, axis=1) <= 0).any(axis=1)
                   | ~(np.abs(state[:, :, 1 + nq:1 + nq + nv]).max(axis=(1, 2)) <= self.cfg.max_speed))
        self.diverged |= bad
        live = np.flatnonzero(~self.diverged)
        # the last substep's acceleration, what mj_step leaves as the next warm start (the
        # implicit integrator's velocity update differs from qacc by its damping term only)
        qvel = state[live, :, 1 + nq:1 + nq + nv]
        before = qvel[:, -2] if S > 1 else init[live, 1 + nq:1 + nq + nv]
        self.warmstart[live] = (qvel[:, -1] - before) / m.opt.timestep
        self.state[live] = state[live, -1]
        self._cache.clear()
        if len(live) == 0:
            return
        rest = self._read_sensors(live, sens[live, -1]) if sensing else live
        if len(rest):
            self._resimulate(rest, init, warm0, ctrl, path_pos, path_quat)

    def _resimulate(self, envs, init: np.ndarray, warm0: np.ndarray, ctrl: np.ndarray,
                    path_pos: np.ndarray, path_quat: np.ndarray) -> None:
        """The read-out of copies `envs` the sensors cannot answer for: their frame again with
        `mj_step` from the frame's start state `init` and warm start `warm0` through the same
        targets (`step`'s), the same steps `mujoco.rollout` took, after
        which `MjData` holds the last substep's contacts and sites. Costs the frame's physics again
        for each such copy, in the calling thread (`restepped` counts them): rare with the
        scene's sensors (an overflow of their contact slots), every frame without them."""
        self.restepped += len(envs)
        for e in envs:
            d = self.datas[e]
            mujoco.mj_setState(self.model, d, init[e], self._spec)
            d.qacc_warmstart[:] = warm0[e]
            self._step_frame(d, ctrl[e], path_pos[e], path_quat[e])
            self._contacts(e)
            self._read_sites(e)

    def _warp_frame(self, ctrl, path_pos, path_quat) -> None:
        nq, nv = self.model.nq, self.model.nv
        live = np.flatnonzero(~self.diverged)
        if len(live) == 0:
            return
        before, state = (x[live] for x in self._warp.run(self.state, ctrl, path_pos, path_quat))
        with np.errstate(invalid="ignore"):
            bad = (~np.isfinite(state).all(axis=1)
                   | ~(np.abs(state[:, 1 + nq:1 + nq + nv]).max(axis=1) <= self.cfg.max_speed))
        self.diverged[live[bad]] = True
        live, state, before = live[~bad], state[~bad], before[~bad]
        self.state[live] = state
        self._cache.clear()
        if len(live):       # the read-out of the frame's last step, as the CPU steppers read it
            self._settle(live, before, ctrl, path_pos[:, -1], path_quat[:, -1])

    def _read_sensors(self, envs: np.ndarray, sens: np.ndarray) -> np.ndarray:
        """Contact forces and fingertip sites of copies `envs` from their last substep's sensor
        data (k, nsensordata); the copies the sensors cannot answer for are returned."""
        S = self._sensors
        k = len(envs)
        adr, slots = S.hand
        hand = sens[:, adr:adr + 4 * slots].reshape(k, slots, 4)
        found = hand[:, 0, 0].astype(int)
        fn = np.abs(hand[:, :, 1])
        tips = np.zeros((k, 5))
        over = (found > slots) | ~np.isfinite(sens).all(axis=1)
        for f, a, sl in S.tips:
            tip = sens[:, a:a + 4 * sl].reshape(k, sl, 4)
            n_tip = tip[:, 0, 0].astype(int)
            over |= n_tip > sl
            for j in range(min(int(n_tip.max(initial=0)), sl)):
                tips[:, f] += np.abs(tip[:, j, 1])   # in contact order, as np.add.at
        for f, a in S.kp:
            self._tips[envs, f] = sens[:, a:a + 3]
        total = np.zeros(k)              # = fn[i, :found[i]].sum(): sequential below 8 terms
        for j in range(min(int(found.max(initial=0)), 7, slots)):
            total += fn[:, j]                # (unfilled slots are 0)
        for i in np.flatnonzero((found >= 8) & (found <= slots)):
            total[i] = fn[i, :found[i]].sum()
        self.force[envs] = total
        self.n_contacts[envs] = found
        self.tip_force[envs] = tips
        return envs[over]

    def _settle(self, envs, states: np.ndarray, ctrl, mpos, mquat) -> None:
        """Copies `envs`' `MjData` take `states` (k, nstate) and targets `ctrl`, `mpos`, `mquat`
        (n, …); contacts and sites from `mj_forward`."""
        m = self.model
        for e, st in zip(envs, states, strict=True):
            d = self.datas[e]
            mujoco.mj_setState(m, d, st, self._spec)
            d.qacc_warmstart[:] = self.warmstart[e]
            d.ctrl[:] = ctrl[e]
            d.mocap_pos[0] = mpos[e]
            d.mocap_quat[0] = mquat[e]
            mujoco.mj_forward(m, d)
            self._contacts(e)
            self._read_sites(e)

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
        """One trajectory frame for every copy: servo targets (n, nu), wrist targets: rotations
        (n, 3, 3) or unit wxyz quaternions (n, 4), and positions (n, 3)."""
        ctrl = np.asarray(ctrl, np.float64)
        wrist_rot = np.asarray(wrist_rot, np.float64)
        mquat = wrist_rot if wrist_rot.ndim == 2 and wrist_rot.shape[1] == 4 else quats_of(wrist_rot)
        mpos = np.asarray(wrist_transl, np.float64)
        path_pos, path_quat = self.wrist_path(mpos, mquat)
        if self.stepper == "rollout":
            self._rollout(ctrl, path_pos, path_quat)
        elif self.stepper == "warp":
            self._warp_frame(ctrl, path_pos, path_quat)
        elif self._pool is None:
            self._run(range(self.n), ctrl, path_pos, path_quat)
        else:
            list(self._pool.map(lambda ch: self._run(ch, ctrl, path_pos, path_quat), self._chunks))
        self._mocap_pos, self._mocap_quat = mpos.copy(), mquat.copy()
        self._cache.clear()

    # ------------------------------------------------------------------ reading
    def per_state(self, key, compute) -> tuple:
        """`compute()`'s tuple of arrays under the hashable `key`, computed once per state of
        the copies (forgotten on every step, reset and restore), read-only."""
        if key not in self._cache:
            out = compute()
            for x in out:
                x.flags.writeable = False
            self._cache[key] = out
        return self._cache[key]

    def _qpos(self, a: int, k: int) -> np.ndarray:
        return self.state[:, 1 + a:1 + a + k]

    def object_quat(self) -> np.ndarray:
        """(n, 4) wxyz: the object's unit orientation quaternion (identity where diverged or
        not finite)."""
        def compute():
            q = _safe_quat(self._qpos(self.index.object_qpos + 3, 4))
            q[self.diverged] = [1.0, 0.0, 0.0, 0.0]
            return (q,)
        return self.per_state("object_quat", compute)[0]

    def wrist_quat(self) -> np.ndarray:
        """(n, 4) wxyz: the hand base's unit orientation quaternion."""
        return self.per_state("wrist_quat", lambda: (_safe_quat(self._qpos(self.index.base_qpos + 3, 4)),))[0]

    def object_position(self) -> np.ndarray:
        """(n, 3): the object's position in the world (NaN where diverged)."""
        def compute():
            t = self._qpos(self.index.object_qpos, 3).copy()
            t[self.diverged] = np.nan
            return (t,)
        return self.per_state("object_position", compute)[0]

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3, 3), (n, 3): object → world of every copy (NaN where diverged)."""
        def compute():
            rot = _mats(self.object_quat())
            rot[self.diverged] = np.nan
            return rot, self.object_position()
        return self.per_state("object_pose", compute)

    def object_velocity(self) -> np.ndarray:
        """(n, 6) linear (world) and angular (body) velocity of the object."""
        a = 1 + self.model.nq + self.index.object_dof
        return self.per_state("object_velocity", lambda: (self.state[:, a:a + 6].copy(),))[0]

    def wrist_position(self) -> np.ndarray:
        """(n, 3): the hand base's position in the world."""
        return self.per_state("wrist_position", lambda: (self._qpos(self.index.base_qpos, 3).copy(),))[0]

    def wrist_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3, 3), (n, 3): hand base → world of every copy."""
        return self.per_state("wrist_pose", lambda: (_mats(self.wrist_quat()), self.wrist_position()))

    def joints(self) -> np.ndarray:
        """(n, nu) measured positions of the actuated joints, in actuator order."""
        return self.per_state("joints", lambda: (self.state[:, 1 + self._ctrl_qpos],))[0]

    def tips(self) -> np.ndarray:
        """(n, 5, 3) fingertip keypoint positions (NaN for a hand without that site)."""
        return self.per_state("tips", lambda: (self._tips.copy(),))[0]


def _safe_quat(q: np.ndarray) -> np.ndarray:
    q = np.where(np.isfinite(q), q, 0.0)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    bad = norm[..., 0] < 1e-9
    q[bad] = [1.0, 0.0, 0.0, 0.0]
    norm[bad] = 1.0
    return q / norm
