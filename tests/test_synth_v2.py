"""SynthHOI generator versions: synthhoi-v1 reproduced (by value, on any processor), and what synthhoi-v2 adds
(guessed intrinsics, slip / finger motion / regrasps within holds, along-ray-dominated errors,
tracker jumps, viewpoints, perception smoothing, the no-contact sequence)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import content_reference
import numpy as np
import pytest
import trimesh
from test_synth import _world_hand, assert_ground_truth_sane

from c2dex_flow.hand import load_human_hand
from c2dex_flow.hand.trajectory import trajectory_keypoints
from c2dex_flow.io.dynhamr import find_world_results, load_dynhamr
from c2dex_flow.io.upstream import UpstreamPaths, load_upstream
from c2dex_flow.synth import generate as gen
from c2dex_flow.synth.config import PRESETS_V2, SynthConfig
from c2dex_flow.synth.layout import SequencePaths, list_sequences, read_gt
from c2dex_flow.synth.noise import guessed_intrinsics, observe_object_poses_v2, to_guessed_camera
from c2dex_flow.synth.truth import ground_truth_in_camera

OBJECTS = ("005_tomato_soup_can", "055_baseball", "004_sugar_box")
V2 = SynthConfig(n=3, seed=7, difficulty="medium", min_frames=40, max_frames=60, objects=OBJECTS,
                 generator="synthhoi-v2")  # pinned: v3 is the default now

# synthhoi-v1, seq 0 of V2's settings, summarised by content (tests/content_reference.py) from
# what the v1 generator writes. Made on 2026-12-20 (AMD EPYC) with the code of ba700c9, which
# wrote the same bytes there as the code of ea764ab, the last before v2 existed. Checked by value,
# within tolerances no platform difference crosses, so that it holds on any processor.
V1_REFERENCE = Path(__file__).parent / "fixtures" / "synthhoi_v1" / "seq_0000"
V1 = SynthConfig(**{**V2.__dict__, "generator": "synthhoi-v1"})


@pytest.fixture(scope="module")
def hand():
    return load_human_hand("anny")


@pytest.fixture(scope="module")
def v1_dir(tmp_path_factory, hand):
    out = tmp_path_factory.mktemp("synth_v1")
    gen.generate_sequence(out, 0, V1, hand)
    return out / "seq_0000"


@pytest.fixture(scope="module")
def v2_dir(tmp_path_factory, hand):
    out = tmp_path_factory.mktemp("synth_v2")
    for i in range(V2.n):
        gen.generate_sequence(out, i, V2, hand)
    return out


@pytest.fixture(scope="module")
def no_contact_dir(tmp_path_factory, hand):
    out = tmp_path_factory.mktemp("synth_nc")
    cfg = SynthConfig(n=1, seed=4, min_frames=40, max_frames=45, objects=("005_tomato_soup_can",),
                      no_contact=True, generator="synthhoi-v2")
    gen.generate_sequence(out, 0, cfg, hand)
    return out / "seq_0000"


def _against_reference(folder_or_summary) -> list[str]:
    got = folder_or_summary if isinstance(folder_or_summary, tuple) else \
        content_reference.summarise(folder_or_summary)
    return content_reference.compare(got, content_reference.load(V1_REFERENCE))


def test_v1_reproduces_the_first_benchmark(v1_dir):
    meta = json.loads((v1_dir / "gt/meta.json").read_text())
    assert meta["generator"] == "synthhoi-v1" and list(meta)[-1] == "generator"  # the one added key
    assert "no_contact" not in meta and "hold" not in meta
    problems = _against_reference(v1_dir)
    assert not problems, "v1 differs from its reference:\n" + "\n".join(problems)


def test_v1_reference_sees_a_changed_noise_draw(tmp_path, hand, monkeypatch):
    """The comparison can fail: the object tracker's noise drawn from another stream (the v1
    code path otherwise unchanged) is caught and named by file."""
    real = gen.observe_object_poses
    monkeypatch.setattr(gen, "observe_object_poses",
                        lambda poses, noise, rng: real(poses, noise, np.random.default_rng(1)))
    gen.generate_sequence(tmp_path, 0, V1, hand)
    problems = _against_reference(tmp_path / "seq_0000")
    assert any(p.startswith("ob_in_cam/") for p in problems), problems
    assert not any(p.startswith("gt/hand.npz") for p in problems), problems  # the truth is untouched


def test_v1_reference_sees_small_local_changes(v1_dir, tmp_path):
    """One pose 1 mm off, one contact flag flipped, a 24×24-pixel blob in one kept frame: each is
    reported, and nothing else; the unchanged copy passes."""
    copy = tmp_path / "seq"
    shutil.copytree(v1_dir, copy)
    assert _against_reference(copy) == []

    pose_file = copy / "ob_in_cam" / "000017.txt"
    pose = np.loadtxt(pose_file)
    pose[0, 3] += 0.001
    np.savetxt(pose_file, pose)
    with np.load(copy / "gt/contacts.npz") as z:
        contacts = {k: z[k] for k in z.files}
    contacts["contact"][5, 7] = ~contacts["contact"][5, 7]
    np.savez(copy / "gt/contacts.npz", **contacts)
    summary, arrays = content_reference.summarise(copy)
    name = next(k for k in arrays if k.startswith("video.mp4#frame") and k != "video.mp4#frame0")
    frame = arrays[name].copy()
    frame[200:224, 300:324] = 255 - frame[200:224, 300:324]
    arrays[name] = frame  # as if the video decoded so

    problems = _against_reference((summary, arrays))
    assert [p.split(":")[0] for p in problems] == ["gt/contacts.npz", "ob_in_cam/000017.txt", name], problems


def test_generator_is_validated():
    with pytest.raises(ValueError, match="generator must be one of"):
        SynthConfig(generator="synthhoi-v5")
    assert SynthConfig().generator == "synthhoi-v3"
    assert SynthConfig(generator="synthhoi-v4").generator == "synthhoi-v4"
    assert SynthConfig(generator="synthhoi-v2").generator == "synthhoi-v2"


def test_v2_ground_truth_is_physically_sane(v2_dir, hand):
    for seq in list_sequences(v2_dir):
        gt = read_gt(SequencePaths(v2_dir / seq))
        assert gt["meta"]["generator"] == "synthhoi-v2" and gt["meta"]["no_contact"] is False
        assert_ground_truth_sane(gt, _world_hand(hand, gt))


def test_dynhamr_file_has_the_guessed_intrinsics(v2_dir):
    focal_error = []
    for seq in list_sequences(v2_dir):
        p = SequencePaths(v2_dir / seq)
        meta = json.loads((p.gt / "meta.json").read_text())
        W, H = meta["width"], meta["height"]
        intrins = load_dynhamr(find_world_results(p.dynhamr)).intrins
        np.testing.assert_allclose(np.ravel(intrins), [(W + H) / 2, (W + H) / 2, W / 2, H / 2])
        np.testing.assert_allclose(meta["dynhamr_intrinsics"], np.ravel(intrins))
        K = np.asarray(meta["K"])  # the true camera: the video's, drawn per sequence
        f = 0.5 * W / np.tan(np.radians(meta["view"]["fov_x_deg"]) / 2)
        np.testing.assert_allclose(K, [[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1]])
        assert not np.allclose(K, guessed_intrinsics(W, H))
        focal_error.append(abs(K[0, 0] / ((W + H) / 2) - 1))
    assert max(focal_error) > 0.01


def test_guessed_camera_keeps_pixels_and_scales_depth():
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    Kg = guessed_intrinsics(640, 480)
    pts = np.array([[0.1, -0.05, 0.6], [-0.2, 0.1, 0.8]])
    out = to_guessed_camera(pts, K, Kg)
    np.testing.assert_allclose(out[:, 2], pts[:, 2] * 560 / 600)
    pix = lambda P, KK: (P @ KK.T)[:, :2] / P[:, 2:]  # noqa: E731
    np.testing.assert_allclose(pix(out, Kg), pix(pts, K), atol=1e-9)


def _hold(meta):
    a, b = meta["hold"]["hold_frames"]
    return a, b


def test_holds_slip_by_millimetres_and_fingers_move(v2_dir):
    slips = []
    for seq in list_sequences(v2_dir):
        gt = read_gt(SequencePaths(v2_dir / seq))
        meta, h, poses = gt["meta"], gt["hand"], gt["object_poses"]
        a, b = _hold(meta)
        wrist = h["wrist_rest"] + h["transl"]
        local = np.einsum("tji,tj->ti", poses[:, :3, :3], wrist - poses[:, :3, 3])  # wrist on the object
        steps = np.linalg.norm(np.diff(local[a - 1:b], axis=0), axis=1)
        slip = np.linalg.norm(local[b - 1] - local[a - 1])
        planned = meta["hold"]["slip_mm"] * 1e-3
        if meta["hold"]["slip_model"] == "axis":  # a shift + a small turn about the wrist
            assert slip == pytest.approx(planned, rel=0.05, abs=1e-4)
        assert steps.max() < 1e-3  # slow: under a millimetre per frame
        assert slip < 0.0045
        slips.append(slip)
        # fingers move within the hold, smoothly and by a few hundredths of a radian
        flex = h["pose"][a:b, :12, 2]
        assert np.ptp(flex, axis=0).max() > 0.01 * meta["hold"]["scale"]
    assert max(slips) > 0.001  # at least one hold slips by over a millimetre


def test_a_regrasp_changes_the_contact_set_mid_hold(v2_dir, hand):
    found = 0
    for seq in list_sequences(v2_dir):
        gt = read_gt(SequencePaths(v2_dir / seq))
        meta = gt["meta"]
        if not meta["hold"]["regrasp"]:
            continue
        a, b = _hold(meta)
        r0, r1 = meta["hold"]["regrasp"]["frames"]
        pad = hand.vertex_sets[f"{meta['hold']['regrasp']['finger']}_pad"]
        touching = gt["contacts"]["contact"][:, pad].any(axis=1)
        assert touching[a:r0].any(), "the finger touches before it lifts"
        assert not touching[r0:r1].all() and (~touching[r0:r1]).sum() >= 3, "it lifts off"
        assert touching[r1:b].any(), "and comes back within the hold"
        held = np.asarray(meta["held"], bool)
        assert held[r0:r1].all()
        found += 1
    assert found >= 1


def _ray_split(est: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ray = true / np.linalg.norm(true, axis=1, keepdims=True)
    err = est - true
    along = (err * ray).sum(axis=1)
    return np.abs(along), np.linalg.norm(err - along[:, None] * ray, axis=1)


def test_errors_are_mostly_along_the_camera_ray(v2_dir, hand):
    hand_a, hand_l, obj_a, obj_l = [], [], [], []
    for seq in list_sequences(v2_dir):
        p = SequencePaths(v2_dir / seq)
        gt = ground_truth_in_camera(read_gt(p))
        obs = load_upstream(UpstreamPaths(p.dynhamr, p.sam3d, p.ob_in_cam), fps=gt.fps)
        kp_o, kp_g = trajectory_keypoints(hand, obs.hand), trajectory_keypoints(hand, gt.hand)
        a, lat = _ray_split(kp_o[:, 0], kp_g[:, 0])
        hand_a.append(a.mean())
        hand_l.append(lat.mean())
        a, lat = _ray_split(obs.object.poses[:, :3, 3], gt.object.poses[:, :3, 3])
        obj_a.append(a.mean())
        obj_l.append(lat.mean())
    assert np.mean(hand_a) > 1.5 * np.mean(hand_l)
    assert np.mean(obj_a) > 1.5 * np.mean(obj_l)


def test_tracker_jumps_and_recovers():
    noise = PRESETS_V2["medium"].object_pose
    noise = type(noise)(**{**noise.__dict__, "jump_prob": 0.05, "depth_bias": 0.0, "depth_drift": 0.0,
                           "depth_jitter": 0.0, "lateral_jitter": 0.0, "lateral_drift": 0.0,
                           "rot_jitter": 0.0, "rot_drift": 0.0})
    T = 200
    truth = np.tile(np.eye(4), (T, 1, 1))
    truth[:, 2, 3] = 0.6
    est, info = observe_object_poses_v2(truth, noise, 1.0, np.random.default_rng(3))
    err = np.abs(est[:, 2, 3] - 0.6)
    starts = np.flatnonzero(info["object_jumps"])
    assert len(starts) >= 3
    isolated = [t for t in starts if not any(0 < abs(t - u) <= 10 for u in starts)]
    for t in isolated:
        assert err[t] > 0.015  # the jump (≥ 60 % of 3 cm along the ray)
        if t + 9 < T:
            assert err[t + 9] < 1e-9  # recovered within the recovery window (≤ 8 frames)


def test_viewpoints_and_perception_smoothing(v2_dir):
    rng = np.random.default_rng(0)
    approach = np.array([1.0, 0.0, 0.0])  # hand comes from −x
    cfg = SynthConfig()
    sides, far_az, el = [], [], []
    for _ in range(300):
        _, view = gen._camera_v2(cfg, np.zeros(3), approach, rng)
        sides.append(view["side"])
        el.append(view["elevation_deg"])
        if view["side"] == "far":
            far_az.append(abs(view["azimuth_from_hand_side_deg"]))
    assert 0.25 < sides.count("far") / 300 < 0.45 and sides.count("any") > 50 and sides.count("hand") > 50
    assert min(far_az) > 180 - 35  # behind the object as seen from the hand
    assert min(el) < 15 and max(el) > 60
    for seq in list_sequences(v2_dir):
        meta = json.loads((v2_dir / seq / "gt/meta.json").read_text())
        s = meta["perception_smoothing_frames"]
        assert 0.5 <= s <= 1.5 or 3.0 <= s <= 5.0  # never the method's σ = 2
        with np.load(v2_dir / seq / "gt/upstream_truth.npz") as z:
            assert {"occluded", "object_occluded", "object_jumps", "hand_depth_err"} <= set(z.files)


def test_no_contact_sequence(no_contact_dir, hand):
    p = SequencePaths(no_contact_dir)
    gt = read_gt(p)
    meta, contacts, poses = gt["meta"], gt["contacts"], gt["object_poses"]
    assert meta["no_contact"] is True and meta["generator"] == "synthhoi-v2"
    assert not np.asarray(meta["held"]).any()
    assert not contacts["contact"].any() and len(contacts["contact_frame"]) == 0
    np.testing.assert_allclose(poses, poses[:1].repeat(len(poses), 0), atol=0)  # the object never moves
    verts = _world_hand(hand, gt)
    local = np.einsum("tji,tvj->tvi", poses[:, :3, :3], verts - poses[:, None, :3, 3])
    sd = trimesh.proximity.signed_distance(gt["mesh"], local.reshape(-1, 3)[::7])  # positive inside
    assert -sd.max() > 0.009  # ≥ 1 cm clear (sub-sampled vertices)
    assert contacts["distance"].min() < 0.1  # but it comes within a few centimetres
    obs = load_upstream(UpstreamPaths(p.dynhamr, p.sam3d, p.ob_in_cam), fps=meta["fps"])
    assert obs.n_frames == meta["n_frames"]


def test_cli_generator_and_no_contact_flags(tmp_path):
    out = tmp_path / "s"
    cli = [sys.executable, "-m", "c2dex_flow.cli", "synth", "--out", str(out)]
    proc = subprocess.run([*cli, "--n", "1", "--seed", "3", "--min-frames", "40", "--max-frames", "40",
                           "--objects", "055_baseball", "--generator", "synthhoi-v1", "--no-contact"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "contact in 0 frames" in proc.stdout
    meta = json.loads((out / "seq_0000/gt/meta.json").read_text())
    assert meta["generator"] == "synthhoi-v1" and meta["no_contact"] is True
    bad = subprocess.run([*cli, "--generator", "v3"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "invalid choice" in bad.stderr


def test_object_frame_occlusion_matches_the_per_frame_scenes(v2_dir, hand):
    from c2dex_flow.geometry.camera import PinholeCamera
    from c2dex_flow.synth.noise import occluded_by_object, occluded_fraction

    gt = read_gt(SequencePaths(v2_dir / "seq_0000"))
    meta, poses, mesh = gt["meta"], gt["object_poses"], gt["mesh"]
    cam = PinholeCamera(np.asarray(meta["K"]), np.asarray(meta["world_to_cam"]), meta["width"],
                        meta["height"])
    verts, poses = _world_hand(hand, gt)[::4], poses[::4]
    posed = [trimesh.Trimesh(mesh.vertices @ p[:3, :3].T + p[:3, 3], mesh.faces, process=False)
             for p in poses]
    expected = occluded_fraction(cam, verts, posed)  # v1's per-frame scenes
    np.testing.assert_allclose(occluded_by_object(cam, verts, mesh, poses), expected)
