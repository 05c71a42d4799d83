"""Scripted task motions: approach, close, lift, move/rotate, place, release, retreat.

The object rests on the table (z = 0) until the hand has closed on it, moves rigidly with
the hand while held, and rests again from the moment it is placed. Hand poses use the
MANO convention: vertices = R (v − j0) + j0 + transl, with j0 the rest wrist.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation, Slerp

from .grasp import Grasp, curl_template

PHASES = ("approach", "close", "lift", "move", "place", "release")


@dataclass
class Motion:
    fps: float
    object_poses: np.ndarray     # (T, 4, 4) object → world
    hand_pose: np.ndarray        # (T, 15, 3)
    hand_rot: np.ndarray         # (T, 3, 3)
    hand_transl: np.ndarray      # (T, 3)
    held: np.ndarray             # (T,) bool: the hand holds the object (it may move)
    phases: dict[str, tuple[int, int]]  # name → [start, end) frames

    @property
    def n_frames(self) -> int:
        return len(self.object_poses)


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _split(n: int, rng: np.random.Generator) -> dict[str, tuple[int, int]]:
    weights = np.array([rng.uniform(0.22, 0.3), rng.uniform(0.08, 0.12), rng.uniform(0.12, 0.16),
                        rng.uniform(0.15, 0.22), rng.uniform(0.12, 0.16), rng.uniform(0.12, 0.16)])
    counts = np.maximum(4, np.floor(weights / weights.sum() * n)).astype(int)
    counts[0] += n - counts.sum()
    bounds = np.concatenate([[0], np.cumsum(counts)])
    return {name: (int(bounds[i]), int(bounds[i + 1])) for i, name in enumerate(PHASES)}


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R, t
    return out


def _object_keyframes(rest: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Rest, lifted, moved (and rotated), placed: four object → world poses."""
    lift = rng.uniform(0.08, 0.15)
    lifted = rest.copy()
    lifted[2, 3] += lift
    angle = rng.uniform(0.05, 0.12) * rng.choice([-1, 1])
    move = rng.uniform(0.06, 0.15) * np.array([np.cos(angle * 10), np.sin(angle * 10), 0.0])
    yaw = rng.uniform(-0.7, 0.7)
    tilt = Rotation.from_rotvec(rng.normal(scale=0.12, size=3) * np.array([1, 1, 0]))
    R_move = Rotation.from_rotvec([0, 0, yaw]) * tilt
    moved = _pose((R_move * Rotation.from_matrix(rest[:3, :3])).as_matrix(), lifted[:3, 3] + move)
    placed = _pose((Rotation.from_rotvec([0, 0, yaw]) * Rotation.from_matrix(rest[:3, :3])).as_matrix(),
                   np.array([moved[0, 3], moved[1, 3], rest[2, 3]]))
    return [rest, lifted, moved, placed]


def _interp_pose(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([a[:3, :3], b[:3, :3]])))
    out = np.tile(np.eye(4), (len(s), 1, 1))
    out[:, :3, :3] = slerp(s).as_matrix()
    out[:, :3, 3] = a[:3, 3] + (b[:3, 3] - a[:3, 3]) * s[:, None]
    return out


