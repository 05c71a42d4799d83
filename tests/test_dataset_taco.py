"""The TACO reader on a small fixture in TACO's exact layout (torch-tensor pickles)."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch

from c2dex_flow.io import taco
from c2dex_flow.io.errors import FormatError

TRIPLET, SEQ, N = "(stir, spoon, bowl)", "20231105_019", 5


def write_fixture(root):
    rng = np.random.default_rng(3)
    hands = root / "Hand_Poses" / TRIPLET / SEQ
    hands.mkdir(parents=True)
    poses = rng.normal(scale=0.2, size=(N, 48))
    wrists = rng.normal(scale=0.3, size=(N, 3))
    for side in ("right", "left"):
        frames = {f"{i:05d}": {"hand_pose": torch.tensor(poses[i], dtype=torch.float32),
                               "hand_trans": torch.tensor(wrists[i], dtype=torch.float32)}
                  for i in reversed(range(N))}  # unsorted on purpose
        with open(hands / f"{side}_hand.pkl", "wb") as f:
            pickle.dump(frames, f)
        with open(hands / f"{side}_hand_shape.pkl", "wb") as f:
            pickle.dump({"hand_shape": torch.arange(10, dtype=torch.float32).reshape(1, 10)}, f)
    objects = root / "Object_Poses" / TRIPLET / SEQ
    objects.mkdir(parents=True)
    tool = np.tile(np.eye(4), (N, 1, 1))
    tool[:, :3, 3] = rng.normal(size=(N, 3))
    np.save(objects / "tool_042.npy", tool)
    np.save(objects / "target_007.npy", np.tile(np.eye(4), (N, 1, 1)))
    (root / "Object_Models").mkdir()
    (root / "Object_Models" / "042_cm.obj").write_text("v 0 0 0\nv 10 0 0\nv 0 10 0\nf 1 2 3\n")
    cams = root / "Allocentric_Camera_Parameters" / TRIPLET / SEQ
    cams.mkdir(parents=True)
    (cams / "calibration.json").write_text(json.dumps(
        {"22070938": {"K": np.eye(3).tolist(), "R": np.eye(3).tolist(), "T": [0, 0, 1],
                      "imgSize": [4096, 3000]}}))
    return poses, wrists, tool


def test_reads_hands_objects_and_cameras(tmp_path):
    poses, wrists, tool = write_fixture(tmp_path)
    listed = taco.list_sequences(tmp_path)
    assert listed == [("stir-spoon-bowl__20231105_019", TRIPLET, SEQ)]
    seq = taco.load_sequence(tmp_path, listed[0][0])
    hand = seq.hand("right")
    assert hand.frames.tolist() == list(range(N))  # sorted by frame key
    np.testing.assert_allclose(hand.pose, poses, atol=1e-6)
    np.testing.assert_allclose(hand.wrist, wrists, atol=1e-6)
    np.testing.assert_allclose(hand.betas, np.arange(10))
    np.testing.assert_allclose(seq.object_poses("tool"), tool)
    assert seq.object_id("tool") == "042" and seq.object_model("tool").name == "042_cm.obj"
    cam = seq.cameras()["22070938"]
    assert cam["size"] == (4096, 3000) and cam["T"].tolist() == [0, 0, 1]


def test_bad_input_is_named(tmp_path):
    write_fixture(tmp_path)
    seq = taco.load_sequence(tmp_path, "stir-spoon-bowl__20231105_019")
    hands = tmp_path / "Hand_Poses" / TRIPLET / SEQ
    with open(hands / "left_hand.pkl", "wb") as f:
        pickle.dump({"00000": {"hand_pose": torch.zeros(47), "hand_trans": torch.zeros(3)}}, f)
    with pytest.raises(FormatError, match=r"left_hand.pkl: frame 00000: hand_pose \(47,\)"):
        seq.hand("left")
    (hands / "left_hand.pkl").write_bytes(b"\x80\x04garbage")
    with pytest.raises(FormatError, match=r"left_hand.pkl: cannot unpickle"):
        seq.hand("left")
    np.save(tmp_path / "Object_Poses" / TRIPLET / SEQ / "tool_042.npy", np.zeros((N, 3, 4)))
    with pytest.raises(FormatError, match=r"tool_042.npy: shape \(5, 3, 4\), expected \(N, 4, 4\)"):
        seq.object_poses("tool")
    with pytest.raises(FormatError, match=r"no TACO sequence nope"):
        taco.load_sequence(tmp_path, "nope")
