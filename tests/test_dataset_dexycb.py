"""The DexYCB reader on a small fixture written in DexYCB's exact layout."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from c2dex_flow.io import dexycb
from c2dex_flow.io.errors import FormatError

SUBJECT, SEQ, T = "20200709-subject-01", "20200709_141754", 6


def write_fixture(root, n_frames=T, with_images=True):
    rng = np.random.default_rng(0)
    seq = root / SUBJECT / SEQ
    seq.mkdir(parents=True)
    serials = list(dexycb.SERIALS[:2])
    meta = {"serials": serials, "num_frames": n_frames, "ycb_ids": [2, 14], "ycb_grasp_ind": 1,
            "mano_sides": ["right"], "mano_calib": "20200709-subject-01_right",
            "extrinsics": "20200702_151821"}
    (seq / "meta.yml").write_text(yaml.safe_dump(meta))
    quats = Rotation.random(n_frames * 2, random_state=1).as_quat().reshape(n_frames, 2, 4)  # xyzw
    trans = rng.normal(scale=0.2, size=(n_frames, 2, 3))
    pose_y = np.concatenate([quats, trans], -1).astype(np.float32)
    pose_y[0, 0] = [0, 0, 0, 1, 0, 0, 0]  # object 0 missing in frame 0
    pose_m = rng.normal(scale=0.3, size=(n_frames, 1, 51)).astype(np.float32)
    pose_m[-1] = 0  # hand missing in the last frame
    np.savez(seq / "pose.npz", pose_y=pose_y, pose_m=pose_m)
    calib = root / "calibration"
    (calib / "intrinsics").mkdir(parents=True)
    for s in serials:
        (calib / "intrinsics" / f"{s}_640x480.yml").write_text(yaml.safe_dump(
            {"color": {"fx": 615.0, "fy": 614.5, "ppx": 320.5, "ppy": 240.2}}))
    ext = {"extrinsics": {serials[0]: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0],
                          serials[1]: [0, -1, 0, 0.5, 1, 0, 0, -0.2, 0, 0, 1, 0.1],
                          "apriltag": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0]}, "master": serials[0]}
    (calib / f"extrinsics_{meta['extrinsics']}").mkdir()
    # real files write serials unquoted, so YAML reads them as ints
    (calib / f"extrinsics_{meta['extrinsics']}" / "extrinsics.yml").write_text(
        yaml.safe_dump(ext).replace(f"'{serials[0]}'", serials[0]).replace(f"'{serials[1]}'", serials[1]))
    (calib / f"mano_{meta['mano_calib']}").mkdir()
    (calib / f"mano_{meta['mano_calib']}" / "mano.yml").write_text(
        yaml.safe_dump({"betas": [0.1 * i for i in range(10)]}))
    for cls in (2, 14):
        model = root / "models" / dexycb.YCB_CLASSES[cls]
        model.mkdir(parents=True)
        (model / "textured_simple.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                                   "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n")
    if with_images:
        for s in serials:
            (seq / s).mkdir()
            for i in range(n_frames):
                (seq / s / f"color_{i:06d}.jpg").write_bytes(b"\xff\xd8\xff")
    return pose_y, pose_m


def test_reads_every_part_of_the_layout(tmp_path):
    pose_y, pose_m = write_fixture(tmp_path)
    ids = dexycb.list_sequences(tmp_path)
    assert ids == [f"{SUBJECT}__{SEQ}"]
    seq = dexycb.load_sequence(tmp_path, ids[0])
    assert seq.num_frames == T and seq.side == "right" and seq.grasped_ycb_id == 14
    assert seq.object_model().parts[-2] == "025_mug"
    poses, valid = seq.object_poses()
    assert poses.shape == (T, 2, 4, 4) and not valid[0, 0] and valid[1:, 0].all()
    expected = Rotation.from_quat(pose_y[3, 1, :4].astype(np.float64)).as_matrix()
    np.testing.assert_allclose(poses[3, 1, :3, :3], expected, atol=1e-6)
    np.testing.assert_allclose(poses[3, 1, :3, 3], pose_y[3, 1, 4:], atol=1e-6)
    glob, pca, transl, hand_valid = seq.hand_pca()
    assert pca.shape == (T, 45) and hand_valid.tolist() == [True] * (T - 1) + [False]
    np.testing.assert_allclose(transl[2], pose_m[2, 0, 48:], atol=1e-6)
    np.testing.assert_allclose(seq.betas(), np.arange(10) * 0.1)
    K = seq.intrinsics(seq.serials[0])
    assert K[0, 0] == 615.0 and K[1, 2] == 240.2
    c2w = seq.camera_to_world(seq.serials[1])
    np.testing.assert_allclose(c2w[:3, 3], [0.5, -0.2, 0.1])
    np.testing.assert_allclose(seq.world_to_camera(seq.serials[1]) @ c2w, np.eye(4), atol=1e-12)
    assert len(seq.color_frames(seq.serials[0])) == T


def test_list_file_selects_sequences(tmp_path):
    write_fixture(tmp_path)
    lst = tmp_path / "subset.txt"
    lst.write_text(f"# the subset\n{SUBJECT}/{SEQ}\n")
    assert dexycb.list_sequences(tmp_path, lst) == [f"{SUBJECT}__{SEQ}"]
    lst.write_text(f"{SUBJECT}/20200709_000000\n")
    with pytest.raises(FormatError, match=r"subset.txt: lists .*20200709_000000, which has no meta.yml"):
        dexycb.list_sequences(tmp_path, lst)


def test_bad_input_is_named(tmp_path):
    write_fixture(tmp_path, with_images=False)
    seq = dexycb.load_sequence(tmp_path, f"{SUBJECT}__{SEQ}")
    with pytest.raises(FormatError, match=r"836212060125: missing 6 of 6 color frames"):
        seq.color_frames("836212060125")
    npz = tmp_path / SUBJECT / SEQ / "pose.npz"
    np.savez(npz, pose_y=np.zeros((T, 2, 7)), pose_m=np.full((T, 1, 51), np.nan))
    with pytest.raises(FormatError, match=r"pose.npz: pose_m contains NaN or inf at frame 0"):
        seq.hand_pca()
    np.savez(npz, pose_y=np.zeros((T + 1, 2, 7)), pose_m=np.zeros((T, 1, 51)))
    with pytest.raises(FormatError, match=r"pose.npz: pose_y has shape \(7, 2, 7\), expected \(6, 2, 7\)"):
        seq.object_poses()
    np.savez(npz, pose_m=np.zeros((T, 1, 51)))
    with pytest.raises(FormatError, match=r"pose.npz: missing keys pose_y"):
        seq.object_poses()
    meta = tmp_path / SUBJECT / SEQ / "meta.yml"
    meta.write_text("serials: [1]\n")
    with pytest.raises(FormatError, match=r"meta.yml: missing keys num_frames"):
        dexycb.load_sequence(tmp_path, f"{SUBJECT}__{SEQ}")
    with pytest.raises(FormatError, match=r"DexYCB root not found"):
        dexycb.list_sequences(tmp_path / "nowhere")
