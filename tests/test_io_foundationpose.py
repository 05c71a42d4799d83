"""FoundationPose / BundleSDF `ob_in_cam/<frame>.txt`: round trip, numbering, bad files."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.foundationpose import load_ob_in_cam, write_ob_in_cam
from c2dex_flow.io.poses import pose_matrix


def poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return pose_matrix(Rotation.random(n, random_state=seed).as_matrix(), rng.normal(size=(n, 3)))


def test_round_trip_and_numeric_order(tmp_path):
    T = poses(12)
    write_ob_in_cam(tmp_path, T)
    assert sorted(p.name for p in tmp_path.iterdir())[:2] == ["000000.txt", "000001.txt"]
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "000003.txt"), T[3])  # plain np.savetxt text
    ids, loaded = load_ob_in_cam(tmp_path)
    np.testing.assert_array_equal(ids, np.arange(12))
    np.testing.assert_array_equal(loaded, T)
    # Stems are sorted as numbers, not text (a tool writing unpadded ids).
    other = tmp_path / "unpadded"
    other.mkdir()
    for i in (9, 10, 8):
        np.savetxt(other / f"{i}.txt", T[i])
    ids, loaded = load_ob_in_cam(other)
    assert ids.tolist() == [8, 9, 10]
    np.testing.assert_array_equal(loaded, T[8:11])


def test_gaps(tmp_path):
    write_ob_in_cam(tmp_path, poses(4), frame_ids=[3, 4, 7, 9])
    with pytest.raises(FormatError) as err:
        load_ob_in_cam(tmp_path)
    assert str(err.value) == (f"{tmp_path}: missing frames 5, 6, 8 between 3 and 9 "
                              "(pass allow_gaps=True to accept gaps)")
    ids, _ = load_ob_in_cam(tmp_path, allow_gaps=True)
    assert ids.tolist() == [3, 4, 7, 9]


def test_directory_problems(tmp_path):
    with pytest.raises(FormatError, match=r"ob_in_cam: no such directory$"):
        load_ob_in_cam(tmp_path / "ob_in_cam")
    (tmp_path / "notes.md").write_text("not a pose")
    with pytest.raises(FormatError, match=r": holds no <frame>\.txt pose files$"):
        load_ob_in_cam(tmp_path)
    write_ob_in_cam(tmp_path, poses(2))
    np.savetxt(tmp_path / "1.txt", np.eye(4))
    with pytest.raises(FormatError, match=r"frame 1 appears twice \(000001\.txt, 1\.txt\)$"):
        load_ob_in_cam(tmp_path)
    (tmp_path / "1.txt").unlink()
    (tmp_path / "frame_a.txt").write_text("1 0 0 0")
    with pytest.raises(FormatError, match=r"frame_a\.txt: pose file name is not a frame number$"):
        load_ob_in_cam(tmp_path)


@pytest.mark.parametrize(("text", "message"), [
    ("1 0 0 0\n0 1 0 0\n0 0 1 0\n", r"holds a 3x4 matrix, expected 4x4$"),
    ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 2\n", r"pose has last row \[0 0 0 2\], expected \[0 0 0 1\]$"),
    ("1 0 0 0\n0 1 0 0\n0 0 1 nan\n0 0 0 1\n", r"pose contains NaN$"),
    ("1.5 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
     r"pose is not a rotation: max \|R\^T R - I\| = 1.25, det = 1.5$"),
    ("1 0 0 0\n0 1 x 0\n0 0 1 0\n0 0 0 1\n", r"not a numeric text matrix"),
    ("1 0 0 0\n0 1 0\n", r"not a numeric text matrix"),
])
def test_bad_pose_file(tmp_path, text, message):
    write_ob_in_cam(tmp_path, poses(3))
    (tmp_path / "000001.txt").write_text(text)
    with pytest.raises(FormatError, match=message) as err:
        load_ob_in_cam(tmp_path)
    assert str(err.value).startswith(f"{tmp_path / '000001.txt'}: ")


def test_writer_checks_input(tmp_path):
    bad = poses(3)
    bad[2, :3, :3] *= 2
    with pytest.raises(FormatError, match=r"poses is not a rotation at frame 2"):
        write_ob_in_cam(tmp_path / "o", bad)
    with pytest.raises(ValueError, match="distinct"):
        write_ob_in_cam(tmp_path / "o", poses(2), frame_ids=[1, 1])
    assert not (tmp_path / "o").exists()
