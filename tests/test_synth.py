"""SynthHOI (synthhoi-v2, pinned: these tests predate v3): layout, determinism, ground-truth
sanity, and importers reading it back. synthhoi-v1 and v2's own properties:
tests/test_synth_v2.py; synthhoi-v3 (the default): tests/test_synth_v3.py."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from conftest import synth_folder

from c2dex_flow.hand import load_human_hand
from c2dex_flow.hand.trajectory import pose_hand, trajectory_keypoints
from c2dex_flow.io.dynhamr import find_world_results, load_dynhamr
from c2dex_flow.io.foundationpose import load_ob_in_cam
from c2dex_flow.io.upstream import UpstreamPaths, load_upstream
from c2dex_flow.io.video import probe_video, read_video
from c2dex_flow.metrics.pose import mpjpe
from c2dex_flow.synth.config import SynthConfig
from c2dex_flow.synth.generate import generate_sequence
from c2dex_flow.synth.layout import SequencePaths, list_sequences, read_gt
from c2dex_flow.synth.truth import ground_truth_in_camera

CFG = SynthConfig(n=2, seed=7, difficulty="medium", min_frames=40, max_frames=60,
                  objects=("005_tomato_soup_can", "055_baseball"), generator="synthhoi-v2")


@pytest.fixture(scope="module")
def hand():
    return load_human_hand("anny")


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory, hand):
    return synth_folder(tmp_path_factory, "synth", CFG, hand)


def test_layout_and_frame_counts(synth_dir):
    assert list_sequences(synth_dir) == ["seq_0000", "seq_0001"]
    for seq in list_sequences(synth_dir):
        p = SequencePaths(synth_dir / seq)
        npz = find_world_results(p.dynhamr)
        assert npz.parent.name == "smooth_fit" and npz.name == f"{seq}_000000_world_results.npz"
        T = load_dynhamr(npz).num_frames
        info, frames = read_video(p.video)
        assert len(frames) == T == info.n_frames and info.fps == CFG.fps
        ids, poses = load_ob_in_cam(p.ob_in_cam)
        assert ids.tolist() == list(range(T)) and poses.shape == (T, 4, 4)
        assert (p.sam3d / "pose.json").is_file() and (p.sam3d / "mesh.glb").is_file()
        assert not any(x.name.startswith(".") for x in synth_dir.iterdir())  # no temporary leftovers
        meta = json.loads((p.gt / "meta.json").read_text())
        assert meta["n_frames"] == T and meta["object"] in CFG.objects
        assert 40 <= T <= 60


def test_generator_is_deterministic(synth_dir, tmp_path, hand):
    generate_sequence(tmp_path, 1, CFG, hand)
    a, b = SequencePaths(synth_dir / "seq_0001"), SequencePaths(tmp_path / "seq_0001")
    for name in ("hand.npz", "object.npz", "contacts.npz"):
        with np.load(a.gt / name) as x, np.load(b.gt / name) as y:
            assert x.files == y.files
            for k in x.files:
                np.testing.assert_array_equal(x[k], y[k], err_msg=f"{name}:{k}")
    for f in sorted(a.ob_in_cam.iterdir()):
        assert f.read_text() == (b.ob_in_cam / f.name).read_text()
    assert (a.video.read_bytes() == b.video.read_bytes())
    with np.load(find_world_results(a.dynhamr)) as x, np.load(find_world_results(b.dynhamr)) as y:
        for k in x.files:
            np.testing.assert_array_equal(x[k], y[k])


def _world_hand(hand, gt):
    h = gt["hand"]
    return pose_hand(hand, h["pose"], h["betas"], h["rot"], h["transl"]).vertices.numpy().astype(np.float64)


def assert_ground_truth_sane(gt, verts):
    """The GT checks every generator version must pass (verts: the world hand vertices (T, V, 3))."""
    mesh, poses, contacts = gt["mesh"], gt["object_poses"], gt["contacts"]
    held = np.asarray(gt["meta"]["held"], bool)
    # contact points lie on the object surface
    pts = contacts["contact_point"].astype(np.float64)
    assert len(pts) > 0
    assert np.abs(trimesh.proximity.signed_distance(mesh, pts)).max() < 5e-4
    # no hand vertex deeper than 2 mm in the object, in any frame (exact distances)
    local = np.einsum("tji,tvj->tvi", poses[:, :3, :3], verts - poses[:, None, :3, 3])
    near = np.abs(contacts["distance"]) < 0.01
    depth = trimesh.proximity.signed_distance(mesh, local[near])  # positive inside
    assert depth.max() < 0.002 + 1e-4
    # the object moves only while it is held, and rests on the table otherwise
    moving = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) > 1e-9
    assert held[1:][moving].all() and held[:-1][moving].all()
    assert moving.any()
    in_contact = contacts["contact"].any(axis=1)
    assert in_contact[held].all()
    released = np.flatnonzero(~held)
    after = released[released > np.flatnonzero(held).max()]
    assert len(after) > 3
    np.testing.assert_allclose(poses[after], poses[after[0]][None].repeat(len(after), 0), atol=1e-12)
    bottom = (mesh.vertices @ poses[after[0], :3, :3].T + poses[after[0], :3, 3])[:, 2].min()
    assert abs(bottom) < 1e-3  # resting on the table plane z = 0
    assert (verts[..., 2] > -0.002).all()  # the hand never goes through the table


@pytest.mark.parametrize("seq", ["seq_0000", "seq_0001"])
def test_ground_truth_is_physically_sane(synth_dir, hand, seq):
    gt = read_gt(SequencePaths(synth_dir / seq))
    assert gt["meta"]["generator"] == "synthhoi-v2"
    assert_ground_truth_sane(gt, _world_hand(hand, gt))


def test_importers_read_back_the_ground_truth_within_the_noise(synth_dir, hand):
    for seq in list_sequences(synth_dir):
        p = SequencePaths(synth_dir / seq)
        gt = ground_truth_in_camera(read_gt(p))
        meta = json.loads((p.gt / "meta.json").read_text())
        obs = load_upstream(UpstreamPaths(p.dynhamr, p.sam3d, p.ob_in_cam), fps=meta["fps"])
        assert obs.n_frames == gt.n_frames
        # hand: the imported keypoints are within the injected error of the truth
        err = mpjpe(trajectory_keypoints(hand, obs.hand), trajectory_keypoints(hand, gt.hand))
        assert 0.003 < err < 0.15, err  # noisy (mostly along the camera ray), but the same hand
        # object: tracker poses within a few centimetres of the truth (monocular depth error)
        dt = np.linalg.norm(obs.object.poses[:, :3, 3] - gt.object.poses[:, :3, 3], axis=1)
        assert np.median(dt) < 0.08
        # SAM 3D mesh made metric: its size matches the object within the injected scale error
        ratio = obs.object.mesh.extents / gt.object.mesh.extents
        assert np.all(np.abs(ratio - 1) < 0.12), ratio
        # the Dyn-HaMR file has the intrinsics Dyn-HaMR guesses, not the true ones
        W, H = meta["width"], meta["height"]
        assert np.allclose(obs.camera.K, [[(W + H) / 2, 0, W / 2], [0, (W + H) / 2, H / 2], [0, 0, 1]])
        assert not np.allclose(obs.camera.K, gt.camera.K)


def test_cli_synth_writes_the_acceptance_layout(tmp_path):
    out = tmp_path / "s"
    proc = subprocess.run([sys.executable, "-m", "c2dex_flow.cli", "synth", "--out", str(out), "--n", "1",
                           "--seed", "3", "--difficulty", "easy", "--min-frames", "40", "--max-frames", "45",
                           "--objects", "055_baseball"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    seq = out / "seq_0000"
    for rel in ("video.mp4", "dynhamr/smooth_fit/seq_0000_000000_world_results.npz", "sam3d/pose.json",
                "ob_in_cam/000000.txt", "gt/meta.json"):
        assert (seq / rel).exists(), rel
    n_npz = load_dynhamr(find_world_results(seq / "dynhamr")).num_frames
    assert probe_video(seq / "video.mp4").n_frames == n_npz
    assert json.loads((seq / "gt/meta.json").read_text())["generator"] == "synthhoi-v3"  # the default
    bad = subprocess.run([sys.executable, "-m", "c2dex_flow.cli", "synth", "--out", str(out), "--objects",
                          "nope"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "unknown object(s) nope" in bad.stderr
