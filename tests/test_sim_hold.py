"""A held object in the execution scene (issue 20): the Inspire holds a 100 g box in a tripod
(thumb against index and middle) with the force grip of `sim/grip.py` while the wrist lifts it
20 cm in 1 s, through the real scene (`build_scene`, the sourced defaults of `SceneConfig`) and
the real stepper (`BatchSim`, open-loop `replay`). The grip holds; a grip far weaker than the
formula asks lets the box slip; a wrist target that jumps once per frame (`wrist_path="hold"`,
the stepping before this test) shakes it loose; the wrist follows a moving trajectory without
the weld's lag (`"track"`), which an interpolated target alone leaves (`"interpolate"`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.batch import BatchSim, Reference
from c2dex_flow.sim.grip import GripConfig, Holding, pad_contact, pad_spheres, squeeze_targets
from c2dex_flow.sim.replay import replay
from c2dex_flow.sim.scene import SceneConfig, build_scene

TRIPOD = np.array([1.277, 0.107, 0.563, 0.565, 0.0, 0.0])  # thumb yaw, pitch, index, middle, ring, little
FINGERS = ("thumb", "index", "middle")
MASS, FPS, T, LIFT_START = 0.1, 30.0, 75, 30                 # kg; the lift takes frames 30–60


@pytest.fixture(scope="module")
def hand():
    return load_robot_hand("inspire", dtype=torch.float64)


def _box_in_the_tripod(hand):
    """(box mesh, box frame → hand base (4, 4)): a box 20 mm thick and 45 mm wide whose end faces
    touch the thumb's and the index pad's nearest collision spheres (placed by their signed
    distances, which equal MuJoCo's: tests/test_sim_collision.py)."""
    q = torch.as_tensor(TRIPOD[None])
    with torch.no_grad():
        pads = hand.pads(q).positions[0].numpy()
        spheres = hand.collision_spheres(q)
    centres, radii = spheres.centres[0].numpy(), spheres.radii.numpy()
    p = {f: pads[hand.pad_names.index(f)] for f in FINGERS}
    tip = 0.5 * (p["index"] + p["middle"])
    u = (tip - p["thumb"]) / np.linalg.norm(tip - p["thumb"])        # thumb → fingers
    a = p["middle"] - p["index"]
    a = (a - (a @ u) * u) / np.linalg.norm(a - (a @ u) * u)          # across the two fingers
    frame = np.stack([u, a, np.cross(u, a)], axis=1)                 # box axes in the base frame
    groups = dict(zip(hand.fingers, pad_spheres(hand), strict=True))
    half, centre = 0.5 * np.linalg.norm(tip - p["thumb"]), 0.5 * (tip + p["thumb"])
    for _ in range(30):          # grow / shift the box until both sides touch (gap 0)
        box = trimesh.creation.box((2 * half, 0.045, 0.02))
        phi = ObjectModel.from_trimesh(box).sdf(torch.as_tensor((centres - centre) @ frame)).double().numpy()
        gap = phi - radii
        g_thumb, g_fingers = gap[groups["thumb"]].min(), min(gap[groups[f]].min() for f in FINGERS[1:])
        half += 0.5 * (g_thumb + g_fingers)
        centre = centre + u * 0.5 * (g_fingers - g_thumb)
    assert abs(g_thumb) < 1e-4 and abs(g_fingers) < 1e-4 and gap.min() > -1e-4
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = frame, centre
    return trimesh.creation.box((2 * half, 0.045, 0.02)), pose


def _lift(hand, margin: float = 1.5, ramp: int = 1, **scene) -> tuple[np.ndarray, np.ndarray]:
    """(the box's displacement relative to the hand base per frame (T,), m; its rise (T,), m)
    with the force grip of `margin` on the three pads and the wrist lifted 20 cm over frames
    30–60 (smoothstep: peak 1.2 m/s²)."""
    box, in_base = _box_in_the_tripod(hand)
    base = np.eye(4)
    base[:3, :3] = in_base[:3, :3].T                        # the box's axes = the world's
    base[:3, 3] = [0.0, 0.0, 0.3] - base[:3, :3] @ in_base[:3, 3]
    pose0 = base @ in_base
    cfg = SceneConfig(table=False, density=MASS / box.volume, **scene)
    model, index = build_scene(hand, [box], pose0, np.array([0.0, 0.0, -1.0]), cfg)
    s = np.clip((np.arange(T) - LIFT_START) / FPS, 0.0, 1.0)
    rise = 0.2 * s * s * (3 - 2 * s)
    wrist_rot, wrist_t = np.repeat(base[None, :3, :3], T, 0), np.repeat(base[None, :3, 3], T, 0)
    wrist_t[:, 2] += rise
    obj = np.repeat(pose0[None], T, 0)
    obj[:, 2, 3] += rise
    q = np.repeat(TRIPOD[None], T, 0)
    model_obj = ObjectModel.from_trimesh(box)
    def sdf(points):
        return model_obj.sdf(torch.as_tensor(points)).numpy()

    contact = pad_contact(hand, q, wrist_rot, wrist_t, sdf, obj)
    active = np.zeros((T, len(hand.fingers)), bool)
    active[:, [hand.fingers.index(f) for f in FINGERS]] = True
    accel = np.gradient(np.gradient(wrist_t, axis=0), axis=0) * FPS ** 2
    hold = Holding(mass=index.mass, accel=accel, friction=cfg.friction, kp=cfg.kp)
    grip = GripConfig(enabled=True, margin=margin, ramp_frames=ramp)
    targets = squeeze_targets(hand, q, contact, grip, active, hold)
    ctrl = targets[:, [hand.joint_names.index(n) for n in index.ctrl_joints]]
    ref = Reference(hand.expand(torch.as_tensor(q)).numpy(), list(hand.full_joint_names), ctrl,
                    wrist_rot, wrist_t, obj[:, :3, :3], obj[:, :3, 3], active, FPS)
    ex = replay(BatchSim(model, index, FPS, n=1, cfg=cfg), ref)
    rel = np.einsum("tji,tj->ti", ex.wrist_rot, ex.obj_transl - ex.wrist_transl)
    return np.linalg.norm(rel - rel[LIFT_START], axis=1), ex.obj_transl[:, 2] - ex.obj_transl[0, 2]


def test_the_scene_defaults_are_the_held_box_settings():
    assert dataclasses.asdict(SceneConfig())["wrist_path"] == "track"
    with pytest.raises(ValueError, match="wrist_path"):
        SceneConfig(wrist_path="jump")


def test_a_tripod_grip_holds_a_box_through_a_20_cm_lift(hand):
    """At 1.5× the friction-only force (the formula's own margin) and at the pipeline's grip
    (`GripConfig()`: margin 100, a 5-frame onset ramp)."""
    default = GripConfig()
    for margin, ramp in ((1.5, 1), (default.margin, default.ramp_frames)):
        drift, rise = _lift(hand, margin, ramp)
        assert drift[LIFT_START:LIFT_START + 31].max() < 0.002, margin    # within 2 mm while lifting
        assert rise[LIFT_START + 30] > 0.195, margin                       # it went up with the hand


def test_a_grip_far_weaker_than_the_formula_lets_the_box_slip(hand):
    drift, rise = _lift(hand, margin=0.2)
    assert rise[LIFT_START + 30] < 0.18                             # it slid out before or during


def test_a_wrist_that_jumps_once_per_frame_shakes_the_box_loose(hand):
    drift, rise = _lift(hand, wrist_path="hold")
    assert drift[LIFT_START:].max() > 0.01


def _wrist_error(hand, wrist_path: str) -> np.ndarray:
    """(T,) m: the simulated hand base's distance from a wrist trajectory that moves at 0.5 m/s
    (the object out of reach)."""
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    pose0 = np.eye(4)
    pose0[:3, 3] = [1.0, 1.0, 0.0]
    cfg = SceneConfig(table=False, wrist_path=wrist_path)
    model, index = build_scene(hand, [box], pose0, np.array([0.0, 0.0, -1.0]), cfg)
    n = 30
    wrist_t = np.zeros((n, 3))
    wrist_t[:, 0] = 0.5 * np.clip(np.arange(n) - 5, 0, None) / FPS            # still, then 0.5 m/s
    q = np.zeros((n, len(hand.joint_names)))
    ref = Reference(hand.expand(torch.as_tensor(q)).numpy(), list(hand.full_joint_names),
                    np.zeros((n, len(index.ctrl_joints))), np.tile(np.eye(3), (n, 1, 1)), wrist_t,
                    np.tile(np.eye(3), (n, 1, 1)), np.tile(pose0[:3, 3], (n, 1)), np.zeros((n, 5), bool), FPS)
    ex = replay(BatchSim(model, index, FPS, n=1, cfg=cfg), ref)
    return np.linalg.norm(ex.wrist_transl - wrist_t, axis=1)


def test_the_wrist_tracks_a_moving_trajectory_without_the_welds_lag(hand):
    from c2dex_flow.sim.batch import weld_lag

    box = trimesh.creation.box((0.05,) * 3)
    model, index = build_scene(hand, [box], np.eye(4), np.array([0.0, 0.0, -1.0]))
    assert weld_lag(model, index) == pytest.approx(0.02)      # 2 τ ζ² of mjcf_write's weld (0.01 s, 1)
    lagging = _wrist_error(hand, "interpolate")[15:]
    tracked = _wrist_error(hand, "track")[15:]
    assert lagging.min() > 0.006                              # ≈ 0.02 s × 0.5 m/s behind
    assert tracked.max() < 0.002
