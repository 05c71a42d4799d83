"""ProxyPose results JSON (`pose_4x4` camera-from-object per frame): round trip, filters, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.poses import pose_matrix
from c2dex_flow.io.proxypose import load_proxypose_json, write_proxypose_json


def poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return pose_matrix(Rotation.random(n, random_state=seed).as_matrix(), rng.normal(size=(n, 3)))


@pytest.mark.parametrize("wrap", [False, True])
def test_round_trip(tmp_path, wrap):
    T = poses(6)
    path = write_proxypose_json(tmp_path / "ours_results_attempt_01.json", T, [5, 1, 2, 3, 4, 0],
                                scene_name="ho3d_00001", dataset="ho3d", obj_id=3, wrap=wrap)
    doc = json.loads(path.read_text())
    records = doc["predictions"] if wrap else doc
    assert set(records[0]) == {"scene_name", "dataset", "obj_id", "object_class", "frame_idx", "pose_4x4",
                               "time_sec"}
    frames, loaded = load_proxypose_json(path)
    assert frames.tolist() == [0, 1, 2, 3, 4, 5]
    np.testing.assert_array_equal(loaded, T[[5, 1, 2, 3, 4, 0]])


def test_filters(tmp_path):
    a, b = poses(3, 1), poses(4, 2)
    write_proxypose_json(tmp_path / "a.json", a, scene_name="s1", obj_id=1)
    write_proxypose_json(tmp_path / "b.json", b, scene_name="s2", obj_id="7")
    records = json.loads((tmp_path / "a.json").read_text()) + json.loads((tmp_path / "b.json").read_text())
    records[-1]["object_id"] = records[-1].pop("obj_id")  # the evaluator's alternative key
    path = tmp_path / "all.json"
    path.write_text(json.dumps(records))
    with pytest.raises(FormatError) as err:
        load_proxypose_json(path)
    assert str(err.value) == (f"{path}: holds several objects (scene 's1' obj 1, scene 's2' obj 7); "
                              "pass scene= and obj_id=")
    frames, T = load_proxypose_json(path, scene="s2")
    assert frames.tolist() == [0, 1, 2, 3]
    np.testing.assert_array_equal(T, b)
    np.testing.assert_array_equal(load_proxypose_json(path, obj_id=1)[1], a)
    with pytest.raises(FormatError, match=r"all\.json: no predictions for scene='s1', obj_id=7 \(has 7 pre"):
        load_proxypose_json(path, scene="s1", obj_id=7)


@pytest.mark.parametrize(("content", "message"), [
    ('[{"scene_name": "s", "obj_id": 1, "frame_idx": 0, "pose_4x4": [[1, 0]]', r"not valid JSON: Expecting"),
    ('{"results": []}', r'expected a list of predictions or \{"predictions": \[\.\.\.\]\}$'),
    ('[3]', r"prediction 0 is a int, expected an object$"),
    ('[{"scene_name": "s", "frame_idx": 0}]', r"prediction 0 is missing pose_4x4, obj_id$"),
    ('[{"scene_name": "s", "obj_id": 1, "frame_idx": 1.5, "pose_4x4": []}]',
     r"frame_idx 1.5 is not a non-negative integer$"),
    ('[{"scene_name": "s", "obj_id": 1, "frame_idx": 0, "pose_4x4": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}]',
     r"pose_4x4 of frame 0 has shape \(3, 3\), expected \(4, 4\)$"),
    ('[{"scene_name": "s", "obj_id": 1, "frame_idx": 0, "pose_4x4": [1,0,0,0, 0,1,0,0, 0,0,1,NaN, 0,0,0,1]}]',
     r"pose_4x4 of frame 0 contains NaN$"),
    ('[{"scene_name": "s", "obj_id": 1, "frame_idx": 0, "pose_4x4": [2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}]',
     r"pose_4x4 of frame 0 is not a rotation"),
    ('[]', r"no predictions \(has 0 predictions\)$"),
])
def test_bad_json(tmp_path, content, message):
    path = tmp_path / "res.json"
    path.write_text(content)
    with pytest.raises(FormatError, match=message) as err:
        load_proxypose_json(path)
    assert str(err.value).startswith(f"{path}: ")


def test_duplicate_frame_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match="distinct"):
        write_proxypose_json(tmp_path / "r.json", poses(2), [4, 4])
    path = write_proxypose_json(tmp_path / "r.json", poses(2))
    rec = json.loads(path.read_text())
    rec[1]["frame_idx"] = 0
    path.write_text(json.dumps(rec))
    with pytest.raises(FormatError, match=r"frame_idx 0 appears more than once for scene 'scene' obj 1$"):
        load_proxypose_json(path)
    with pytest.raises(FormatError, match=r"nothing\.json: no such file$"):
        load_proxypose_json(tmp_path / "nothing.json")
