"""The `hoi` adapter (datasets/hoi.py) on generated HOI-trajectory folders: the ground truth in the
camera frame (the anny hand fitted to keypoints, or MANO as given), its errors, and the real
pipeline.yaml's HOI stage on a folder written from a SynthHOI sequence."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml
from capture_data import capture, write_folder
from conftest import c2dex_project
from test_adapter_video import load_adapter, source_view, write_mano_dir

from c2dex_flow.flow.errors import PipelineError
from c2dex_flow.hand import load_human_hand
from c2dex_flow.io.capture import CaptureCamera, write_capture
from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.mano_convert import pca_basis

T = 10
FIT = {"fit_iterations": 100}


def _keypoints(track, model):
    h = track.hand
    with torch.no_grad():
        out = model(torch.as_tensor(h.pose.reshape(len(h.pose), 45)), torch.as_tensor(h.betas),
                    torch.as_tensor(h.rot), torch.as_tensor(h.transl))
    return out.keypoints.numpy().astype(np.float64)


def test_sequences_sources_and_errors(tmp_path):
    adapter = load_adapter("hoi")
    write_folder(tmp_path, "b", T=4)
    write_folder(tmp_path, "a", T=4)
    options = {"root": str(tmp_path)}
    assert adapter.sequences(options) == ["a", "b"]
    assert adapter.sequences({**options, "limit": 1}) == ["a"]
    files = adapter.sources("a", options)
    assert {k: p.name for k, p in files.items()} == {"meta": "meta.json", "hand": "hand.npz",
                                                     "object": "object.npz", "mesh": "object.obj"}
    assert adapter.expected_frames(source_view(adapter, "a", options))[0] == 4
    assert adapter.sequences({"root": str(tmp_path / "a")}) == ["a"]  # one sequence as the root
    with pytest.raises(PipelineError, match=r"nope: HOI folder not found"):
        adapter.sequences({"root": str(tmp_path / "nope")})
    (tmp_path / "a" / "meta.json").write_text(json.dumps({"fps": 30, "side": "up", "gravity": None}))
    with pytest.raises(PipelineError, match=r"a/meta.json: side must be 'right' or 'left'"):
        adapter.sources("a", options)


def test_ground_truth_from_keypoints(tmp_path):
    adapter = load_adapter("hoi")
    cap = capture(T)
    write_capture(tmp_path / "s", cap)
    options = {"root": str(tmp_path), **FIT}
    track, contacts = adapter.load_ground_truth(source_view(adapter, "s", options))
    assert track.n_frames == T and track.fps == 30.0
    # contact labels of the fitted hand: the box stays 3 cm or more from the keypoints, so none touch
    assert contacts["contact"].shape == contacts["distance"].shape == (T, 1609)
    assert not contacts["contact"].any() and contacts["distance"].min() > 0.003
    assert contacts["held"].tolist() == [False] + [True] * (T - 1)  # the box moves 1.1 cm per frame
    assert track.hand.backend == "anny" and track.object.name == "box"
    # a virtual camera looking at the object: everything moved by one world → camera transform
    w2c = track.camera.world_to_cam[0]
    np.testing.assert_allclose(w2c, np.eye(4))  # the track's world is the camera's frame
    E = track.object.poses[0] @ np.linalg.inv(cap.object_poses[0])
    np.testing.assert_allclose(track.object.poses, E @ cap.object_poses, atol=1e-9)
    np.testing.assert_allclose(track.gravity, E[:3, :3] @ [0, 0, -1], atol=1e-9)
    centre = E[:3, :3] @ cap.object_poses[:, :3, 3].mean(0) + E[:3, 3]
    assert centre[2] == pytest.approx(0.8, abs=1e-6)  # 0.8 m in front of the camera
    # the fitted anny hand's keypoints match the capture's, in the camera frame
    kp = _keypoints(track, load_human_hand("anny", "right", dtype=torch.float64))
    expect = cap.keypoints @ E[:3, :3].T + E[:3, 3]
    err = np.linalg.norm(kp - expect, axis=-1) * 1000
    assert err.mean() < 2.0 and err.max() < 8.0, (err.mean(), err.max())
    # perception: the capture is its own estimate
    perception = adapter.load_perception(source_view(adapter, "s", options))
    np.testing.assert_allclose(perception.hand.transl, track.hand.transl)
    # the virtual camera sees gravity pointing down its image, from 30° above
    np.testing.assert_allclose(track.gravity, [0.0, np.cos(np.pi / 6), 0.5], atol=1e-9)
    # gravity overridden by the dataset option (in the capture's world frame): the camera follows it
    write_capture(tmp_path / "short", capture(3))
    short = {"root": str(tmp_path), "fit_iterations": 1, "gravity": [0, -2, 0]}
    over = adapter.load_ground_truth(source_view(adapter, "short", short))[0]
    E2 = over.object.poses[0] @ np.linalg.inv(capture(3).object_poses[0])
    np.testing.assert_allclose(over.gravity, E2[:3, :3] @ [0, -1, 0], atol=1e-9)
    np.testing.assert_allclose(over.gravity, [0.0, np.cos(np.pi / 6), 0.5], atol=1e-9)


def test_the_following_virtual_camera_keeps_a_far_carried_object_in_view(tmp_path):
    adapter = load_adapter("hoi")
    far = capture(40)
    far.object_poses[:, 0, 3] += np.linspace(0.0, 0.6, 40)   # carried 60 cm sideways (the hand stays)
    write_capture(tmp_path / "far", far)
    base = {"root": str(tmp_path), "fit_iterations": 1}

    def image_offsets(options):
        track = adapter.load_ground_truth(source_view(adapter, "far", options))[0]
        E = np.asarray(track.camera.world_to_cam)
        x = np.einsum("tij,tj->ti", E, np.c_[track.object.poses[:, :3, 3], np.ones(40)])[:, :3]
        return track, x[:, :2] / x[:, 2:], x[:, 2]

    fixed, off_fixed, _ = image_offsets(base)
    follow, off_follow, depth = image_offsets({**base, "virtual_camera": "follow"})
    np.testing.assert_allclose(follow.camera.world_to_cam[0], np.eye(4), atol=1e-9)  # frame 0's camera
    np.testing.assert_allclose(follow.gravity, fixed.gravity, atol=1e-9)   # the same view direction
    assert np.abs(follow.camera.world_to_cam[-1] - np.eye(4)).max() > 0.1   # the camera moved
    spread = lambda off: np.ptp(off, axis=0).max()  # noqa: E731
    assert spread(off_follow) < spread(off_fixed) / 3, (spread(off_follow), spread(off_fixed))
    np.testing.assert_allclose(depth[8:-8], 0.8, atol=0.03)   # the object 0.8 m ahead (smoothed aim)
    with pytest.raises(PipelineError, match=r"virtual_camera must be one of fixed, follow, got 'orbit'"):
        adapter.load_ground_truth(source_view(adapter, "far", {**base, "virtual_camera": "orbit"}))


def test_mano_as_given_and_without_the_model(tmp_path):
    adapter = load_adapter("hoi")
    cap = capture(T, "mano")
    cap.vertices = cap.faces = None  # MANO parameters only
    cap.camera = CaptureCamera(np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), 640, 480, np.eye(4))
    cap.camera.world_to_cam[:3, 3] = [0.0, 0.1, 0.2]
    write_capture(tmp_path / "data" / "s", cap)
    options = {"root": str(tmp_path / "data")}
    with pytest.raises(FormatError, match=r"s/hand.npz: holds only MANO parameters: set the dataset option "
                                          r"mano_dir"):
        adapter.load_ground_truth(source_view(adapter, "s", options))
    write_mano_dir(tmp_path / "mano", seed=2)
    with_mano = {**options, "mano_dir": str(tmp_path / "mano")}
    track, _ = adapter.load_ground_truth(source_view(adapter, "s", with_mano))
    assert track.hand.backend == "mano" and track.camera.K[0, 0] == 500.0
    # flat_hand_mean false: MANO's mean pose added; transl "wrist": the wrist lands at mano_transl
    model = load_human_hand("mano", "right", model_dir=tmp_path / "mano", dtype=torch.float64)
    _, mean = pca_basis(tmp_path / "mano" / "MANO_RIGHT.pkl")
    assert np.abs(mean).max() > 0
    np.testing.assert_allclose(track.hand.pose, cap.mano.pose + np.reshape(mean, (1, 15, 3)), atol=1e-6)
    kp = _keypoints(track, model)
    np.testing.assert_allclose(kp[:, 0], cap.mano.transl + [0.0, 0.1, 0.2], atol=1e-6)


@pytest.fixture(scope="module")
def synth_capture(tmp_path_factory):
    """A SynthHOI sequence's ground truth written as an HOI-trajectory folder (keypoints only)."""
    from c2dex_flow.io.capture import Capture
    from c2dex_flow.synth.config import SynthConfig
    from c2dex_flow.synth.generate import generate_sequence
    from c2dex_flow.synth.layout import SequencePaths, read_gt
    from c2dex_flow.synth.truth import ground_truth_in_camera

    tmp = tmp_path_factory.mktemp("hoi_pipeline")
    generate_sequence(tmp / "synth", 0, SynthConfig(n=1, seed=5, min_frames=30, max_frames=30,
                                                    objects=("005_tomato_soup_can",)))
    seq = next(p for p in (tmp / "synth").iterdir() if p.is_dir())
    track = ground_truth_in_camera(read_gt(SequencePaths(seq)))
    model = load_human_hand(track.hand.backend, track.hand.side, dtype=torch.float64)
    kp = _keypoints(track, model)
    cam = CaptureCamera(track.camera.K, track.camera.width, track.camera.height, np.eye(4))
    cap = Capture(fps=track.fps, side=track.hand.side, gravity=track.gravity, object_name=track.object.name,
                  mesh=track.object.mesh, object_poses=track.object.poses, keypoints=kp, camera=cam,
                  source="synthhoi seq 0")
    write_capture(tmp / "hoi" / "seq_0000", cap)
    return tmp, track, kp


