"""The TACO adapter on a fixture in TACO's exact layout (torch pickles) with a generated MANO model."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from test_adapter_video import (
    artifacts,
    engine_project,
    load_adapter,
    source_view,
    write_mano_dir,
    write_upstream,
)
from test_dataset_taco import SEQ, TRIPLET, N, write_fixture

from c2dex_flow.flow.errors import PipelineError
from c2dex_flow.hand import load_human_hand
from c2dex_flow.io.hoi import read_hoi
from c2dex_flow.io.video import write_video

SEQ_ID = "stir-spoon-bowl__20231105_019"
CAMS = ("22070938", "22139908")
R_W2C = Rotation.from_rotvec([0.3, -0.5, 0.2]).as_matrix()
T_W2C = np.array([0.1, -0.3, 1.2])


@pytest.fixture(scope="module")
def mano(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mano")
    return folder, write_mano_dir(folder, seed=7)


@pytest.fixture
def taco(tmp_path, mano):
    root = tmp_path / "taco"
    root.mkdir()
    poses, wrists, _ = write_fixture(root)
    rng = np.random.default_rng(4)
    tool = np.tile(np.eye(4), (N, 1, 1))
    tool[:, :3, :3] = Rotation.random(N, random_state=2).as_matrix()
    tool[:, :3, 3] = rng.normal(scale=0.3, size=(N, 3))
    np.save(root / "Object_Poses" / TRIPLET / SEQ / "tool_042.npy", tool)
    size = [1024, 750]
    calib = {CAMS[0]: {"K": [[900, 0, 512], [0, 900, 375], [0, 0, 1]], "R": R_W2C.tolist(),
                       "T": T_W2C.tolist(), "imgSize": size},
             CAMS[1]: {"K": np.eye(3).tolist(), "R": np.eye(3).tolist(), "T": [0, 0, 1], "imgSize": size}}
    cams = root / "Allocentric_Camera_Parameters" / TRIPLET / SEQ
    (cams / "calibration.json").write_text(json.dumps(calib))
    (root / "Object_Models" / "007_cm.obj").write_text("v 0 0 0\nv 20 0 0\nv 0 20 0\nf 1 2 3\n")
    video = root / "Allocentric_RGB_Videos" / TRIPLET / SEQ / f"{CAMS[0]}.mp4"
    write_video(video, np.zeros((N, 16, 16, 3), np.uint8), 30.0)
    options = {"root": str(root), "mano_dir": str(mano[0])}
    return options, poses, wrists, tool


def test_sequences_and_sources(taco):
    options, _, _, _ = taco
    adapter = load_adapter("taco")
    assert adapter.sequences(options) == [SEQ_ID]
    files = adapter.sources(SEQ_ID, options)
    assert files["video"].name == f"{CAMS[0]}.mp4"  # the first serial, sorted
    assert files["hand"].name == "right_hand.pkl" and files["object"].name == "tool_042.npy"
    assert files["model"].name == "042_cm.obj" and files["mano"].name == "MANO_RIGHT.pkl"
    assert all(p.exists() for p in files.values())
    left = adapter.sources(SEQ_ID, {**options, "side": "left", "object": "target", "camera": CAMS[1]})
    assert left["hand"].name == "left_hand.pkl" and left["object"].name == "target_007.npy"
    assert left["video"].name == f"{CAMS[1]}.mp4"
    with pytest.raises(PipelineError, match=r"calibration.json: no camera 1 \(has 22070938, 22139908"):
        adapter.sources(SEQ_ID, {**options, "camera": "1"})
    with pytest.raises(PipelineError, match=r"option side must be one of right, left"):
        adapter.sources(SEQ_ID, {**options, "side": "both"})
    assert adapter.expected_frames(source_view(adapter, SEQ_ID, options))[0] == N


def test_ground_truth_in_the_camera_frame(taco, mano):
    options, poses, wrists, tool = taco
    adapter = load_adapter("taco")
    track, contacts = adapter.load_ground_truth(source_view(adapter, SEQ_ID, options))
    assert contacts is None and track.n_frames == N and track.fps == 30.0 and track.gravity is None
    assert track.hand.backend == "mano" and track.object.name == "tool_042"
    assert track.camera.K[0, 0] == 900 and (track.camera.width, track.camera.height) == (1024, 750)
    np.testing.assert_allclose(track.camera.world_to_cam, np.tile(np.eye(4), (N, 1, 1)))
    # the object: the model's "v 10 0 0" (cm) moved by hand into the camera
    np.testing.assert_allclose(np.ptp(track.object.mesh.vertices, axis=0), [0.1, 0.1, 0.0])
    p = np.array([0.1, 0.0, 0.0])
    for t in range(N):
        expected = R_W2C @ (tool[t, :3, :3] @ p + tool[t, :3, 3]) + T_W2C
        np.testing.assert_allclose(track.object.poses[t, :3, :3] @ p + track.object.poses[t, :3, 3], expected,
                                   atol=1e-9)
    # the hand: TACO's manopth (center_idx=0: wrist at hand_trans) in the world, moved into the camera
    mano_dir, _ = mano
    hand = load_human_hand("mano", "right", model_dir=mano_dir, dtype=torch.float64)
    betas = torch.arange(10, dtype=torch.float64)
    out = hand(torch.tensor(poses[:, 3:]), betas, torch.tensor(poses[:, :3])).keypoints.numpy()
    world = out - out[:, :1] + wrists[:, None].astype(np.float32)
    ours = hand(torch.tensor(track.hand.pose), betas, torch.tensor(track.hand.rot),
                torch.tensor(track.hand.transl)).keypoints.numpy()
    np.testing.assert_allclose(ours, world @ R_W2C.T + T_W2C, atol=1e-5)
    np.testing.assert_allclose(ours[:, 0], wrists.astype(np.float32) @ R_W2C.T + T_W2C, atol=1e-6)
    np.testing.assert_allclose(track.hand.pose.reshape(N, 45), poses[:, 3:], atol=1e-6)
    gravity = adapter.load_ground_truth(source_view(adapter, SEQ_ID, {**options, "gravity": [0, 0, -2]}))[0]
    np.testing.assert_allclose(gravity.gravity, R_W2C @ [0, 0, -1])


def test_missing_mano_and_bad_lengths(taco, tmp_path):
    options, _, _, tool = taco
    adapter = load_adapter("taco")
    with pytest.raises(PipelineError, match=r"'taco': option mano_dir is not set; .*MANO_RIGHT.pkl and"):
        adapter.sequences({"root": options["root"]})
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "MANO_RIGHT.pkl").write_bytes(b"")
    with pytest.raises(PipelineError, match=r"half: no MANO_LEFT.pkl \(dataset adapter 'taco', option mano_"):
        adapter.sequences({**options, "mano_dir": str(tmp_path / "half")})
    src = source_view(adapter, SEQ_ID, options)
    np.save(src.files["object"], tool[:-1])
    with pytest.raises(ValueError, match=r"tool_042.npy: 4 object poses, but right_hand.pkl has 5 frames"):
        adapter.load_ground_truth(src)


def test_perception_and_engine(taco, tmp_path):
    options, _, _, _ = taco
    adapter = load_adapter("taco")
    with pytest.raises(PipelineError, match=r"TACO .*perception needs upstream outputs"):
        adapter.load_perception(source_view(adapter, SEQ_ID, options))
    upstream = tmp_path / "upstream"
    truth = write_upstream(upstream / SEQ_ID, n=N)
    options = {**options, "upstream_root": str(upstream)}
    track = adapter.load_perception(source_view(adapter, SEQ_ID, options))
    assert track.object.name == "tool_042" and track.camera.width == 1024
    np.testing.assert_allclose(track.hand.transl, truth["trans"], atol=1e-6)
    project = engine_project(tmp_path / "project", {"adapter": "taco", **options})
    project.c2dex("run", "ground_truth", "perception", "frames", "--executor", "inline")
    (gt,) = artifacts(project, "ground_truth")
    direct, _ = adapter.load_ground_truth(source_view(adapter, SEQ_ID, options))
    np.testing.assert_allclose(read_hoi(gt).hand.transl, direct.hand.transl, atol=1e-6)
    assert len(artifacts(project, "perception")) == 1
