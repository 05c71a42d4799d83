"""Images from real ROS 1 and ROS 2 bags written with `rosbags`."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.rosbag import image_topics, iter_bag_images

STORE = get_typestore(Stores.ROS2_HUMBLE)
Image = STORE.types["sensor_msgs/msg/Image"]
CompressedImage = STORE.types["sensor_msgs/msg/CompressedImage"]
Header = STORE.types["std_msgs/msg/Header"]
Time = STORE.types["builtin_interfaces/msg/Time"]


def _header(i):
    return Header(stamp=Time(sec=100 + i // 10, nanosec=(i % 10) * 100_000_000), frame_id="cam")


def _picture(i):
    img = np.zeros((24, 32, 3), np.uint8)
    img[:, i:i + 4] = (255, 0, 0)  # blue in BGR
    img[..., 1] = 10 * i
    return img


def _raw(i):
    rgb = _picture(i)[..., ::-1].copy()
    return Image(header=_header(i), height=24, width=32, encoding="rgb8", is_bigendian=0,
                 step=32 * 3, data=rgb.reshape(-1))


def _compressed(i):
    ok, png = cv2.imencode(".png", _picture(i))
    assert ok
    return CompressedImage(header=_header(i), format="png", data=png.reshape(-1))


def _write_ros2(path, topics):
    with Writer2(path, version=9) as writer:
        for topic, (msgtype, make) in topics.items():
            conn = writer.add_connection(topic, msgtype, typestore=STORE)
            for i in range(5):
                writer.write(conn, 1_000 + i, STORE.serialize_cdr(make(i), msgtype))


def test_ros2_raw_and_compressed_images(tmp_path):
    bag = tmp_path / "bag2"
    _write_ros2(bag, {"/cam/raw": ("sensor_msgs/msg/Image", _raw),
                      "/cam/png": ("sensor_msgs/msg/CompressedImage", _compressed)})
    assert image_topics(bag) == {"/cam/raw": "sensor_msgs/msg/Image",
                                 "/cam/png": "sensor_msgs/msg/CompressedImage"}
    for topic in ("/cam/raw", "/cam/png"):
        items = list(iter_bag_images(bag, topic))
        assert len(items) == 5
        stamps = [s for s, _ in items]
        assert stamps[0] == pytest.approx(100.0) and stamps[3] == pytest.approx(100.3)
        for i, (_, img) in enumerate(items):
            np.testing.assert_array_equal(img, _picture(i))  # BGR, lossless
    with pytest.raises(FormatError, match=r"bag2: several image topics"):
        list(iter_bag_images(bag))


def test_ros1_bag(tmp_path):
    bag = tmp_path / "cam.bag"
    store1 = get_typestore(Stores.ROS1_NOETIC)
    img_t = store1.types["sensor_msgs/msg/Image"]
    hdr_t = store1.types["std_msgs/msg/Header"]
    time_t = store1.types["builtin_interfaces/msg/Time"]
    with Writer1(bag) as writer:
        conn = writer.add_connection("/camera/image", "sensor_msgs/msg/Image", typestore=store1)
        for i in range(3):
            msg = img_t(header=hdr_t(seq=i, stamp=time_t(sec=5, nanosec=i * 1000), frame_id="c"),
                        height=24, width=32, encoding="bgr8", is_bigendian=0, step=96,
                        data=_picture(i).reshape(-1))
            writer.write(conn, 10 + i, store1.serialize_ros1(msg, "sensor_msgs/msg/Image"))
    items = list(iter_bag_images(bag))
    assert len(items) == 3
    np.testing.assert_array_equal(items[2][1], _picture(2))


def test_bad_bags(tmp_path):
    with pytest.raises(FormatError, match=r"missing.bag: ROS bag not found"):
        image_topics(tmp_path / "missing.bag")
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 20)
    with pytest.raises(FormatError, match=r"junk.bag: cannot read as a ROS bag"):
        image_topics(junk)
    bag = tmp_path / "bag2"
    _write_ros2(bag, {"/cam/raw": ("sensor_msgs/msg/Image", _raw)})
    with pytest.raises(FormatError, match=r"no image topic '/other'"):
        list(iter_bag_images(bag, "/other"))