def _capture_project(tmp):
    """The real pipeline on the generated capture folder (a short anny fit)."""
    project = c2dex_project(tmp / "project", tmp / "hoi", dataset="hoi", adapter="hoi")
    pipeline = yaml.safe_load((project.root / "pipeline.yaml").read_text())
    pipeline["datasets"]["hoi"]["fit_iterations"] = 150
    (project.root / "pipeline.yaml").write_text(yaml.safe_dump(pipeline, sort_keys=False))
    return project


@pytest.mark.slow  # ~1-2 min: the anny fit, contacts, stable contacts and a short HOI solve
def test_the_hoi_stage_runs_on_a_capture(synth_capture):
    tmp, truth, kp = synth_capture
    project = _capture_project(tmp)
    run = project.c2dex("run", "hoi", "--dataset", "hoi", "--variant", "full", "-j", "1",
                        "--set", "hoi.iterations=30", timeout=900)
    assert " 0 failed, 0 skipped" in run.stdout, run.stdout
    statuses = {s["task"]: s for s in project.status("hoi", "--dataset", "hoi", "--variant", "full",
                                                     "--set", "hoi.iterations=30")}
    for task in ("perception", "contact_obs", "segments", "stable_contacts", "hoi_solve"):
        assert statuses[task]["state"] == "done", statuses[task]
    from c2dex_flow.flow.context import Artifact
    from c2dex_flow.io.hoi import read_hoi

    (man,) = (project.root / "cache/objects/hoi_solve").glob("*/*/manifest.json")
    solved = read_hoi(Artifact(man.parent, json.loads(man.read_text())))
    assert solved.n_frames == truth.n_frames and solved.hand.backend == "anny"
    # the solved hand stays near the captured keypoints (the fit's residual + what the solve moved)
    got = _keypoints(solved, load_human_hand("anny", truth.hand.side, dtype=torch.float64))
    err = np.linalg.norm(got - kp, axis=-1) * 1000
    assert np.median(err) < 15.0, np.median(err)
    (stable,) = (project.root / "cache/objects/stable_contacts").glob("*/*/manifest.json")
    assert json.loads(stable.read_text()) is not None


