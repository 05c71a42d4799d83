"""synthhoi-v4: v3 whose true hand, welded to the truth and squeezed, carries the object in the
execution physics (sequence_v3.carries, sim/human.py); slow (a generated sequence)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.hand import load_human_hand
from c2dex_flow.metrics.contact import held_frames
from c2dex_flow.synth.config import StabilityV3, SynthConfig
from c2dex_flow.synth.generate import generate_sequence
from c2dex_flow.synth.layout import SequencePaths, read_gt
from c2dex_flow.synth.motion import Motion
from c2dex_flow.synth.objects import object_mesh
from c2dex_flow.synth.sequence_v3 import carries
from c2dex_flow.synth.stability import catalogue_parts

pytestmark = pytest.mark.slow
V4 = SynthConfig(n=1, seed=4, difficulty="medium", min_frames=40, max_frames=50,
                 objects=("055_baseball", "004_sugar_box"), generator="synthhoi-v4")


def test_v4_keeps_a_sequence_the_true_hand_carries(tmp_path):
    hand = load_human_hand("anny")
    generate_sequence(tmp_path, 0, V4, hand)
    gt = read_gt(SequencePaths(tmp_path / "seq_0000"))
    meta = gt["meta"]
    assert meta["generator"] == "synthhoi-v4"
    carry = meta["stability"]["carry"]
    assert carry["ok"] and carry["lifted"] and carry["success_relaxed"] and carry["carried_pct"] > 50
    # the check is the evaluation's: the truth as written, carried again, is still carried
    poses = gt["object_poses"]
    held = held_frames(poses, np.asarray(meta["held"], bool))
    assert held.mean() > 0.5
    h = gt["hand"]
    motion = Motion(fps=meta["fps"], object_poses=poses, hand_pose=h["pose"], hand_rot=h["rot"],
                    hand_transl=h["transl"], held=np.asarray(meta["held"], bool), phases=meta["phases"])
    shape = torch.as_tensor(h["betas"], dtype=torch.float32)
    model = ObjectModel.from_trimesh(object_mesh(meta["object"]), name=meta["object"])
    again = carries(hand, shape, motion, model,
                    catalogue_parts(meta["object"], StabilityV3()), meta["fps"])
    assert again == carry
