"""The real `frames` task (tasks/frames.py) through the engine: a video, a ROS 2 bag, and a
frame-count mismatch, each on the own-video adapter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from conftest import ToyProject
from test_adapter_video import T, artifacts, write_upstream
from test_io_rosbag import STORE, Header, Image, Time

from c2dex_flow.io.video import write_video

ROOT = Path(__file__).resolve().parents[1]


def _project(root: Path, data: Path, resample: bool = False) -> ToyProject:
    pipeline = {
        "paths": {"tasks": str(ROOT / "tasks"), "datasets": str(ROOT / "datasets"), "cache": "cache"},
        "datasets": {"mine": {"adapter": "video", "root": str(data)}},
        "params": {"frames": {"image_format": "png", "jpeg_quality": 90, "resample": resample}},
        "tasks": {"frames": {"fn": str(ROOT / "tasks/frames.py") + ":extract_frames", "inputs": ["source"],
                             "params": ["frames"]}},
    }
    root.mkdir(parents=True, exist_ok=True)
    (root / "pipeline.yaml").write_text(yaml.safe_dump(pipeline))
    return ToyProject(root)


def _pictures(n: int) -> np.ndarray:
    frames = np.zeros((n, 48, 64, 3), np.uint8)
    for i in range(n):
        frames[i, :, 4 * i:4 * i + 8] = 255
    return frames


def _write_bag(path: Path, frames: np.ndarray) -> None:
    from rosbags.rosbag2 import Writer

    with Writer(path, version=9) as writer:
        conn = writer.add_connection("/camera/color", "sensor_msgs/msg/Image", typestore=STORE)
        for i, img in enumerate(frames):
            msg = Image(header=Header(stamp=Time(sec=i, nanosec=0), frame_id="cam"), height=48, width=64,
                        encoding="bgr8", is_bigendian=0, step=64 * 3, data=img.reshape(-1))
            writer.write(conn, i, STORE.serialize_cdr(msg, "sensor_msgs/msg/Image"))


def test_frames_from_a_video_and_from_a_ros_bag(tmp_path):
    data = tmp_path / "videos"
    write_video(data / "clip" / "video.mp4", _pictures(T), 15.0)
    write_upstream(data / "clip")
    _write_bag(data / "bagged" / "bag", _pictures(T))
    write_upstream(data / "bagged")
    project = _project(tmp_path / "p", data)
    project.c2dex("run", "frames", "--executor", "inline")
    arts = {a.manifest["seq"]: a for a in artifacts(project, "frames")}
    assert set(arts) == {"clip", "bagged"}
    for art in arts.values():
        table = art.table()
        assert table["frame"].tolist() == list(range(T)) and set(table["width"]) == {64}
        pngs = sorted(p.name for p in (art.path / "frames").iterdir())
        assert pngs == [f"{i:06d}.png" for i in range(T)]
    stamps = arts["bagged"].table()["timestamp"]
    np.testing.assert_allclose(stamps, np.arange(T, dtype=float))  # header stamps, in seconds
    assert len(set(arts["bagged"].table()["digest"])) == T  # distinct, lossless frames


def test_frame_count_mismatch_fails_unless_resampling(tmp_path):
    data = tmp_path / "videos"
    write_video(data / "long" / "video.mp4", _pictures(T + 3), 15.0)
    write_upstream(data / "long")
    project = _project(tmp_path / "p", data)
    proc = project.c2dex("run", "frames", "--executor", "inline", check=False)
    assert proc.returncode == 1
    assert f"video.mp4: {T + 3} frames but" in proc.stdout and "set frames.resample: true" in proc.stdout
    project.c2dex("run", "frames", "--executor", "inline", "--set", "frames.resample=true")
    (art,) = artifacts(project, "frames")
    assert len(art.table()["frame"]) == T and art.table()["source_frame"][-1] == T + 2