@pytest.mark.slow  # ~2-3 min: the fit (cached after the test above), retargeting, the replay
def test_a_capture_without_video_gets_its_report(synth_capture):
    """No video: `frames` is unavailable, and the report draws the scene over a blank canvas."""
    import cv2

    tmp, truth, _ = synth_capture
    project = _capture_project(tmp)
    short = ["--set", "hoi.iterations=30", "--set", "retarget.solve.iterations=30",
             "--set", "retarget.init.iterations=20", "--set", "retarget.init.coarse_iterations=20"]
    run = project.c2dex("report", "--dataset", "hoi", "--seq", "seq_0000", "-j", "1", *short, timeout=900)
    assert " 0 failed, 0 skipped" in run.stdout and "unavailable (frames" in run.stdout, run.stdout
    folder = project.root / "results/hoi/report/seq_0000_full"
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["video"] is False and summary["frames"] == truth.n_frames
    assert summary["stage.replay"] == "shown" and "lifted.replay" in summary   # the capture is its truth
    video = cv2.VideoCapture(str(folder / "overlay.mp4"))
    images = []
    while (frame := video.read())[0]:
        images.append(frame[1])
    video.release()
    assert len(images) == truth.n_frames
    first = images[0].astype(int)
    background = np.median(first.reshape(-1, 3), axis=0)
    assert np.all(np.abs(background - 48) <= 8)   # the blank canvas (through mp4v's YUV)
    assert (np.abs(first - background).max(axis=2) > 30).mean() > 0.01  # the scene drawn over it


def test_caption_names_the_adapter(tmp_path):
    """A table's caption says which adapter made a non-SynthHOI sequence by its name."""
    import importlib.util
    from pathlib import Path

    import datasets.hoi as hoi_adapter
    from c2dex_flow.flow.context import SourceView

    path = Path(__file__).resolve().parents[1] / "tasks" / "provenance.py"
    spec = importlib.util.spec_from_file_location("provenance_under_test", path)
    provenance = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(provenance)
    source = SourceView("hoi", "s", {}, {}, hoi_adapter)
    assert provenance.generator(source) == "hoi adapter"
