"""Whole-arm IK and placement on the G1: reach, limits, velocity flags, collisions, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

from c2dex_flow.robot.arm import ArmInputError, Table, load_g1_arm
from c2dex_flow.robot.arm.ik import ArmIKConfig, solve_trajectory
from c2dex_flow.robot.arm.placement import Placement, PlacementConfig, place_demonstration

FPS = 30.0


@pytest.fixture(scope="module")
def arm():
    return load_g1_arm("right")


def _collision_free(arm, qs):
    return [q for q in qs if not any(c.dist < 0 for c in arm.contacts(q) if arm.relevant(c))]


@pytest.mark.parametrize("side,waist", [("right", "locked"), ("left", "locked"), ("right", "free")])
def test_reaches_fk_targets_to_a_millimetre(side, waist):
    arm = load_g1_arm(side, waist=waist)
    rng = np.random.default_rng(11)
    qs = _collision_free(arm, rng.uniform(arm.lower, arm.upper, size=(40, arm.n)))[:8]
    assert len(qs) == 8
    for q in qs:
        result = solve_trajectory(arm, arm.fk(q)[None], FPS)
        assert result.pos_err[0] < 1e-3
        assert result.rot_err_deg[0] < 0.1
        assert result.reachable[0] and result.within_limits[0]


def test_out_of_reach_is_reported_without_diverging(arm):
    target = arm.fk(arm.rest)
    target[:3, 3] += (2.0, 0.0, 0.0)
    result = solve_trajectory(arm, np.stack([target, target]), FPS)
    assert not result.reachable.any() and not result.executable
    assert result.pos_err.min() > 1.0
    assert np.isfinite(result.q).all()
    assert (result.q >= arm.lower - 1e-12).all() and (result.q <= arm.upper + 1e-12).all()
    assert result.within_limits.all()


def _joint_path(arm, amplitude: float, hz: float, frames: int) -> np.ndarray:
    t = np.arange(frames) / FPS
    q = arm.rest + amplitude * np.sin(2 * np.pi * hz * t[:, None] + np.arange(arm.n))
    return np.clip(q, arm.lower, arm.upper)


def _path(arm, amplitude: float, hz: float, frames: int) -> np.ndarray:
    return arm.fk(_joint_path(arm, amplitude, hz, frames))


def test_a_slow_path_is_executable_and_smooth(arm):
    made = _joint_path(arm, 0.3, 0.3, 45)
    result = solve_trajectory(arm, arm.fk(made), FPS)
    assert result.executable, result.summary()
    # warm starts keep to one branch: steps and accelerations of the order of the made path's
    assert np.abs(np.diff(result.q, axis=0)).max() < 2 * np.abs(np.diff(made, axis=0)).max()
    assert np.abs(np.diff(result.q, 2, axis=0)).max() < 0.02
    assert not result.velocity_limited.any()
    assert result.pos_err.max() < 1e-3
    assert result.required_time_scale == 1.0
    json.dumps(result.summary())


def test_a_fast_path_is_flagged_and_never_exceeds_the_velocity_limits(arm):
    result = solve_trajectory(arm, _path(arm, 1.0, 8.0, 16), FPS)
    assert result.velocity_limited.any()
    assert not result.executable
    assert result.required_time_scale > 1.0
    speed = np.abs(np.diff(result.q, axis=0)) * FPS / arm.velocity
    assert speed.max() <= 1.0 + 1e-9
    # a frame reported fine is within the limits and tracked
    fine = np.flatnonzero(result.ok)
    assert (result.vel_margin[fine] >= -1e-9).all()
    assert (result.pos_err[fine] <= 0.01).all()
    held_back = result.velocity_limited & ~result.reachable
    assert held_back.any()  # the clamp shows as tracking error, not as a fine frame
    assert not result.ok[held_back].any()


def test_table_collisions_are_detected_and_avoided(arm):
    start = arm.fk(arm.rest)
    hand_z = start[2, 3]
    table = Table(top_z=hand_z + 0.02, front_x=0.0)  # the hand's base inside the table top
    targets = np.stack([start] * 3)
    blind = solve_trajectory(arm, targets, FPS, ArmIKConfig(avoid_collisions=False), table=table,
                             q_start=arm.rest)
    assert blind.collision.all() and not blind.executable
    assert (blind.min_distance < 0).all()
    # a reachable pose above the table: the push keeps the arm (its elbow) clear of it
    clear = Table(top_z=hand_z - 0.12, front_x=0.05)
    result = solve_trajectory(arm, targets, FPS, table=clear)
    assert not result.collision.any()
    assert result.reachable.all()


def _demo(frames: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """A top-down grasp in a demonstration frame (gravity −z): palm down, lower, lift."""
    obj = np.eye(4)
    obj[:3, 3] = (0.4, -0.1, 0.9)
    rot = np.column_stack([[0, 0, -1], [1, 0, 0], [0, -1, 0]]).astype(float)
    s = np.linspace(0, 1, frames)
    height = np.where(s < 0.5, 0.20 - 0.22 * s, 0.09 + 0.3 * (s - 0.5))
    wrist = np.tile(np.eye(4), (frames, 1, 1))
    wrist[:, :3, :3] = rot
    wrist[:, :3, 3] = obj[:3, 3] + np.stack([np.zeros(frames), np.full(frames, -0.06), height], axis=1)
    return wrist, obj


def test_placement_is_deterministic_and_inside_the_ranges(arm):
    wrist, obj = _demo()
    cfg = PlacementConfig(table_height=(0.72, 0.78), yaw=(-1.0, 2.5), object_x=(0.25, 0.45),
                          object_y=(-0.3, 0.1), object_above_table=0.03, grid=(6, 2, 3, 2),
                          frames=8, refine_rounds=4)
    first = place_demonstration(arm, wrist, obj, cfg)
    second = place_demonstration(arm, wrist, obj, cfg)
    assert first.to_dict() == second.to_dict()
    assert cfg.yaw[0] <= first.yaw <= cfg.yaw[1]
    assert cfg.table_height[0] <= first.table_height <= cfg.table_height[1]
    placed = first.apply(obj)
    assert np.allclose(placed[:3, 3], first.object_position)
    x, y, z = first.object_position
    assert cfg.object_x[0] <= x <= cfg.object_x[1] and cfg.object_y[0] <= y <= cfg.object_y[1]
    assert z == pytest.approx(first.table_height - arm.base_height + 0.03)
    assert first.table.top_z == pytest.approx(first.table_height - arm.base_height)
    assert np.allclose(placed[:3, :3] @ np.linalg.inv(obj[:3, :3])[:, 2], [0, 0, 1])  # yaw only
    assert first.reachable_fraction == 1.0
    assert Placement.from_dict(json.loads(json.dumps(first.to_dict()))) == first
    result = solve_trajectory(arm, first.apply(wrist), FPS, table=first.table)
    assert result.executable, result.summary()


def test_bad_input_names_the_problem(arm):
    good = arm.fk(arm.rest)[None]
    cases = [
        (lambda: solve_trajectory(arm, np.zeros((5, 3, 4)), FPS), r"targets: expected shape \(T, 4, 4\)"),
        (lambda: solve_trajectory(arm, np.full((2, 4, 4), np.nan), FPS), "targets: contains NaN"),
        (lambda: solve_trajectory(arm, 2 * good, FPS), "targets: not a rigid transform"),
        (lambda: solve_trajectory(arm, good, 0.0), "fps: expected a finite number > 0"),
        (lambda: solve_trajectory(arm, good, FPS, q_start=np.zeros(3)), r"q_start: expected shape \(7,\)"),
        (lambda: place_demonstration(arm, good, np.eye(3)), r"object_pose: expected shape \(4, 4\)"),
        (lambda: place_demonstration(arm, np.full((3, 4, 4), np.nan), np.eye(4)), "wrist: contains NaN"),
        (lambda: place_demonstration(arm, good, np.eye(4), PlacementConfig(table_height=(0.9, 0.7))),
         "PlacementConfig.table_height"),
    ]
    for call, message in cases:
        with pytest.raises(ArmInputError, match=message) as err:
            call()
        assert "\n" not in str(err.value)
