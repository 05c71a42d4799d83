"""Dyn-HaMR world results: write -> find -> load round trip, left-hand convention, bad files."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from c2dex_flow.io.dynhamr import (
    DynHamrResult,
    find_world_results,
    load_dynhamr,
    load_track_info,
    world_results_path,
    write_dynhamr,
    write_dynhamr_run,
)
from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.validate import atomic_save_npz, read_npz

F32 = dict(rtol=1e-6, atol=1e-6)


def make_result(B: int = 2, T: int = 12, seed: int = 0) -> DynHamrResult:
    rng = np.random.default_rng(seed)
    cam_R = Rotation.random(T, random_state=seed).as_matrix()
    cam_t = rng.normal(size=(T, 3))
    return DynHamrResult(
        trans=rng.normal(size=(B, T, 3)) * 0.3, root_orient=rng.normal(size=(B, T, 3)),
        pose_body=rng.normal(size=(B, T, 15, 3)) * 0.3, betas=rng.normal(size=(B, 10)),
        is_right=np.repeat(np.arange(B, dtype=float)[:, None], T, axis=1) if B == 2 else np.ones((1, T)),
        cam_R=np.repeat(cam_R[None], B, axis=0), cam_t=np.repeat(cam_t[None], B, axis=0),
        intrins=np.array([1000.0, 1010.0, 640.0, 360.0]), world_scale=0.8,
        init_body_pose=rng.normal(size=(B, T, 15, 3)) * 0.3)


def write_arrays(tmp_path: Path, **changes) -> Path:
    """A valid world-results npz with some keys replaced (value None deletes the key)."""
    path = tmp_path / "seq_000010_world_results.npz"
    write_dynhamr(path, make_result())
    arrays = read_npz(path)
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    atomic_save_npz(path, arrays)
    return path


def test_round_trip_run_directory(tmp_path):
    result = make_result()
    run = tmp_path / "run"
    for it in (0, 100, 250):
        write_dynhamr_run(run, "clip", replace(result, trans=result.trans + it), iteration=it)
    write_dynhamr_run(run, "clip", result, stage="root_fit", iteration=999)
    path = find_world_results(run)
    assert path == run / "smooth_fit" / "clip_000250_world_results.npz"
    assert path == world_results_path(run, "clip", 250)
    raw = np.load(path)
    assert all(raw[k].dtype == np.float32 for k in raw.files)  # like the real tool
    assert {"latent_pose", "init_body_pose", "world_scale"} <= set(raw.files)
    assert raw["world_scale"].shape == (1, 1)
    loaded = load_dynhamr(path)
    assert loaded.num_tracks == 2 and loaded.num_frames == 12 and loaded.sides == ("left", "right")
    for key in ("root_orient", "pose_body", "betas", "is_right", "cam_R", "cam_t", "intrins",
                "init_body_pose"):
        np.testing.assert_allclose(getattr(loaded, key), getattr(result, key), **F32)
    np.testing.assert_allclose(loaded.trans, result.trans + 250, **F32)
    np.testing.assert_allclose(loaded.latent_pose, result.pose_body, **F32)  # defaults to pose_body
    assert loaded.world_scale == pytest.approx(0.8)
    np.testing.assert_allclose(loaded.K, [[1000, 0, 640], [0, 1010, 360], [0, 0, 1]])
    info = load_track_info(run)
    assert info.index == {0: 0, 1: 1} and info.vis_mask[1].shape == (12,) and info.vis_mask[1].all()
    assert info.seq_interval == (0, 12)


def test_track_accessor_and_left_hand_convention(tmp_path):
    result = make_result()
    path = tmp_path / "a_000000_world_results.npz"
    loaded = load_dynhamr(write_dynhamr(path, result))
    right, left = loaded.track("right"), loaded.track("left")
    assert right.index == 1 and not right.mirrored and left.index == 0 and left.mirrored
    np.testing.assert_allclose(left.trans, result.trans[0], **F32)
    assert left.pose_body.shape == (12, 15, 3) and left.betas.shape == (10,) and left.K.shape == (3, 3)
    assert left.cam_R.shape == (12, 3, 3) and left.cam_t.shape == (12, 3)
    true_left = left.as_left_mano()
    assert not true_left.mirrored and true_left.as_left_mano() is true_left
    np.testing.assert_allclose(true_left.trans, left.trans * [-1, 1, 1])
    np.testing.assert_allclose(true_left.root_orient, left.root_orient * [1, -1, -1])
    # The mirrored axis-angle is the mirror-conjugated rotation: S R(w) S = R(w * (1, -1, -1)).
    S = np.diag([-1.0, 1, 1])
    Rw = Rotation.from_rotvec(left.root_orient).as_matrix()
    np.testing.assert_allclose(S @ Rw @ S, Rotation.from_rotvec(true_left.root_orient).as_matrix(), atol=1e-9)
    one = load_dynhamr(write_dynhamr(tmp_path / "b_000000_world_results.npz", make_result(B=1)))
    assert one.sides == ("right",)
    with pytest.raises(FormatError, match=r"b_000000_world_results\.npz: no left-hand track \(tracks: right"):
        one.track("left")


def test_find_world_results_errors(tmp_path):
    with pytest.raises(FormatError, match="nope: no such directory"):
        find_world_results(tmp_path / "nope")
    (tmp_path / "root_fit").mkdir()
    with pytest.raises(FormatError, match=r"no smooth_fit/ stage directory \(has: root_fit\)"):
        find_world_results(tmp_path)
    (tmp_path / "smooth_fit").mkdir()
    (tmp_path / "smooth_fit" / "notes.txt").write_text("x")
    with pytest.raises(FormatError, match=r"smooth_fit: no <seq>_<iter:06d>_world_results\.npz \(has: notes"):
        find_world_results(tmp_path)
    write_dynhamr(tmp_path / "smooth_fit" / "a_000001_world_results.npz", make_result(B=1))
    write_dynhamr(tmp_path / "smooth_fit" / "b_000002_world_results.npz", make_result(B=1))
    with pytest.raises(FormatError, match=r"several sequences \(a, b\); pass seq="):
        find_world_results(tmp_path)
    assert find_world_results(tmp_path, seq="a").name == "a_000001_world_results.npz"


@pytest.mark.parametrize(("changes", "message"), [
    ({"cam_R": None, "intrins": None}, r"missing keys cam_R, intrins$"),
    ({"pose_body": np.zeros((2, 12, 14, 3), np.float32)},
     r"pose_body has shape \(2, 12, 14, 3\), expected \(B, T, 15, 3\)$"),
    ({"root_orient": np.zeros((2, 11, 3), np.float32)},
     r"root_orient has shape \(2, 11, 3\), expected \(B, T, 3\) with T=12 as in trans$"),
    ({"betas": np.zeros((3, 10), np.float32)},
     r"betas has shape \(3, 10\), expected \(B, 10\) with B=2 as in trans$"),
    ({"intrins": np.zeros((2, 4), np.float32)}, r"intrins has shape \(2, 4\), expected \(4,\)$"),
    ({"is_right": np.array([[0.0] * 12, [0.5] * 12], np.float32)},
     r"is_right is 0.5 at track 1 frame 0, expected 0 or 1$"),
    ({"is_right": np.ones((2, 12), np.float32)}, r"both tracks are right hands"),
    ({"intrins": np.array([-5.0, 100, 1, 1], np.float32)}, r"intrins focal \(fx, fy\) must be positive"),
    ({"world_scale": np.array([[np.inf]], np.float32)}, r"world_scale contains inf$"),
    ({"trans": np.full((2, 12, 3), -np.inf, np.float32)},
     r"trans contains inf at track 0 frame 0 \(72 non-finite values in all\)$"),
])
def test_bad_arrays(tmp_path, changes, message):
    path = write_arrays(tmp_path, **changes)
    with pytest.raises(FormatError, match=message) as err:
        load_dynhamr(path)
    assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)


def test_nan_names_track_and_frame(tmp_path):
    trans = make_result().trans.astype(np.float32)
    trans[0, 7, 1] = np.nan
    path = write_arrays(tmp_path, trans=trans)
    with pytest.raises(FormatError) as err:
        load_dynhamr(path)
    assert str(err.value) == f"{path}: trans contains NaN at track 0 frame 7"


def test_non_orthonormal_camera_and_track_mismatch(tmp_path):
    cam_R = np.repeat(Rotation.random(12, random_state=0).as_matrix()[None], 2, axis=0).astype(np.float32)
    cam_R[:, 3] *= 1.2
    with pytest.raises(FormatError, match=r"cam_R is not a rotation at track 0 frame 3: max \|R\^T R - I\|"):
        load_dynhamr(write_arrays(tmp_path, cam_R=cam_R))
    cam_t = np.zeros((2, 12, 3), np.float32)
    cam_t[1, 5] = 1.0
    with pytest.raises(FormatError, match="cam_t differs between tracks 0 and 1 at frame 5"):
        load_dynhamr(write_arrays(tmp_path, cam_t=cam_t))
    is_right = np.array([[0.0] * 6 + [1.0] * 6, [1.0] * 12], np.float32)
    with pytest.raises(FormatError, match="is_right changes within track 0 at frame 6"):
        load_dynhamr(write_arrays(tmp_path, is_right=is_right))


def test_is_right_with_trailing_axis_and_extras_are_accepted(tmp_path):
    path = write_arrays(tmp_path, is_right=np.array([[[0.0]] * 12, [[1.0]] * 12], np.float32),
                        decode_root=np.zeros((2, 12, 3), np.float32))
    loaded = load_dynhamr(path)
    assert loaded.is_right.shape == (2, 12) and set(loaded.extras) == {"decode_root"}


def test_truncated_missing_and_pickled_files(tmp_path):
    path = write_dynhamr(tmp_path / "s_000000_world_results.npz", make_result())
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 30):
        path.write_bytes(data[:cut])
        with pytest.raises(FormatError, match=r"s_000000_world_results\.npz: not a readable npz archive"):
            load_dynhamr(path)
    with pytest.raises(FormatError, match=r"missing\.npz: no such file"):
        load_dynhamr(tmp_path / "missing.npz")
    np.savez(tmp_path / "obj.npz", trans=np.array([{"a": 1}], dtype=object))
    with pytest.raises(FormatError, match=r"obj\.npz: holds pickled object arrays"):
        load_dynhamr(tmp_path / "obj.npz")


def test_writer_validates_and_track_info_rejects_bad_json(tmp_path):
    bad = replace(make_result(), cam_R=make_result().cam_R * 2)
    target = tmp_path / "x_000000_world_results.npz"
    with pytest.raises(FormatError, match="cam_R is not a rotation"):
        write_dynhamr(target, bad)
    assert not target.exists() and not list(tmp_path.iterdir())  # nothing half-written
    (tmp_path / "track_info.json").write_text('{"tracks": {"1": {"index": 0,}}}')
    with pytest.raises(FormatError, match=r"track_info\.json: not valid JSON: Expecting property name"):
        load_track_info(tmp_path)
    (tmp_path / "track_info.json").write_text(json.dumps({"tracks": {"1": {"index": 0}}}))
    with pytest.raises(FormatError, match=r'track 1 needs "index" and "vis_mask"'):
        load_track_info(tmp_path)
