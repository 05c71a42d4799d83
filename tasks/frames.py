"""Decode the sequence's video (or ROS bag, or image folder) into frames + an index table,
checked against the perception's frame count. A source with none of them (a motion capture
without video, `--dataset hoi`) has no frames: the node is unavailable, and the report draws
over a blank canvas."""

import cv2
import numpy as np

from c2dex_flow.flow.errors import NotAvailable
from c2dex_flow.io.rosbag import iter_bag_images
from c2dex_flow.io.video import (
    decode_video,
    frame_digest,
    image_sequence,
    iter_images,
    match_frame_count,
)


def _decode(source):
    """(frames [(index, timestamp, image)], what was read): a video, a ROS bag or an image folder."""
    files = source.files
    if not {"bag", "video", "frames"} & set(files):
        raise NotAvailable(f"sequence '{source.seq}' has no video, ROS bag or image folder")
    if "bag" in files:  # sensor_msgs/Image or CompressedImage on `bag_topic` (or the only image topic)
        bag = files["bag"]
        images = iter_bag_images(bag, source.options.get("bag_topic"))
        return [(i, stamp, image) for i, (stamp, image) in enumerate(images)], bag
    if "video" in files:
        return decode_video(files["video"])[1], files["video"]
    folder = files["frames"]  # an image folder (DexYCB colour frames)
    frames = list(iter_images(image_sequence(folder, "color_"), float(source.options.get("fps", 30.0))))
    return frames, folder


def extract_frames(ctx):
    frames, origin = _decode(ctx.source)
    expected, what = ctx.source.adapter.expected_frames(ctx.source)
    keep = match_frame_count(origin, len(frames), expected, what, ctx.params["frames.resample"])
    ext = ctx.params["frames.image_format"]
    quality = [cv2.IMWRITE_JPEG_QUALITY, ctx.params["frames.jpeg_quality"]] if ext == "jpg" else []
    digests, stamps = [], []
    for i, src in enumerate(keep):
        _, stamp, image = frames[src]
        cv2.imwrite(str(ctx.out.path(f"frames/{i:06d}.{ext}")), image, quality)
        digests.append(frame_digest(image))
        stamps.append(stamp)
    n = len(keep)
    h, w = frames[0][2].shape[:2]
    return {"table": {"frame": np.arange(n), "source_frame": np.asarray(keep),
                      "timestamp": np.asarray(stamps), "width": np.full(n, w), "height": np.full(n, h),
                      "digest": digests}}
