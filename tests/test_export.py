"""Issue 13: executed / retargeted trajectories as ROS 2 bags (sqlite3, mcap), CSV and NPZ.

Every bag is read back with `rosbags` and compared with the trajectory (counts, time stamps in
ns, frame ids, joint names and positions, poses); the Inspire hardware mapping round-trips;
refused exports (empty, failed, missing, existing, a writer dying half-way) leave no file."""

from __future__ import annotations

import csv
import json
import math
import shutil
import textwrap
from collections import defaultdict
from pathlib import Path

import export_data as data
import numpy as np
import pytest
import torch
import yaml
from conftest import ROOT, ToyProject

from c2dex_flow.export import (
    G1_RIGHT_MOUNT,
    ExportError,
    ExportOptions,
    export_trajectory,
    from_commanded,
    from_executed,
    from_retargeted,
)
from c2dex_flow.export.rosbag2 import typestore
from c2dex_flow.io.poses import quat_xyzw_to_matrix
from c2dex_flow.robot import inspire_hw, load_robot_hand
from c2dex_flow.robot.transforms import invert

MIMIC = {  # hands.md §1.3: coupled joint = multiplier · source + offset (dex-urdf numbers)
    **{f"{f}_intermediate_joint": (f"{f}_proximal_joint", 1.06399, -0.04545)
       for f in ("index", "middle", "ring", "pinky")},
    "thumb_intermediate_joint": ("thumb_proximal_pitch_joint", 1.334, 0.0),
    "thumb_distal_joint": ("thumb_proximal_pitch_joint", 0.667, 0.0),
}


def hand64(side: str = "right"):
    return load_robot_hand("inspire", side=side, dtype=torch.float64)