def hand_in_world(obj_pose: np.ndarray, rot: np.ndarray, transl: np.ndarray,
                  wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A hand pose given in an object's frame, expressed in the world."""
    R_o, t_o = obj_pose[..., :3, :3], obj_pose[..., :3, 3]
    R = R_o @ rot
    t = np.einsum("...ij,...j->...i", R_o, wrist + transl) + t_o - wrist
    return R, t


def script_motion(grasp: Grasp, wrist: np.ndarray, rest: np.ndarray, n_frames: int, fps: float,
                  rng: np.random.Generator, open_pose: np.ndarray | None = None) -> Motion:
    """Object and hand trajectories for one grasp-and-move sequence of `n_frames`.

    `open_pose`: the finger pose before closing and after release (default: v1's flat hand).
    """
    phases = _split(n_frames, rng)
    keys = _object_keyframes(rest, rng)
    T = n_frames
    obj = np.tile(rest, (T, 1, 1))
    for (a, b), (k0, k1) in zip([phases[p] for p in ("lift", "move", "place")],
                                [(0, 1), (1, 2), (2, 3)], strict=True):
        s = smoothstep((np.arange(a, b) - a + 1) / (b - a))
        obj[a:b] = _interp_pose(keys[k0], keys[k1], s)
    obj[phases["place"][1]:] = keys[3]
    held = np.zeros(T, bool)
    held[phases["close"][1] - 1:phases["release"][0]] = True  # from the frame the fingers close

    if open_pose is None:
        open_pose = curl_template(0.12).numpy().astype(np.float64)
    rot = np.empty((T, 3, 3))
    transl = np.empty((T, 3))
    pose, rel_rot, rel_t = hand_in_object_frame(grasp, phases, open_pose, T, rng)
    # the hand follows the object while held; before and after, the object rests
    for t in range(T):
        anchor = obj[t]
        rot[t], transl[t] = hand_in_world(anchor, rel_rot[t], rel_t[t], wrist)
    return Motion(fps, obj, pose, rot, transl, held, phases)


def hand_in_object_frame(grasp: Grasp, phases: dict[str, tuple[int, int]], open_pose: np.ndarray, T: int,
                         rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose (T, 15, 3), rotation (T, 3, 3), translation (T, 3)): the hand in the object's frame
    (v1's, also v3's): it approaches from 12–18 cm back along the grasp's approach direction and
    4–8 cm up with the fingers open, closes, holds the grasp, and, where the phases have a
    release, opens the fingers first and then retreats. Draws from `rng` the retreat, then the
    start rotation."""
    pose = np.empty((T, 15, 3))
    rel_rot = np.empty((T, 3, 3))
    rel_t = np.empty((T, 3))
    retreat = -grasp.approach * rng.uniform(0.12, 0.18) + np.array([0, 0, rng.uniform(0.04, 0.08)])
    start_rot = Rotation.from_rotvec(rng.normal(scale=0.25, size=3)) * Rotation.from_matrix(grasp.rot)
    a0, a1 = phases["approach"]
    s = smoothstep((np.arange(a0, a1) - a0) / max(1, a1 - a0 - 1))
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([start_rot, Rotation.from_matrix(grasp.rot)]))
    rel_rot[a0:a1] = slerp(s).as_matrix()
    rel_t[a0:a1] = grasp.transl + retreat * (1 - s)[:, None]
    pose[a0:a1] = open_pose
    c0, c1 = phases["close"]
    s_close = smoothstep((np.arange(c0, c1) - c0 + 1) / (c1 - c0))
    pose[c0:c1] = open_pose + (grasp.pose - open_pose) * s_close[:, None, None]
    rel_rot[c0:] = grasp.rot
    rel_t[c0:] = grasp.transl
    pose[c1:] = grasp.pose
    r0, r1 = phases["release"]
    if r1 > r0:
        s_rel = smoothstep((np.arange(r0, r1) - r0 + 1) / (r1 - r0))
        opening = np.clip(s_rel * 2, 0, 1)  # fingers open first, then the hand retreats
        leaving = smoothstep(np.clip(s_rel * 2 - 1, 0, 1))
        pose[r0:r1] = grasp.pose + (open_pose - grasp.pose) * opening[:, None, None]
        rel_t[r0:r1] = grasp.transl + retreat * leaving[:, None]
    return pose, rel_rot, rel_t


# --- synthhoi-v2 -------------------------------------------------------------------------------

FINGER_BASE = {"index": 0, "middle": 3, "little": 6, "ring": 9}  # MANO joint order, 3 joints each
FLEX_WEIGHTS = np.array([1.0, 0.8, 0.6])


@dataclass
class HoldPlan:
    """What a synthhoi-v2 hold does (ground truth), before it is scaled to stay sane."""

    kind: str                     # slip model: "axis" (translate along the object's z), "sphere", "rim"
    slip_m: float                 # total slip of the hand on the object
    slip_dir: np.ndarray          # (3,) object frame, unit (axis model)
    slip_axis: np.ndarray         # (3,) rotation axis (sphere / rim model, or palm normal for "axis")
    slip_rot: float               # rad, extra rotation about the palm normal ("axis") or the rolling angle
    centre: np.ndarray            # (3,) object-frame centre of the rolling rotation
    finger_noise: np.ndarray      # (L, 5) in [-1, 1], one signal per finger (thumb last)
    finger_amp: float
    regrasp_finger: str | None
    regrasp_window: tuple[int, int] | None   # [start, end) frames, absolute
    regrasp_lift: float


def _rigid_about(R: np.ndarray, centre: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = centre - R @ centre
    return out


def plan_hold(grasp: Grasp, kind: str, extents: tuple[np.ndarray, np.ndarray], phases: dict,
              hold, rng: np.random.Generator) -> HoldPlan:
    """Draw the slip, within-hold finger motion and (maybe) a regrasp of one hold."""
    h0, h1 = phases["close"][1], phases["release"][0]
    L = h1 - h0
    lo, hi = extents
    centre = (lo + hi) / 2
    slip_m = 1e-3 * rng.uniform(*hold.slip_mm)
    if kind == "sphere":
        model = "sphere"
        axis = np.array([*rng.normal(size=2), 0.0])
        radius = (hi - lo)[0] / 2
        slip_rot = slip_m / radius
        slip_dir = np.zeros(3)
    elif kind == "bowl":
        model = "rim"
        axis = np.array([0.0, 0.0, 1.0])
        radius = (hi - lo)[0] / 2
        slip_rot = slip_m / radius * rng.choice([-1.0, 1.0])
        slip_dir = np.zeros(3)
        centre = np.array([centre[0], centre[1], 0.0])
    else:  # box, cylinder, bottle, mug: the object slides down in the hand (hand moves up on it)
        model = "axis"
        axis = grasp.approach.copy()
        slip_rot = rng.uniform(-1.0, 1.0) * hold.slip_rot
        slip_dir = np.array([0.0, 0.0, 1.0])
    axis = axis / np.linalg.norm(axis)
    noise = gaussian_filter1d(rng.normal(size=(max(L, 1), 5)), max(1.0, L / 5), axis=0, mode="nearest")
    noise /= np.maximum(np.abs(noise).max(axis=0, keepdims=True), 1e-12)
    finger, window = None, None
    touching = [f for f in FINGER_BASE if grasp.pad_distance.get(f, 1.0) <= 0.003]
    lift_lo, lift_hi = hold.regrasp_frames
    if rng.random() < hold.regrasp_prob and touching and L >= lift_lo + 4:
        finger = touching[int(rng.integers(len(touching)))]
        n = int(rng.integers(lift_lo, min(lift_hi, L - 4) + 1))
        start = h0 + int(rng.integers(2, L - n - 2 + 1))
        window = (start, start + n)
    return HoldPlan(model, slip_m, slip_dir, axis, slip_rot, centre, noise, hold.finger_amp, finger, window,
                    hold.regrasp_lift)


def _hold_offsets(plan: HoldPlan, h0: int, h1: int, scale: float,
                  pivot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame (T_hold, 4, 4) rigid slip in the object frame and (T_hold, 15, 3) pose offsets.

    `pivot`: the wrist in the object frame, about which the "axis" model's small rotation turns.
    """
    L = h1 - h0
    x = (np.arange(L) + 1) / L
    s = smoothstep(x) * scale
    slip = np.tile(np.eye(4), (L, 1, 1))
    for k in range(L):
        if plan.kind == "axis":
            R = Rotation.from_rotvec(plan.slip_axis * plan.slip_rot * s[k]).as_matrix()
            about = _rigid_about(R, pivot)
            about[:3, 3] += plan.slip_dir * plan.slip_m * s[k]
            slip[k] = about
        else:
            R = Rotation.from_rotvec(plan.slip_axis * plan.slip_rot * s[k]).as_matrix()
            slip[k] = _rigid_about(R, plan.centre)
    envelope = np.sin(np.pi * (np.arange(L) + 0.5) / L)
    sig = plan.finger_noise[:L] * envelope[:, None] * plan.finger_amp * scale
    sig = np.where(sig > 0, 0.3 * sig, sig)  # closing (flexing) moves are kept small: they press in
    offset = np.zeros((L, 15, 3))
    for j, base in enumerate(FINGER_BASE.values()):
        offset[:, base:base + 3, 2] = sig[:, j:j + 1] * FLEX_WEIGHTS
    offset[:, 12:15, 0] = sig[:, 4:5] * FLEX_WEIGHTS
    if plan.regrasp_finger is not None:
        a, b = plan.regrasp_window
        n = b - a
        bump = np.sin(np.pi * (np.arange(n) + 1) / (n + 1)) ** 2
        base = FINGER_BASE[plan.regrasp_finger]
        offset[a - h0:b - h0, base:base + 3, 2] -= plan.regrasp_lift * bump[:, None] * FLEX_WEIGHTS
    return slip, offset


def script_motion_v2(grasp: Grasp, wrist: np.ndarray, rest: np.ndarray, n_frames: int, fps: float,
                     rng: np.random.Generator, kind: str, extents, hold,
                     depth_fn, script=script_motion, accept=None) -> tuple[Motion, dict]:
    """v1's scripted motion plus slip, finger motion and a possible regrasp within the hold.

    `script`: the rigid motion (v1's `script_motion`; synthhoi-v3 passes its own with the same
    arguments). `accept(motion, plan)`: an extra test a candidate must pass (v3: the grasp
    still holds in simulation); None accepts every candidate within the depth limits.

    `depth_fn(motion)` gives the exact per-frame depth (m) of the hand in the object and in the
    table, (T,) each. The open hand before closing and after release is a pre-shape between
    the grasp and v1's flat hand, as open as keeps it out of the table. Slip and finger motion
    are then scaled down (1 → 0) until no frame is deeper than `hold.max_penetration` (or than
    the rigid hold, where that is already deeper); if even 0 fails, the regrasp is dropped.
    """
    flat = curl_template(0.12).numpy().astype(np.float64)
    state = rng.bit_generator.state
    for openness in (1.0, 0.7, 0.5, 0.3, 0.15, 0.0):
        rng.bit_generator.state = state  # the same draws for every pre-shape
        open_pose = grasp.pose + (flat - grasp.pose) * openness
        base = script(grasp, wrist, rest, n_frames, fps, rng, open_pose=open_pose)
        obj0, table0 = depth_fn(base)
        if max(obj0.max(), table0.max()) <= hold.max_penetration:
            break
    phases = base.phases
    plan = plan_hold(grasp, kind, extents, phases, hold, rng)
    h0, h1 = phases["close"][1], phases["release"][0]
    # per frame: within max_penetration, or a little (0.1 mm, never past 1.95 mm) deeper than the
    # rigid hold where that is already deeper (a grasp may touch the 2 mm acceptance limit)
    lim_obj = np.maximum(np.maximum(hold.max_penetration, np.minimum(obj0 + 1e-4, 0.00195)), obj0)
    lim_table = np.maximum(np.maximum(hold.max_penetration, np.minimum(table0 + 1e-4, 0.00195)), table0)
    # the hand's pose relative to the object, as v1 scripted it
    R_o, t_o = base.object_poses[:, :3, :3], base.object_poses[:, :3, 3]
    rel_rot0 = np.einsum("tji,tjk->tik", R_o, base.hand_rot)
    rel_t0 = np.einsum("tji,tj->ti", R_o, base.hand_transl + wrist - t_o) - wrist
    chosen = None
    no_regrasp = HoldPlan(**{**plan.__dict__, "regrasp_finger": None, "regrasp_window": None})
    for trial in ((plan, no_regrasp) if plan.regrasp_finger is not None else (plan,)):
        for scale in (1.0, 0.7, 0.5, 0.35, 0.2, 0.1, 0.0):
            motion = _apply_hold(base, trial, scale, h0, h1, rel_rot0, rel_t0, wrist)
            obj, table = depth_fn(motion)
            if (obj <= lim_obj + 1e-6).all() and (table <= lim_table + 1e-6).all() and (
                    accept is None or accept(motion, trial)):
                chosen = (motion, trial, scale, float(obj.max()))
                break
        if chosen is not None:
            break
    if chosen is None:  # nothing fits: v1's rigid hold
        chosen = (base, no_regrasp, 0.0, float(obj0.max()))
    motion, used, scale, depth = chosen
    info = {"open_pose_openness": openness, "slip_model": used.kind, "slip_mm_planned": 1e3 * used.slip_m,
            "scale": scale, "slip_mm": 1e3 * used.slip_m * scale, "finger_amp_rad": used.finger_amp * scale,
            "regrasp": None if used.regrasp_finger is None else {
                "finger": used.regrasp_finger, "frames": list(used.regrasp_window),
                "lift_rad": used.regrasp_lift},
            "max_penetration_m": depth, "hold_frames": [h0, h1]}
    return motion, info


def _apply_hold(base: Motion, plan: HoldPlan, scale: float, h0: int, h1: int, rel_rot0: np.ndarray,
                rel_t0: np.ndarray, wrist: np.ndarray) -> Motion:
    T = base.n_frames
    slip, offset = _hold_offsets(plan, h0, h1, scale, wrist + rel_t0[h0])
    G = np.tile(np.eye(4), (T, 1, 1))
    G[h0:h1] = slip
    G[h1:] = slip[-1]  # the slip stays: the hand opens and retreats from where it slid to
    pose = base.hand_pose.copy()
    pose[h0:h1] += offset
    Rg, tg = G[:, :3, :3], G[:, :3, 3]
    rel_rot = Rg @ rel_rot0
    rel_t = np.einsum("tij,tj->ti", Rg, wrist + rel_t0) + tg - wrist
    rot, transl = hand_in_world(base.object_poses, rel_rot, rel_t, wrist)
    return Motion(base.fps, base.object_poses, pose, rot, transl, base.held, base.phases)


def script_no_contact(grasp: Grasp, wrist: np.ndarray, rest: np.ndarray, n_frames: int, fps: float,
                      rng: np.random.Generator, standoff_m: float) -> Motion:
    """The hand approaches to `standoff_m` behind the grasp, half-closes its fingers, hovers and
    retreats; the object stays at rest; nothing is held."""
    phases = _split(n_frames, rng)
    T = n_frames
    obj = np.tile(rest, (T, 1, 1))
    open_pose = curl_template(0.12).numpy().astype(np.float64)
    half = curl_template(0.3).numpy().astype(np.float64)
    retreat = -grasp.approach * rng.uniform(0.12, 0.18) + np.array([0, 0, rng.uniform(0.04, 0.08)])
    near = grasp.transl - grasp.approach * standoff_m
    start_rot = Rotation.from_rotvec(rng.normal(scale=0.25, size=3)) * Rotation.from_matrix(grasp.rot)
    hover = rng.normal(scale=0.004, size=3)
    pose = np.empty((T, 15, 3))
    rel_rot = np.empty((T, 3, 3))
    rel_t = np.empty((T, 3))
    a0, a1 = phases["approach"]
    s = smoothstep((np.arange(a0, a1) - a0) / max(1, a1 - a0 - 1))
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([start_rot, Rotation.from_matrix(grasp.rot)]))
    rel_rot[a0:a1] = slerp(s).as_matrix()
    rel_t[a0:a1] = near + retreat * (1 - s)[:, None]
    pose[a0:a1] = open_pose
    rel_rot[a1:] = grasp.rot
    c0, c1 = phases["close"]
    s_close = smoothstep((np.arange(c0, c1) - c0 + 1) / (c1 - c0))
    pose[c0:c1] = open_pose + (half - open_pose) * s_close[:, None, None]
    rel_t[c0:c1] = near
    l0, r0 = phases["lift"][0], phases["release"][0]
    s_h = np.sin(np.pi * (np.arange(l0, r0) - l0 + 0.5) / (r0 - l0))
    rel_t[l0:r0] = near + hover * s_h[:, None]
    pose[l0:r0] = half
    r0, r1 = phases["release"]
    s_rel = smoothstep((np.arange(r0, r1) - r0 + 1) / (r1 - r0))
    opening = np.clip(s_rel * 2, 0, 1)
    leaving = smoothstep(np.clip(s_rel * 2 - 1, 0, 1))
    pose[r0:r1] = half + (open_pose - half) * opening[:, None, None]
    rel_t[r0:r1] = near + retreat * leaving[:, None]
    rot, transl = hand_in_world(obj, rel_rot, rel_t, wrist)
    return Motion(fps, obj, pose, rot, transl, np.zeros(T, bool), phases)
