"""`c2dex export --robot g1` (issue 25, docs/export.md): the arm's joints on
`/c2dex/g1/joint_states` of the bag the export writes, read back with rosbags (names, positions,
time stamps), in the CSV and NPZ forms too; a sequence the arm cannot execute is refused with
one line unless --force."""

from __future__ import annotations

import csv
from pathlib import Path

import export_data as data
import numpy as np
import yaml
from arm_scenes import arm_result
from conftest import ToyProject
from test_export import expected_stamps, read_bag, stub_project

STUBS = """
import sys
sys.path.insert(0, {tests!r})
import arm_scenes
import export_data


def hoi_solve(ctx):
    export_data.stub_hoi_solve(ctx)


def retarget_solve(ctx):
    export_data.stub_retarget_solve(ctx)


def replay(ctx):
    export_data.stub_replay(ctx)


def arm_ik(ctx):
    arm_scenes.stub_arm_ik(ctx)
"""


def arm_project(root: Path) -> ToyProject:
    """A cache of stub artifacts: s00's arm executable, s01's not (tests/arm_scenes.py)."""
    tasks = (("hoi_solve", []), ("retarget_solve", ["hoi_solve"]), ("replay", ["retarget_solve"]),
             ("arm_ik", ["retarget_solve"]))
    project = stub_project(root, STUBS, tasks, ("replay", "arm_ik"))
    project.c2dex("run", "--executor", "inline")
    return project


def test_the_bag_carries_the_arm_joints_and_a_non_executable_arm_is_refused(tmp_path):
    project = arm_project(tmp_path / "p")
    arm, result = arm_result(9, data.FPS)
    assert result.executable
    bag_dir = tmp_path / "p" / "s00_bag"
    done = project.c2dex("export", "-s", "s00", "--stage", "commanded", "--robot", "g1",
                         "--out", str(bag_dir), "--start-time", "1.5")
    assert done.stdout.strip() == str(bag_dir)
    bag = read_bag(bag_dir)
    arm_msgs = bag["/c2dex/g1/joint_states"]
    stamps = expected_stamps(9, data.FPS, 1_500_000_000)
    assert [t for t, _, _ in arm_msgs] == stamps                          # bag time = header stamp
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, _, m in arm_msgs] == stamps
    assert {msgtype for _, msgtype, _ in arm_msgs} == {"sensor_msgs/msg/JointState"}
    assert all(list(m.name) == arm.joint_names for _, _, m in arm_msgs)
    assert arm.joint_names[0] == "right_shoulder_pitch_joint" and len(arm.joint_names) == 7
    np.testing.assert_array_equal(np.stack([m.position for _, _, m in arm_msgs]), result.q)
    # the hand's topics are still there, frame for frame at the same times
    assert [t for t, _, _ in bag["/c2dex/joint_states"]] == stamps
    assert [t for t, _, _ in bag["/c2dex/wrist_pose"]] == stamps
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    meta = info["custom_data"]
    assert meta["c2dex.arm_robot"] == "g1" and meta["c2dex.arm_joints"] == ",".join(arm.joint_names)
    # CSV and NPZ carry the same angles
    table = tmp_path / "p" / "s00.csv"
    project.c2dex("export", "-s", "s00", "--stage", "commanded", "--robot", "g1", "--format", "csv",
                  "--out", str(table))
    with open(table) as fh:
        rows = list(csv.DictReader(fh))
    got = np.array([[float(r[f"arm.{n}"]) for n in arm.joint_names] for r in rows])
    np.testing.assert_array_equal(got, result.q)
    npz = tmp_path / "p" / "s00.npz"
    project.c2dex("export", "-s", "s00", "--stage", "retargeted", "--robot", "g1", "--format", "npz",
                  "--out", str(npz))
    with np.load(npz) as z:
        assert list(z["arm_joint_names"]) == arm.joint_names
        np.testing.assert_array_equal(z["arm_q"], result.q)
    # without --robot: no arm topic
    plain = tmp_path / "p" / "s00_plain"
    project.c2dex("export", "-s", "s00", "--stage", "commanded", "--out", str(plain))
    assert "/c2dex/g1/joint_states" not in read_bag(plain)

    # s01: the arm cannot reach it, refused in one line naming the file, nothing written
    refused_dir = tmp_path / "p" / "s01_bag"
    refused = project.c2dex("export", "-s", "s01", "--stage", "commanded", "--robot", "g1",
                            "--out", str(refused_dir), check=False)
    assert refused.returncode == 2 and not refused_dir.exists()
    assert len(refused.stderr.strip().splitlines()) == 1
    assert "not executable" in refused.stderr and "--force" in refused.stderr
    assert "arm_q.parquet" in refused.stderr
    forced = project.c2dex("export", "-s", "s01", "--stage", "commanded", "--robot", "g1", "--force",
                           "--out", str(refused_dir))
    assert forced.stdout.strip() == str(refused_dir)
    _, unreachable = arm_result(9, data.FPS, reachable=False)
    assert not unreachable.executable
    got = np.stack([m.position for _, _, m in read_bag(refused_dir)["/c2dex/g1/joint_states"]])
    np.testing.assert_array_equal(got, unreachable.q)
    # the refusal needs the arm: s01 exports without --robot
    project.c2dex("export", "-s", "s01", "--stage", "commanded", "--out", str(tmp_path / "p" / "s01_plain"))