def read_bag(path: Path) -> dict[str, list]:
    """topic → [(bag time, msgtype, message)] via rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = defaultdict(list)
    with AnyReader([path], default_typestore=typestore()) as reader:
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, conn.msgtype, reader.deserialize(raw, conn.msgtype)))
    return out


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def expected_stamps(T: int, fps: float, start: int = 0) -> list[int]:
    return [start + round(k * 1e9 / fps) for k in range(T)]


def check_pose_topic(msgs, rot, transl, frame: str, stamps: list[int]) -> None:
    assert len(msgs) == len(rot)
    for k, (t, msgtype, m) in enumerate(msgs):
        assert msgtype == "geometry_msgs/msg/PoseStamped"
        assert t == stamps[k] and stamp_ns(m) == stamps[k] and m.header.frame_id == frame
        p, o = m.pose.position, m.pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], transl[k], atol=1e-12)
        np.testing.assert_allclose(quat_xyzw_to_matrix(np.array([o.x, o.y, o.z, o.w])), rot[k], atol=1e-12)
        assert o.w >= 0


def no_leftovers(folder: Path, target: Path) -> None:
    assert not target.exists()
    assert not [p for p in folder.iterdir() if ".c2dex-tmp" in p.name]


# ---- the hardware mapping (hands.md §1.8) ----------------------------------------------------
def test_hardware_mapping_round_trips_within_1e6():
    rng = np.random.default_rng(1)
    lo, hi = inspire_hw.RANGES[:, 0], inspire_hw.RANGES[:, 1]
    q = lo + rng.uniform(0, 1, (200, 6)) * (hi - lo)
    cmd, clipped = inspire_hw.to_commands(q)
    assert clipped == 0 and cmd.min() >= 0 and cmd.max() <= 1
    np.testing.assert_allclose(inspire_hw.from_commands(cmd), q, atol=1e-6)
    c = rng.uniform(0, 1, (50, 6))
    np.testing.assert_allclose(inspire_hw.to_commands(inspire_hw.from_commands(c))[0], c, atol=1e-6)


def test_hardware_mapping_numbers_order_and_clipping():
    assert inspire_hw.MOTORS == ("pinky", "ring", "middle", "index", "thumb_bend", "thumb_rotation")
    assert inspire_hw.HW_JOINTS[4:] == ("thumb_proximal_pitch_joint", "thumb_proximal_yaw_joint")
    cmd, _ = inspire_hw.to_commands(np.array([[0.0, 0.85, 1.7, 0.0, 0.25, -0.1], [1.7, 0, 0, 0, 0.5, 1.3]]))
    np.testing.assert_allclose(cmd, [[1, 0.5, 0, 1, 0.5, 1], [0, 1, 1, 1, 0, 0]], atol=1e-12)
    cmd, clipped = inspire_hw.to_commands(np.array([[-0.1, 2.0, 0, 0, 0.6, 1.308]]))
    assert clipped == 4 and cmd[0].tolist()[:2] == [1.0, 0.0] and cmd[0, 4] == 0.0 and cmd[0, 5] == 0.0
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        inspire_hw.from_commands(np.array([0, 0, 0, 0, 0, 1.5]))
    assert inspire_hw.motor_names("left")[0] == "L_pinky"
    assert inspire_hw.motor_ids("left") == list(range(6, 12))


def test_hardware_topic_only_for_the_inspire(tmp_path):
    shadow = data.retargeted(T=3, hand_name="shadow")
    traj = from_retargeted(shadow)
    with pytest.raises(ExportError, match="only for the Inspire"):
        export_trajectory(traj, tmp_path / "bag", ExportOptions(hardware="on"))
    no_leftovers(tmp_path, tmp_path / "bag")
    export_trajectory(traj, tmp_path / "bag", ExportOptions())     # auto: JointState only
    bag = read_bag(tmp_path / "bag")
    assert set(bag) == {"/c2dex/joint_states", "/c2dex/wrist_pose"}
    assert bag["/c2dex/joint_states"][0][2].name == shadow.full_joint_names


# ---- bags ------------------------------------------------------------------------------------
@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_executed_bag_reads_back(tmp_path, storage):
    rt = data.retargeted()
    ex = data.executed(rt)
    traj = from_executed(ex, hand64(), rt.fps, "cache/rl_refine/x/executed.parquet")
    with pytest.raises(ExportError, match="ROS 1 bag file"):
        export_trajectory(traj, tmp_path / "run.bag", ExportOptions(storage=storage))
    out = export_trajectory(traj, tmp_path / "run", ExportOptions(storage=storage), {"seq": "s00"})
    assert out == tmp_path / "run" and sorted(p.name for p in out.iterdir()) == \
        sorted(["metadata.yaml", f"run.{'db3' if storage == 'sqlite3' else 'mcap'}"])
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == storage
    assert meta["custom_data"]["c2dex.stage"] == "executed" and meta["custom_data"]["c2dex.seq"] == "s00"
    T, stamps = ex.n_frames, expected_stamps(ex.n_frames, data.FPS)
    bag = read_bag(out)
    assert set(bag) == {"/c2dex/joint_states", "/c2dex/inspire/cmd", "/c2dex/wrist_pose",
                        "/c2dex/object_pose"}
    hand = hand64()
    measured = {n: ex.q[:, i] for i, n in enumerate(ex.joint_names)}
    for k, (t, msgtype, m) in enumerate(bag["/c2dex/joint_states"]):
        assert msgtype == "sensor_msgs/msg/JointState" and t == stamps[k] and stamp_ns(m) == stamps[k]
        assert list(m.name) == hand.full_joint_names and len(m.velocity) == 0 and len(m.effort) == 0
        pos = dict(zip(m.name, m.position, strict=True))
        for name, value in pos.items():   # actuated: measured; coupled: the mimic rule of hands.md
            src, mult, off = MIMIC.get(name, (name, 1.0, 0.0))
            assert value == pytest.approx(mult * measured[src][k] + off, abs=1e-12), name
    assert len(bag["/c2dex/joint_states"]) == T
    cmds = bag["/c2dex/inspire/cmd"]
    assert len(cmds) == T
    for k, (t, _, m) in enumerate(cmds):
        assert t == stamps[k] and list(m.name) == inspire_hw.motor_names("right")
        angles = inspire_hw.from_commands(np.asarray(m.position))
        want = np.array([measured[n][k] for n in inspire_hw.HW_JOINTS])
        lo, hi = inspire_hw.RANGES[:, 0], inspire_hw.RANGES[:, 1]
        inside = (want >= lo) & (want <= hi)
        np.testing.assert_allclose(angles[inside], want[inside], atol=1e-6)
    check_pose_topic(bag["/c2dex/wrist_pose"], ex.wrist_rot, ex.wrist_transl, "world", stamps)
    check_pose_topic(bag["/c2dex/object_pose"], ex.obj_rot, ex.obj_transl, "world", stamps)


def test_retargeted_bag_mount_start_time_names(tmp_path):
    rt, obj = data.retargeted(T=6, seed=3), data.object_poses(T=6, seed=3)
    traj = from_retargeted(rt, obj, "robot.parquet")
    opts = ExportOptions(storage="mcap", mount="g1", start_ns=1_700_000_000_500_000_000, world_frame="camera",
                         namespace="/g1", joint_prefix="R_")
    export_trajectory(traj, tmp_path / "bag", opts)
    bag = read_bag(tmp_path / "bag")
    stamps = expected_stamps(6, data.FPS, 1_700_000_000_500_000_000)
    js = bag["/g1/joint_states"]
    assert [t for t, _, _ in js] == stamps
    assert list(js[0][2].name) == [f"R_{n}" for n in rt.full_joint_names]
    np.testing.assert_array_equal(np.stack([m.position for _, _, m in js]), rt.q_full)
    inv = invert(G1_RIGHT_MOUNT)
    check_pose_topic(bag["/g1/wrist_pose"], rt.wrist_rot @ inv[:3, :3],
                     np.einsum("tij,j->ti", rt.wrist_rot, inv[:3, 3]) + rt.wrist_transl, "camera", stamps)
    check_pose_topic(bag["/g1/object_pose"], obj[:, :3, :3], obj[:, :3, 3], "camera", stamps)
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["c2dex.wrist_frame"] == "right_wrist_yaw_link"


def test_g1_mount_matches_the_documented_geometry(tmp_path):
    # hands.md §1.2: on the G1 the fingers point along the wrist link's +x, the palm normal along
    # its +y; the hand base link sits 0.0415 m out along x. Inspire `base`: z = fingers, x = palm.
    R = G1_RIGHT_MOUNT[:3, :3]
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(G1_RIGHT_MOUNT[:3, 3], [0.0415, 0, 0], atol=1e-12)
    traj = from_retargeted(data.retargeted(T=2, side="left"))
    with pytest.raises(ExportError, match="only the right G1 wrist"):
        export_trajectory(traj, tmp_path / "x.csv", ExportOptions(format="csv", mount="g1"))
    no_leftovers(tmp_path, tmp_path / "x.csv")
    # a custom mount: six numbers, URDF xyz rpy
    from c2dex_flow.export import mount_transform

    m = mount_transform((0.1, 0, 0, 0, 0, math.pi / 2), "left", "inspire_left")
    np.testing.assert_allclose(m[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    with pytest.raises(ExportError, match="must be finite"):
        mount_transform((float("nan"), 0, 0, 0, 0, 0), "left", "inspire_left")


def test_start_time_refuses_what_an_int64_stamp_cannot_hold():
    from c2dex_flow.cli import _start_ns
    from c2dex_flow.flow.errors import PipelineError

    assert _start_ns("1700000000.5") == 1_700_000_000_500_000_000
    for bad in ("nan", "inf", "-1", "1e400", "0.0000000001", "soon"):
        with pytest.raises(PipelineError, match="--start-time"):
            _start_ns(bad)
    with pytest.raises(ExportError, match="start time"):
        ExportOptions(start_ns=2**63).check()


# ---- CSV and NPZ -----------------------------------------------------------------------------
def test_csv_and_npz_hold_the_same_values(tmp_path):
    rt = data.retargeted(T=5, seed=4, side="left")
    traj = from_retargeted(rt, data.object_poses(T=5))
    export_trajectory(traj, tmp_path / "t.csv", ExportOptions(format="csv", start_ns=7))
    export_trajectory(traj, tmp_path / "t.npz", ExportOptions(format="npz", start_ns=7))
    with open(tmp_path / "t.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 5
    stamps = expected_stamps(5, data.FPS, 7)
    cmd, _ = inspire_hw.to_commands(inspire_hw.hardware_angles(rt.full_joint_names, rt.q_full))
    quat = traj.wrist_rot
    for k, row in enumerate(rows):
        assert int(row["frame"]) == k and int(row["stamp_ns"]) == stamps[k]
        assert float(row["t_s"]) == pytest.approx((stamps[k] - 7) / 1e9, abs=1e-15)
        assert [float(row[n]) for n in rt.full_joint_names] == rt.q_full[k].tolist()
        assert [float(row[f"cmd.L_{m}"]) for m in inspire_hw.MOTORS] == cmd[k].tolist()
        w = [float(row[f"wrist.{c}"]) for c in ("x", "y", "z", "qx", "qy", "qz", "qw")]
        assert w[:3] == rt.wrist_transl[k].tolist()
        np.testing.assert_allclose(quat_xyzw_to_matrix(np.array(w[3:])), quat[k], atol=1e-12)
        o = [float(row[f"object.{c}"]) for c in ("x", "y", "z", "qx", "qy", "qz", "qw")]
        obj = data.object_poses(T=5)[k]
        assert o[:3] == obj[:3, 3].tolist()                     # the object's columns, by value
        np.testing.assert_allclose(quat_xyzw_to_matrix(np.array(o[3:])), obj[:3, :3], atol=1e-12)
    z = np.load(tmp_path / "t.npz")
    assert z["stamp_ns"].tolist() == stamps and z["joint_names"].tolist() == rt.full_joint_names
    np.testing.assert_array_equal(z["q"], rt.q_full)
    np.testing.assert_array_equal(z["cmd"], cmd)
    assert z["cmd_names"].tolist() == inspire_hw.motor_names("left")
    np.testing.assert_array_equal(z["wrist_pos"], rt.wrist_transl)
    np.testing.assert_allclose(quat_xyzw_to_matrix(z["object_quat_xyzw"]), data.object_poses(T=5)[:, :3, :3],
                               atol=1e-12)
    meta = json.loads(str(z["meta"]))
    assert meta["side"] == "left" and meta["stage"] == "retargeted" and float(meta["fps"]) == data.FPS


# ---- refusals leave nothing ------------------------------------------------------------------
def test_empty_failed_or_mismatched_trajectories_write_nothing(tmp_path):
    rt = data.retargeted()
    target = tmp_path / "out_bag"
    cases = {
        "no frames": lambda: from_executed(data.executed(data.retargeted(T=0)), hand64(), data.FPS,
                                           "ex.parquet"),
        "'unstable' \\(NaN from frame 4": lambda: from_executed(
            data.executed(rt, status="unstable", nan_from=4), hand64(), data.FPS, "ex.parquet"),
        "NaN or inf from frame 2": lambda: from_retargeted(_with_nan(rt, 2), None, "robot.parquet"),
    }
    for pattern, build in cases.items():
        with pytest.raises(ExportError, match=pattern) as info:
            export_trajectory(build(), target)
        assert "\n" not in str(info.value)
        no_leftovers(tmp_path, target)
    with pytest.raises(ExportError, match="cannot be exported as --side left"):
        export_trajectory(from_retargeted(rt), target, ExportOptions(side="left"))
    no_leftovers(tmp_path, target)


def _with_nan(rt, k: int):
    bad = data.retargeted()
    bad.q_full = rt.q_full.copy()
    bad.q_full[k:, 0] = np.nan
    return bad


def test_commanded_trajectories_are_checked_like_the_others(tmp_path):
    rt = data.retargeted(seed=2)
    sent = data.commands(rt, 2)
    traj = from_commanded(sent, hand64(), data.FPS, "commands.parquet")
    assert traj.stage == "commanded" and traj.actuated == list(hand64().joint_names)
    sent.ctrl, sent.gripping = sent.ctrl[:0], sent.gripping[:0]
    with pytest.raises(ExportError, match="commands.parquet: the commanded trajectory has no frames"):
        from_commanded(sent, hand64(), data.FPS, "commands.parquet")
    short = data.commands(rt, 2, order=list(rt.actuated)[:-1])
    with pytest.raises(ExportError, match="lack"):
        from_commanded(short, hand64(), data.FPS, "commands.parquet")
    bad = data.commands(rt, 2)
    bad.wrist_transl[4] = np.nan
    with pytest.raises(ExportError, match="NaN or inf from frame 4"):
        from_commanded(bad, hand64(), data.FPS, "commands.parquet")


def test_existing_output_and_a_writer_dying_half_way(tmp_path, monkeypatch):
    from rosbags.rosbag2 import Writer

    traj = from_retargeted(data.retargeted())
    target = tmp_path / "bag"
    export_trajectory(traj, target)
    before = sorted(p.name for p in target.iterdir())
    with pytest.raises(ExportError, match="exists already"):
        export_trajectory(traj, target)
    real, calls = Writer.write, []

    def dying(self, conn, t, raw):
        calls.append(t)
        if len(calls) == 7:
            raise OSError("disk full")
        return real(self, conn, t, raw)

    monkeypatch.setattr(Writer, "write", dying)
    with pytest.raises(ExportError, match="disk full"):
        export_trajectory(traj, target, ExportOptions(force=True))       # the old bag survives intact
    assert sorted(p.name for p in target.iterdir()) == before
    assert len(read_bag(target)["/c2dex/wrist_pose"]) == 9
    calls.clear()
    with pytest.raises(ExportError, match="disk full"):
        export_trajectory(traj, tmp_path / "new_bag", ExportOptions(storage="mcap"))
    no_leftovers(tmp_path, tmp_path / "new_bag")
    monkeypatch.undo()
    export_trajectory(from_retargeted(data.retargeted(T=4)), target, ExportOptions(force=True))
    assert len(read_bag(target)["/c2dex/joint_states"]) == 4


# ---- the CLI on a real cache -----------------------------------------------------------------
STUB_TASKS = """
import sys
sys.path.insert(0, {tests!r})
import export_data


def hoi_solve(ctx):
    export_data.stub_hoi_solve(ctx)


def retarget_solve(ctx):
    export_data.stub_retarget_solve(ctx)


def rl_refine(ctx):
    export_data.stub_rl_refine(ctx)


def replay(ctx):
    export_data.stub_replay(ctx)
"""


SIM_TASKS = (("hoi_solve", []), ("retarget_solve", ["hoi_solve"]), ("replay", ["retarget_solve"]),
             ("rl_refine", ["retarget_solve"]))


def stub_project(root: Path, stubs: str = STUB_TASKS, tasks=SIM_TASKS,
                 targets: tuple[str, ...] = ("rl_refine", "replay")) -> ToyProject:
    """A toy project of two sequences whose `tasks` ((name, upstream), …) are the functions of
    the `stubs` source (tasks/stub.py); `targets` make its default target `all`."""
    (root / "tasks").mkdir(parents=True)
    (root / "tasks" / "stub.py").write_text(textwrap.dedent(stubs.format(tests=str(ROOT / "tests"))))
    (root / "datasets").mkdir()
    shutil.copy(ROOT / "examples/toy/datasets/toy.py", root / "datasets" / "toy.py")
    (root / "data").mkdir()
    for i in range(2):
        (root / "data" / f"s{i:02d}.txt").write_text(f"{i}\n")
    pipeline = {"paths": {"tasks": "tasks", "datasets": "datasets", "cache": "cache", "results": "results"},
                "datasets": {"toy": {"adapter": "toy", "root": "data"}},
                "params": {"x": 1},
                "tasks": {name: {"fn": f"tasks/stub.py:{name}", "inputs": ["source", *up]}
                          for name, up in tasks},
                "defaults": {"targets": ["all"]}, "targets": {"all": list(targets)}}
    (root / "pipeline.yaml").write_text(yaml.safe_dump(pipeline, sort_keys=False))
    return ToyProject(root)


def test_cli_export_resolves_the_cache(tmp_path):
    project = stub_project(tmp_path / "p")
    out = tmp_path / "p" / "s00_bag"
    missing = project.c2dex("export", "--seq", "s00", "--out", str(out), check=False)
    assert missing.returncode == 2 and not out.exists()
    assert "`c2dex run rl_refine --dataset toy --seq s00 --variant base`" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1
    project.c2dex("run", "--executor", "inline")
    done = project.c2dex("export", "--seq", "s00", "--out", str(out))
    assert done.stdout.strip() == str(out)
    bag = read_bag(out)
    rt = data.retargeted(seed=0)
    ex = data.executed(rt, 0)
    check_pose_topic(bag["/c2dex/object_pose"], ex.obj_rot, ex.obj_transl, "world",
                     expected_stamps(9, data.FPS))
    ret = tmp_path / "p" / "s00_retargeted.mcap"
    project.c2dex("export", "-s", "s00", "--stage", "retargeted", "--storage", "mcap", "--out", str(ret),
                  "--mount", "g1", "--start-time", "2.5")
    bag = read_bag(ret)
    assert [t for t, _, _ in bag["/c2dex/joint_states"]] == expected_stamps(9, data.FPS, 2_500_000_000)
    np.testing.assert_array_equal(np.stack([m.position for _, _, m in bag["/c2dex/joint_states"]]), rt.q_full)
    obj = data.object_poses(seed=0)
    check_pose_topic(bag["/c2dex/object_pose"], obj[:, :3, :3], obj[:, :3, 3], "world",
                     expected_stamps(9, data.FPS, 2_500_000_000))
    cmd = tmp_path / "p" / "s00_commanded.csv"
    project.c2dex("export", "-s", "s00", "--stage", "commanded", "--format", "csv", "--out", str(cmd))
    with open(cmd) as fh:
        rows = list(csv.DictReader(fh))
    sent = data.commands(rt, 0)
    hand = hand64()
    q_act = sent.ctrl[:, [sent.joint_names.index(n) for n in hand.joint_names]]
    with torch.no_grad():
        full = hand.expand(torch.as_tensor(q_act)).numpy()
    got = np.array([[float(r[n]) for n in hand.full_joint_names] for r in rows])
    np.testing.assert_allclose(got, full, atol=1e-12)          # the pressed targets, mimics filled in
    assert np.abs(got - rt.q_full)[3:].max() > 0.04 and np.abs(got - rt.q_full)[:3].max() < 1e-12
    w = [float(rows[5][f"wrist.{c}"]) for c in ("x", "y", "z")]
    assert w == sent.wrist_transl[5].tolist()                   # the wrist targets, not the solved poses
    failed = project.c2dex("export", "-s", "s01", "--format", "csv", "--out", str(tmp_path / "p" / "s01.csv"),
                           check=False)
    assert failed.returncode == 2 and "'unstable'" in failed.stderr and "executed.parquet" in failed.stderr
    assert len(failed.stderr.strip().splitlines()) == 1 and not (tmp_path / "p" / "s01.csv").exists()
    again = project.c2dex("export", "-s", "s00", "--out", str(out), check=False)
    assert again.returncode == 2 and "--force" in again.stderr
    unknown = project.c2dex("export", "-s", "nope", "--out", str(tmp_path / "x.csv"), check=False)
    assert unknown.returncode == 2 and "unknown sequence" in unknown.stderr
